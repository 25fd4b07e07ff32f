"""What a building agent's `hvac` action means, and the per-house calibration it needs.

Two meanings (`parallel_env(..., hvac_action=...)`), both in [0, 1]:

- `"heating_curve"` (default): the heat output follows a weather-compensated heating curve,
  `Q = 2 x Q_d (T_bal - T_out)+ / (T_bal - T_design)` [kW thermal], with `Q_d` the house's
  design heating load (heat at `T_design` = -20 degC, balance point `T_bal` = 20 degC). `x = 0.5`
  is the house's own load line, 0 is off, 1 twice the load line; CityLearn is given the power
  fraction `Q / (COP(T_out) P_nom)`, clipped to [0, 1]. `Q_d` is calibrated per house on the
  train period only: with `x = 0.5` held all period, the house's mean indoor temperature is the
  comfort band's middle.
- `"power"`: CityLearn's own meaning, the fraction of the heat pump's nominal electric power
  made available for the hour. The RBC and the MPCs act in it (their laws and models are written
  in electric power).

Why: CityLearn's autosized heat pumps are large for these houses. Held constant over 1-2 February
on vermont3, a power fraction of 0 leaves a mean violation of 9.7 K, 0.3 of 0.7 K, 0.5 (the
centre of a squashed Gaussian, and the mean of a uniform random warm-up) of 3.1 K and 1 of 10.7 K:
only about 0.15-0.35 of [0, 1] is comfortable, and that window moves with the weather. A learner
that starts at the centre of its action box should start near comfort.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from .cache import cache_dir, cached, dataset_fingerprint, key

log = logging.getLogger(__name__)

HVAC_ACTIONS = ("heating_curve", "power")
DEFAULT_HVAC_ACTION = "heating_curve"
BALANCE_C = 20.0  # outdoor temperature at which the curve asks for no heat, degC
DESIGN_C = -20.0  # design outdoor temperature, degC (the RBC's T_design)
CALIBRATION_VERSION = 1
_TOL_K = 0.25  # calibration stops when every house's mean temperature is this close to the target
_MAX_RUNS = 6  # train-period simulations at most


def curve(t_out_c) -> np.ndarray:
    """The heating curve's shape: 0 at `BALANCE_C` and above, 1 at `DESIGN_C`."""
    return np.maximum(BALANCE_C - np.asarray(t_out_c, dtype=float), 0.0) / (BALANCE_C - DESIGN_C)


def check_hvac_action(mode: str) -> str:
    if mode not in HVAC_ACTIONS:
        raise ValueError(f"hvac_action {mode!r} is not one of {list(HVAC_ACTIONS)}")
    return mode


def heat_pump_cop(env) -> tuple[np.ndarray, np.ndarray]:
    """Heating COP per house: over the env's window (T, N) and at `DESIGN_C` (N,)."""
    devices = [b.heating_device for b in env.citylearn_env.buildings]
    series = np.stack([np.asarray(d.get_cop(env._t_out, heating=True), dtype=float) for d in devices], axis=1)
    design = np.array([float(d.get_cop(DESIGN_C, heating=True)) for d in devices])
    return series, design


def power_fraction(x: np.ndarray, t_out_c: float, cop: np.ndarray, design_heat_kw: np.ndarray,
                   nominal_kw: np.ndarray) -> np.ndarray:
    """Heating-curve actions x (N,) -> CityLearn's power fractions (N,) at outdoor temperature `t_out_c`."""
    heat_kw = 2.0 * np.asarray(x, dtype=float) * design_heat_kw * curve(t_out_c)
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(nominal_kw > 0, heat_kw / (cop * nominal_kw), 0.0)
    return np.clip(frac, 0.0, 1.0)


def design_heat_kw(district, data_dir: str | Path | None = None) -> np.ndarray:
    """Each house's design heating load `Q_d` [kW thermal at DESIGN_C], calibrated on the train
    period (cached): with x = 0.5 all period, its mean indoor temperature is the band's middle."""
    import citylearn

    k = key(CALIBRATION_VERSION, citylearn.__version__, district.to_dict(), BALANCE_C, DESIGN_C, _TOL_K, _MAX_RUNS,
            dataset_fingerprint(district, data_dir))

    def read(path):
        entry = json.loads(path.read_text())
        q = np.asarray(entry["design_heat_kw"], dtype=float)
        if q.shape != (district.n_buildings,) or not np.all(np.isfinite(q) & (q > 0)):
            raise ValueError(f"design heat {q.tolist()} does not fit the district")
        return entry

    def compute():
        q, report = _calibrate(district, data_dir)
        return {"design_heat_kw": q.tolist(), **report}

    entry = cached(cache_dir() / f"design_heat_{district.name}_{k}.json", compute, read=read,
                   write=lambda path, v: path.write_text(json.dumps(v, indent=1)))
    return np.asarray(entry["design_heat_kw"], dtype=float)


def _mean_temp(env, design, cop) -> np.ndarray:
    """Mean indoor temperature per house over the period with x = 0.5 held (design heat `design`)."""
    env.reset()
    total = np.zeros(env.n_buildings)
    while env.agents:
        t = env.citylearn_env.time_step
        frac = power_fraction(np.full(env.n_buildings, 0.5), env._t_out[t], cop[t], design, env.hvac_nominal_kw)
        env.step({a: np.array([frac[i], 0.0], np.float32) for i, a in enumerate(env.building_agents)})
        total += env._last["indoor_temp_c"]
    return total / env.window.steps


def _calibrate(district, data_dir) -> tuple[np.ndarray, dict]:
    """Secant iterations on each house's Q_d (houses do not interact thermally, so all of them are
    solved in the same simulations)."""
    from .parallel_env import DistrictParallelEnv

    env = DistrictParallelEnv(district=district, period="train", hvac_action="power", data_dir=data_dir)
    cop, cop_design = heat_pump_cop(env)
    target = float(np.mean(district.comfort_band_c))
    # Start from the heat pump's own output at the design temperature, scaled as the RBC's gain.
    q0 = 0.6 * env.hvac_nominal_kw * cop_design
    q1 = 0.8 * env.hvac_nominal_kw * cop_design
    m0, m1 = _mean_temp(env, q0, cop), _mean_temp(env, q1, cop)
    runs = 2
    while np.max(np.abs(m1 - target)) > _TOL_K and runs < _MAX_RUNS:
        slope = (m1 - m0) / np.where(np.abs(q1 - q0) > 1e-9, q1 - q0, np.nan)
        step = np.where(np.isfinite(slope) & (slope > 1e-6), (target - m1) / slope, 0.0)
        q0, m0 = q1, m1
        q1 = np.clip(q1 + step, 0.05 * q0, 4.0 * q0)  # bounded steps keep a poor slope estimate from diverging
        m1 = _mean_temp(env, q1, cop)
        runs += 1
    err = m1 - target
    if np.max(np.abs(err)) > _TOL_K:
        log.warning("heating-curve calibration of %s: mean temperature off the band's middle by up to %.2f K after "
                    "%d train-period runs", district.name, float(np.max(np.abs(err))), runs)
    env.close()
    return q1, {"target_mean_temp_c": target, "mean_temp_c": m1.tolist(), "runs": runs}
