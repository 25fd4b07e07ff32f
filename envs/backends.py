"""Who steps a district's hours: the backends `fast`, `stacked` and `citylearn`.

`DistrictStepper` builds the CityLearn env of a district and period (envs/simulation.py), resets
it and runs the pre-roll (idle batteries, each heat pump serving the dataset's own heating
(cooling) demand), then steps E copies of the period's hours from actions in CityLearn's units,
arrays (E, N): `hvac` the signed fraction of the season's device's nominal electric power (> 0
heats, < 0 cools), `battery` a fraction of the battery's nominal power times one hour (> 0
charges). Each hour gives `simulation.STEP_FIELDS`, each (E, N): kWh over the hour, degC, SOC as
a fraction of capacity.

- `fast` (default): envs/fast.py steps every house at once in arrays after CityLearn's pre-roll,
  bit for bit CityLearn's numbers at one copy; at E > 1 copies its per-house LSTMs are stacked.
- `stacked`: `fast` with the per-house LSTMs stacked at any E, linear in the houses where the
  one-copy block LSTM grows as N^2; CityLearn's numbers up to float rounding (1e-3 K over a month).
- `citylearn`: CityLearn's own step every hour (one copy), the reference; its objects then hold
  every hour of the period.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .district import DistrictConfig
from .fast import FastDistrict
from .hvac import hvac_device
from .simulation import block_lstm, make_citylearn_env, read_step, step_state
from .threads import torch_threads

BACKENDS = ("fast", "stacked", "citylearn")
DEFAULT_BACKEND = "fast"


def check_backend(backend: str) -> str:
    if backend not in BACKENDS:
        raise ValueError(f"backend {backend!r} is not one of {list(BACKENDS)}")
    return backend


class DistrictStepper:
    """E copies of a district's period stepped on one backend, from the same pre-roll."""

    def __init__(self, district: DistrictConfig, period: str, data_dir: str | Path | None = None, *,
                 backend: str = DEFAULT_BACKEND, copies: int = 1, shortcuts: bool = True):
        self.backend = check_backend(backend)
        if not isinstance(copies, int) or copies < 1:
            raise ValueError(f"copies must be a positive integer, got {copies!r}")
        if backend == "citylearn" and copies != 1:
            raise ValueError("the citylearn backend steps one copy; use 'fast' or 'stacked' for copies")
        self.copies = copies
        # Bit-identical shortcuts through CityLearn (envs/simulation.py); False: CityLearn's plain step.
        self.shortcuts = shortcuts
        self.citylearn_env, self.window = make_citylearn_env(district, period, data_dir, shortcuts=shortcuts)
        cl = self.citylearn_env
        self.buildings = cl.buildings
        self.n_buildings = len(self.buildings)
        # CityLearn's per-building action order, so (hvac, battery) can be placed in it.
        for b, names in zip(cl.buildings, cl.action_names):
            if sorted(names) != ["cooling_or_heating_device", "electrical_storage"]:
                raise ValueError(f"building {b.name} has CityLearn actions {names}; coordbench drives exactly "
                                 "cooling_or_heating_device and electrical_storage")
        self._cl_index = [(names.index("cooling_or_heating_device"), names.index("electrical_storage"))
                          for names in cl.action_names]
        self.hvac_mode, self.hvac_sign, self.hvac_sides = district.hvac_mode, district.hvac_sign, district.hvac_sides
        # The nominal electric power of each device the season drives, kW (N,) per side
        self.side_nominal_kw = {side: np.array([hvac_device(b, side).nominal_power for b in self.buildings])
                                for side in self.hvac_sides}
        # one side's (N,); None in `both`, whose two devices differ (`side_nominal_kw`)
        self.hvac_nominal_kw = self.side_nominal_kw.get(self.hvac_mode)
        self.t_out_c = np.asarray(cl.buildings[0].weather.outdoor_dry_bulb_temperature, dtype=np.float64)  # (T,), degC
        # One copy on `fast`: the exact block LSTM; otherwise the stacked per-house LSTMs.
        self.fast = FastDistrict(cl, block_lstm, copies=copies, exact=backend == "fast") \
            if backend != "citylearn" else None
        self.t = 0  # CityLearn's time step of the next action (the window's hour index)

    def reset(self) -> dict[str, np.ndarray] | None:
        """CityLearn's reset and the pre-roll; returns the pre-roll's last hour, each field (E, N)."""
        cl = self.citylearn_env
        with torch_threads(1):
            cl.reset()
        last = None
        while cl.time_step < self.window.pre_roll:
            t = cl.time_step
            step_state(cl, self._to_citylearn(self.ideal_load_hvac(t), np.zeros(self.n_buildings)), self.shortcuts)
            last = read_step(self.buildings, t)
        self.t = cl.time_step
        if self.fast is not None:
            self.fast.start()
        if last is None:
            return None
        return {f: np.repeat(np.asarray(v)[None], self.copies, axis=0) for f, v in last.items()}

    def step(self, hvac: np.ndarray, battery: np.ndarray) -> dict[str, np.ndarray]:
        """One hour of every copy from CityLearn-unit actions (E, N); returns its `STEP_FIELDS` (E, N)."""
        t = self.t
        if self.fast is not None:
            out = self.fast.step(hvac, battery)
        else:
            step_state(self.citylearn_env, self._to_citylearn(hvac[0], battery[0]), self.shortcuts)
            out = {f: v[None] for f, v in read_step(self.buildings, t).items()}
        self.t = t + 1
        return out

    def ideal_load_hvac(self, t: int) -> np.ndarray:
        """The hvac power fractions (N,) that deliver the dataset's own heating (cooling) demand at
        window hour t (the pre-roll's); in `both` the larger of the two demands' side."""
        out = np.zeros(self.n_buildings)
        side = self.demand_side(t)
        for i, b in enumerate(self.buildings):
            mode = "heating" if side[i] > 0 else "cooling"
            if side[i] == 0 or mode not in self.hvac_sides:
                continue
            sim = b.energy_simulation
            demand = (sim.heating_demand_without_control if mode == "heating" else sim.cooling_demand_without_control)[t]
            cop = hvac_device(b, mode).get_cop(self.t_out_c[t], heating=mode == "heating")
            if self.side_nominal_kw[mode][i] > 0:
                out[i] = side[i] * min(max(demand / (cop * self.side_nominal_kw[mode][i]), 0.0), 1.0)
        return out

    def demand_side(self, t: int) -> np.ndarray:
        """Per house (N,), the side the dataset's own demand asks for at window hour t: +1 heating,
        -1 cooling, 0 neither; in a one-side district that side wherever it has demand."""
        heat = np.array([b.energy_simulation.heating_demand_without_control[t] for b in self.buildings], dtype=float)
        cool = np.array([b.energy_simulation.cooling_demand_without_control[t] for b in self.buildings], dtype=float)
        if self.hvac_mode == "heating":
            return np.where(heat > 0, 1.0, 0.0)
        if self.hvac_mode == "cooling":
            return np.where(cool > 0, -1.0, 0.0)
        return np.sign(heat - cool)

    def close(self) -> None:
        self.citylearn_env.close()

    def _to_citylearn(self, hvac: np.ndarray, battery: np.ndarray) -> list[list[float]]:
        out = []
        for (ih, ib), h, b in zip(self._cl_index, hvac, battery):
            a = [0.0, 0.0]
            a[ih], a[ib] = float(h), float(b)
            out.append(a)
        return out
