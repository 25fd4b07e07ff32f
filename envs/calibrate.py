"""Each house's design load `Q_d` for the load-curve hvac meanings (envs/hvac.py), calibrated on
the train period and cached.

`Q_d` [kW thermal at the mode's design temperature] is such that with x = 0.5 (the house's own
load line) held all train period, the house's mean indoor temperature is the comfort band's
middle, within `_TOL_K` [K]. Secant iterations solve every house in the same simulations (houses
do not interact thermally), each one train-period run of the district on the `fast` backend
(envs/backends.py) in CityLearn's power fractions.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from pathlib import Path

import numpy as np

from .backends import DistrictStepper
from .cache import cache_dir, cached, dataset_fingerprint, key
from .hvac import BALANCE_C, COOLING_BALANCE_C, COOLING_DESIGN_C, DESIGN_C, heat_pump_cop, power_fraction

log = logging.getLogger(__name__)

CALIBRATION_VERSION = 2
_TOL_K = 0.25  # calibration stops when every house's mean temperature is this close to the target
_MAX_RUNS = 6  # train-period simulations at most


def calibration_district(district):
    """The district the calibration simulates: its train period cut to `calibration_days`, its
    other periods kept (the heat pumps are sized over the span of them all, envs/simulation.py),
    its reference dropped (no part of it): a run's fitting district (`runner.fit_district`) and
    its evaluation district share one calibration."""
    train = district.period("train")
    days = district.calibration_days or train.days
    return dataclasses.replace(district, periods={**district.periods, "train": dataclasses.replace(train, days=days)},
                               calibration_days=None, reference=None)


def design_load_path(district, data_dir: str | Path | None = None) -> Path:
    """Where the calibrated design loads of `district` are cached."""
    import citylearn

    k = key(CALIBRATION_VERSION, citylearn.__version__, calibration_district(district).to_dict(), BALANCE_C, DESIGN_C,
            COOLING_BALANCE_C, COOLING_DESIGN_C, _TOL_K, _MAX_RUNS, dataset_fingerprint(district, data_dir))
    return cache_dir() / f"design_load_{district.name}_{k}.json"


def design_load_kw(district, data_dir: str | Path | None = None) -> np.ndarray:
    """Each house's design load `Q_d` [kW thermal at the mode's design temperature], calibrated
    on the train period (cached): with x = 0.5 all period, its mean indoor temperature is the
    band's middle."""

    def read(path):
        entry = json.loads(path.read_text())
        q = np.asarray(entry["design_load_kw"], dtype=float)
        if q.shape != (district.n_buildings,) or not np.all(np.isfinite(q) & (q > 0)):
            raise ValueError(f"design load {q.tolist()} does not fit the district")
        return entry

    def compute():
        q, report = _calibrate(calibration_district(district), data_dir)
        return {"hvac_mode": district.hvac_mode, "design_load_kw": q.tolist(), **report}

    entry = cached(design_load_path(district, data_dir), compute, read=read,
                   write=lambda path, v: path.write_text(json.dumps(v, indent=1)))
    return np.asarray(entry["design_load_kw"], dtype=float)


def _mean_temp(sim: DistrictStepper, design: np.ndarray, cop: np.ndarray, bounds: tuple[float, float]) -> np.ndarray:
    """Mean indoor temperature per house [degC] over the period with x = 0.5 held (design load
    `design` [kW]). The power fractions pass through float32 and the action box, as an agent's
    float32 actions do."""
    sim.reset()
    n = sim.n_buildings
    low, high = np.float32(bounds[0]), np.float32(bounds[1])
    total = np.zeros(n)
    for _ in range(sim.window.steps):
        t = sim.t
        frac = power_fraction(np.full(n, 0.5), sim.t_out_c[t], cop[t], design, sim.hvac_nominal_kw, sim.hvac_mode)
        hvac = np.clip(frac.astype(np.float32).astype(np.float64), low, high)
        total += sim.step(hvac[None], np.zeros((1, n)))["indoor_temp_c"][0]
    return total / sim.window.steps


def _calibrate(district, data_dir) -> tuple[np.ndarray, dict]:
    """Secant iterations on each house's Q_d (houses do not interact thermally, so all of them are
    solved in the same simulations)."""
    sim = DistrictStepper(district, "train", data_dir)
    cop, cop_design = heat_pump_cop(sim.buildings, district.hvac_mode, sim.t_out_c)
    bands = district.house_bands  # each house's band middle
    target = float(np.mean(bands)) if isinstance(bands, tuple) else bands.mean(axis=1)
    sign = district.hvac_sign  # more heat warms a house, more cooling cools it
    bounds = district.hvac_bounds
    # Start from the heat pump's own output at the design temperature, scaled as the RBC's gain.
    q0 = 0.6 * sim.hvac_nominal_kw * cop_design
    q1 = 0.8 * sim.hvac_nominal_kw * cop_design
    m0, m1 = _mean_temp(sim, q0, cop, bounds), _mean_temp(sim, q1, cop, bounds)
    runs = 2
    while np.max(np.abs(m1 - target)) > _TOL_K and runs < _MAX_RUNS:
        slope = (m1 - m0) / np.where(np.abs(q1 - q0) > 1e-9, q1 - q0, np.nan)
        step = np.where(np.isfinite(slope) & (sign * slope > 1e-6), (target - m1) / slope, 0.0)
        q0, m0 = q1, m1
        q1 = np.clip(q1 + step, 0.05 * q0, 4.0 * q0)  # bounded steps keep a poor slope estimate from diverging
        m1 = _mean_temp(sim, q1, cop, bounds)
        runs += 1
    err = m1 - target
    if np.max(np.abs(err)) > _TOL_K:
        log.warning("load-curve calibration of %s: mean temperature off the band's middle by up to %.2f K after "
                    "%d train-period runs", district.name, float(np.max(np.abs(err))), runs)
    sim.close()
    return q1, {"target_mean_temp_c": np.asarray(target).tolist(), "mean_temp_c": m1.tolist(), "runs": runs}
