"""Each house's design load `Q_d` for the load-curve hvac meanings (envs/hvac.py), calibrated on
the train period and cached.

`Q_d` [kW thermal at the mode's design temperature] is such that with x = 0.5 (the house's own
load line) held all train period, the house's mean indoor temperature is the comfort band's
middle, within `_TOL_K` [K]. In a district that does both (`hvac_mode: both`) each house has a
heating and a cooling `Q_d`: each hour its load line runs on the side of the dataset's own
demand (`DistrictStepper.demand_side`), and each side's `Q_d` brings the mean over that side's
hours to the band's middle (a side with fewer than `_MIN_SIDE_HOURS` hours keeps its start). Secant iterations solve every house in the same simulations (houses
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
from .hvac import BALANCE_C, COOLING_BALANCE_C, COOLING_DESIGN_C, DESIGN_C, SIDE_SIGN, heat_pump_cop, hvac_fraction

log = logging.getLogger(__name__)

CALIBRATION_VERSION = 2
_TOL_K = 0.25  # calibration stops when every house's mean temperature is this close to the target
_MAX_RUNS = 6  # train-period simulations at most
_MIN_SIDE_HOURS = 24  # in `both`: hours of a side's demand a house needs for that side to be calibrated


def by_side(q: np.ndarray, sides: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Design loads as cached ((N,), or (2, N) heating, cooling in `both`) -> (N,) per side."""
    q = np.asarray(q, dtype=float)
    return {sides[0]: q} if len(sides) == 1 else {side: q[j] for j, side in enumerate(sides)}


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
    band's middle. (N,); in `both` (2, N), the heating then the cooling side's (`by_side`)."""
    shape = (district.n_buildings,) if len(district.hvac_sides) == 1 else (2, district.n_buildings)

    def read(path):
        entry = json.loads(path.read_text())
        q = np.asarray(entry["design_load_kw"], dtype=float)
        if q.shape != shape or not np.all(np.isfinite(q) & (q > 0)):
            raise ValueError(f"design load {q.tolist()} does not fit the district")
        return entry

    def compute():
        q, report = _calibrate(calibration_district(district), data_dir)
        return {"hvac_mode": district.hvac_mode, "design_load_kw": q.tolist(), **report}

    entry = cached(design_load_path(district, data_dir), compute, read=read,
                   write=lambda path, v: path.write_text(json.dumps(v, indent=1)))
    return np.asarray(entry["design_load_kw"], dtype=float)


def _mean_temp(sim: DistrictStepper, design: dict, cop: dict, bounds: tuple[float, float],
               side: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Mean indoor temperature per side and house [degC] (S, N) over the period with x = 0.5
    held on each hour's side (design loads `design` [kW] per side), and the hours each mean is
    over (S, N). `side` (T, N): each window hour's side (+1, -1, 0 off) in `both`; None: the one
    side every hour. The power fractions pass through float32 and the action box, as an agent's
    float32 actions do."""
    sim.reset()
    n, sides = sim.n_buildings, sim.hvac_sides
    low, high = np.float32(bounds[0]), np.float32(bounds[1])
    total, hours = np.zeros((len(sides), n)), np.zeros((len(sides), n))
    for _ in range(sim.window.steps):
        t = sim.t
        x = np.full(n, 0.5) if side is None else 0.5 * side[t]
        frac = hvac_fraction(x, sim.t_out_c[t], {s: c[t] for s, c in cop.items()}, design, sim.side_nominal_kw,
                             sim.hvac_mode)
        hvac = np.clip(frac.astype(np.float32).astype(np.float64), low, high)
        temp = sim.step(hvac[None], np.zeros((1, n)))["indoor_temp_c"][0]
        on = np.ones((1, n), dtype=bool) if side is None else np.stack([side[t] > 0, side[t] < 0])
        total += np.where(on, temp, 0.0)
        hours += on
    return total / np.maximum(hours, 1), hours


def _calibrate(district, data_dir) -> tuple[np.ndarray, dict]:
    """Secant iterations on each house's Q_d, per side (houses do not interact thermally, so all
    of them are solved in the same simulations)."""
    sim = DistrictStepper(district, "train", data_dir)
    sides = district.hvac_sides
    cops = {side: heat_pump_cop(sim.buildings, side, sim.t_out_c) for side in sides}
    cop = {side: c for side, (c, _) in cops.items()}
    bands = district.house_bands  # each house's band middle
    target = float(np.mean(bands)) if isinstance(bands, tuple) else bands.mean(axis=1)
    # more heat warms a house, more cooling cools it
    sign = np.array([SIDE_SIGN[side] for side in sides])[:, None]
    bounds = district.hvac_bounds
    side = None if len(sides) == 1 else np.stack([sim.demand_side(t) for t in range(sim.window.end - sim.window.start + 1)])
    # Start from the heat pump's own output at the design temperature, scaled as the RBC's gain.
    q0 = np.stack([0.6 * sim.side_nominal_kw[s] * cops[s][1] for s in sides])
    q1 = np.stack([0.8 * sim.side_nominal_kw[s] * cops[s][1] for s in sides])
    run = lambda q: _mean_temp(sim, dict(zip(sides, q)), cop, bounds, side)  # noqa: E731
    (m0, hours), (m1, _) = run(q0), run(q1)
    fitted = hours >= (1 if side is None else _MIN_SIDE_HOURS)  # the sides and houses calibrated
    off = lambda m: np.where(fitted, m - target, 0.0)  # noqa: E731
    runs = 2
    while np.max(np.abs(off(m1))) > _TOL_K and runs < _MAX_RUNS:
        slope = (m1 - m0) / np.where(np.abs(q1 - q0) > 1e-9, q1 - q0, np.nan)
        step = np.where(fitted & np.isfinite(slope) & (sign * slope > 1e-6), (target - m1) / slope, 0.0)
        q0, m0 = q1, m1
        q1 = np.clip(q1 + step, 0.05 * q0, 4.0 * q0)  # bounded steps keep a poor slope estimate from diverging
        m1, _ = run(q1)
        runs += 1
    err = off(m1)
    if np.max(np.abs(err)) > _TOL_K:
        log.warning("load-curve calibration of %s: mean temperature off the band's middle by up to %.2f K after "
                    "%d train-period runs", district.name, float(np.max(np.abs(err))), runs)
    sim.close()
    report = {"target_mean_temp_c": np.asarray(target).tolist(), "runs": runs}
    if side is None:
        return q1[0], {**report, "mean_temp_c": m1[0].tolist()}
    return q1, {**report, "mean_temp_c": dict(zip(sides, m1.tolist())), "hours": dict(zip(sides, hours.tolist()))}
