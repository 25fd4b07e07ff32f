"""Build the real CityLearn simulation of a district over one period (pre-roll included).

CityLearn indexing that the rest of coordbench relies on (each checked in tests/):
- An episode of N time steps applies N-1 actions, so the window ends one step after the
  period's last hour: actions are applied at steps `start .. start + pre_roll + K - 1`.
- CityLearn's `time_step` counts from the window's start (0 = first pre-roll hour), and its
  series are cut to the window. Everything it simulates for the action applied at time step
  t (loads, SOC, and the LSTM's indoor temperature) is stored at index t of the building's
  series; the indoor-temperature *observation* CityLearn returns is still the dataset's.
"""

from __future__ import annotations

import copy
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .cache import cache_dir, cached, folder_fingerprint, key
from .dataset import resolve_dataset
from .district import DistrictConfig
from .pv import pv_profile_w_per_kw

_HVAC_DEVICES = ("heating_device", "cooling_device", "dhw_device")


@dataclass(frozen=True, kw_only=True)
class Window:
    """A simulated window in dataset steps (hours from 1 Jan 00:00)."""

    start: int  # first simulated step (pre-roll start)
    period_start: int  # first step of the period proper
    steps: int  # K, steps in the period

    @property
    def pre_roll(self) -> int:
        return self.period_start - self.start

    @property
    def end(self) -> int:
        """CityLearn's inclusive simulation_end_time_step."""
        return self.period_start + self.steps


def window(district: DistrictConfig, period: str) -> Window:
    p = district.period(period)
    start = p.start_step(district.steps_per_day)
    return Window(start=start - district.pre_roll_h, period_start=start, steps=p.steps(district.steps_per_day))


def _offline_env():
    # The dataset is passed as a schema dict with its folder, so CityLearn never needs the network.
    os.environ.setdefault("CITYLEARN_OFFLINE", "1")


def _schema(district: DistrictConfig, folder: Path, raw: dict, start: int, end: int, hvac_sizes: dict | None) -> dict:
    schema = copy.deepcopy({k: v for k, v in raw.items() if k != "buildings"})
    schema.update(
        root_directory=str(folder),
        central_agent=False,
        random_seed=district.citylearn_seed,
        simulation_start_time_step=start,
        simulation_end_time_step=end,
        episode_time_steps=None,
        rolling_episode_split=False,
        random_episode_split=False,
        seconds_per_time_step=district.seconds_per_step,
    )
    buildings = {}
    for b in district.buildings:
        key = district.building_key(b)
        entry = copy.deepcopy(raw["buildings"][key])
        entry["include"] = True
        # The study controls heat pump and battery only; some Vermont houses would otherwise
        # expose a DHW-tank action too. An inactive tank is idle, as in the baseline.
        entry["inactive_actions"] = sorted(set(entry.get("inactive_actions") or []) | {"dhw_storage"})
        entry["pv"] = {"type": "citylearn.energy_model.PV", "autosize": False, "attributes": {"nominal_power": b.pv_kw}}
        entry["electrical_storage"] = {
            "type": "citylearn.energy_model.Battery",
            "autosize": False,
            "attributes": {"capacity": b.battery_kwh, "nominal_power": b.battery_kw},
        }
        if hvac_sizes is not None:
            for dev in _HVAC_DEVICES:
                if entry.get(dev):
                    entry[dev] = {**entry[dev], "autosize": False, "attributes": {
                        **(entry[dev].get("attributes") or {}), "nominal_power": hvac_sizes[key][dev]}}
        buildings[key] = entry
    schema["buildings"] = buildings
    return schema


def _hvac_sizes(district: DistrictConfig, folder: Path, raw: dict) -> dict[str, dict[str, float]]:
    """Heat-pump (and DHW heater) nominal power per building, in kW, sized once.

    CityLearn autosizes to the coldest hour of whatever window it simulates, so sizing each
    period separately would give each period a different machine. Here CityLearn's own
    autosizing runs once over the span of all the district's periods and is cached.
    """
    wins = [window(district, p) for p in district.periods]
    start, end = min(w.start for w in wins), max(w.end for w in wins)
    import citylearn

    k = key(citylearn.__version__, district.citylearn_seed, start, end,
            [(district.building_key(b), {d: raw["buildings"][district.building_key(b)].get(d) for d in _HVAC_DEVICES})
             for b in district.buildings], folder_fingerprint(district, folder, raw))

    def compute():
        _offline_env()
        from citylearn.citylearn import CityLearnEnv

        env = CityLearnEnv(_schema(district, folder, raw, start, end, hvac_sizes=None))
        return {b.name: {dev: float(getattr(b, dev).nominal_power) for dev in _HVAC_DEVICES
                         if getattr(b, dev) is not None} for b in env.buildings}

    return cached(cache_dir() / f"hvac_sizes_{k}.json", compute, read=lambda p: json.loads(p.read_text()),
                  write=lambda p, v: p.write_text(json.dumps(v, indent=1)))


def make_citylearn_env(district: DistrictConfig, period: str, data_dir: str | Path | None = None,
                       torch_threads: int | None = 1):
    """The CityLearnEnv of `district` over `period` (with its pre-roll), PV profile injected.

    `torch_threads=1` because the LSTM steps are tiny: two threads on two busy cores made
    CityLearn steps up to 10x slower.
    """
    _offline_env()
    if torch_threads is not None:
        import torch

        torch.set_num_threads(torch_threads)
    from citylearn.citylearn import CityLearnEnv

    folder, raw = resolve_dataset(district, data_dir)
    win = window(district, period)
    sizes = _hvac_sizes(district, folder, raw)
    env = CityLearnEnv(_schema(district, folder, raw, win.start, win.end, sizes))
    profile = pv_profile_w_per_kw(folder / district.weather_epw, district.pv_model)
    if win.end >= len(profile):
        raise ValueError(f"period {period!r} of {district.name!r} runs past the end of the weather year")
    for b in env.buildings:
        # CityLearn's energy-simulation arrays are cut to the simulated window.
        b.pv.generation_mode = "per_kw"
        b.energy_simulation.solar_generation = profile[win.start: win.end + 1].copy()
    return env, win


STEP_FIELDS = ("net_load_kwh", "indoor_temp_c", "hvac_kwh", "battery_kwh", "soc", "pv_kwh")


def read_step(buildings, t: int) -> dict[str, np.ndarray]:
    """What CityLearn simulated for the action applied at step t, one value per building.

    Units: kWh over the step for loads (net load is grid import, negative when exporting;
    `battery_kwh` is positive when charging), degC for the LSTM's indoor temperature, SOC as a
    fraction of capacity, PV as generated energy (>= 0).
    """
    return {
        "net_load_kwh": np.array([b.net_electricity_consumption[t] for b in buildings]),
        "indoor_temp_c": np.array([b.energy_simulation.indoor_dry_bulb_temperature[t] for b in buildings]),
        "hvac_kwh": np.array([b.heating_electricity_consumption[t] + b.cooling_electricity_consumption[t]
                              for b in buildings]),
        "battery_kwh": np.array([b.electrical_storage_electricity_consumption[t] for b in buildings]),
        "soc": np.array([b.electrical_storage.soc[t] for b in buildings]),
        "pv_kwh": np.array([-b.solar_generation[t] for b in buildings]),
    }
