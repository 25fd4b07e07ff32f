"""What a building agent's `hvac` action means, and the per-house calibration it needs.

The heat pump works on the side the district's season asks for (`DistrictConfig.hvac_mode`):
in a heating district `hvac` is in [0, 1], in a cooling district in [-1, 0] (CityLearn's sign:
negative cools). Below, x = |hvac|. Three meanings (`parallel_env(..., hvac_action=...)`):

- `"heating_curve"`: the thermal output follows a weather-compensated load curve,
  `Q = 2 x Q_d s(T_out)` [kW thermal], with `Q_d` the house's design load and `s` the curve's
  shape: in heating `(20 - T_out)+ / (20 - (-20))`, zero from the balance point 20 degC up, 1 at the
  design temperature -20 degC; in cooling, symmetric to it, `(T_out - 12)+ / (32 - 12)`. The
  cooling balance point is lower than the band because solar and internal gains keep a house
  needing cooling on mild days: in the Vermont houses' July-August cooling demand (daily means)
  it falls at 12-15 degC. `x = 0.5` is the house's own load line, 0 is off, 1 twice the load
  line; CityLearn is given the power fraction `Q / (COP(T_out) P_nom)`, clipped to [0, 1], with
  the sign of the mode. `Q_d` is calibrated per house on the train period only: with `x = 0.5`
  held all period, the house's mean indoor temperature is the comfort band's middle.
- `"power"`: CityLearn's own meaning, the fraction of the heat pump's nominal electric power
  (of its heating or its cooling device) made available for the hour. The RBC and the MPCs act
  in it (their laws and models are written in electric power).
- `"setpoint"` (default): x picks the hour's indoor setpoint across the comfort band, `T_sp = lo + x (hi - lo)`
  in heating and `hi - x (hi - lo)` in cooling (so x = 0.5 is the band's middle and a larger x
  asks for more of the device in both), and each house's local integrating (floating) loop holds
  it: every hour it moves the load curve's x by `SETPOINT_GAIN_PER_KH (T_sp - T_in)` in heating
  (`T_in - T_sp` in cooling), within [0, 1], from 0.5 (the house's load line) at reset; `T_in` is
  the indoor temperature the agent observed. It is the supervisory setting of building control
  (the agent sets, a local loop holds): a house that runs warm gets less heat until it sits at its
  setpoint, whatever its history, which neither a load-curve offset learned in January nor a
  proportional loop's standing offset gives a house whose response changes in February (README,
  B11). The loop's state (the curve's x) is the env's, not observed by the agents.

Why: CityLearn's autosized heat pumps are large for these houses. Held constant over 1-2 February
on vermont3, a power fraction of 0 leaves a mean violation of 9.7 K, 0.3 of 0.7 K, 0.5 (the
centre of a squashed Gaussian, and the mean of a uniform random warm-up) of 3.1 K and 1 of 10.7 K:
only about 0.15-0.35 of [0, 1] is comfortable, and that window moves with the weather. Cooling is
alike: over 1-3 July, cooling fractions 0 / 0.2 / 0.3 / 0.5 / 1 leave 7.3 / 1.0 / 0.5 / 1.4 / 6.6 K.
A learner that starts at the centre of its action box should start near comfort.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from .cache import cache_dir, cached, dataset_fingerprint, key

log = logging.getLogger(__name__)

HVAC_ACTIONS = ("heating_curve", "power", "setpoint")
LOAD_CURVE_ACTIONS = ("heating_curve", "setpoint")  # the meanings that need the calibrated design load
# The learners' meaning unless a config says otherwise, chosen on January runs only: at the full
# budget on vermont25 the SPEC reward of the frozen policy's January episode was -120 (MAPPO) and
# -115.5 (I-SAC) in `setpoint`, against -176 to -246 (MAPPO) and -325 to -354 (I-SAC) in
# `heating_curve` (README, "What the hvac action means").
DEFAULT_HVAC_ACTION = "setpoint"
BALANCE_C = 20.0  # outdoor temperature at which the heating curve asks for no heat, degC
DESIGN_C = -20.0  # design outdoor temperature for heating, degC (the RBC's T_design)
COOLING_BALANCE_C = 12.0  # outdoor temperature below which the cooling curve asks for no cooling, degC
COOLING_DESIGN_C = 32.0  # design outdoor temperature for cooling, degC (Burlington VT's 0.4 % is about 31)
CALIBRATION_VERSION = 2
# The setpoint loop's integral gain: the load curve's x moves this much per K of setpoint error
# each hour [1/(K h)]. Chosen on January runs only (vermont25), by the comfort the loop keeps
# under uniform random setpoints, redrawn per house and hour (the exploration a learner starts
# from): 0.03 / 0.04 / 0.05 / 0.07 left 13.7 / 12.2 / 12.3 / 31.8 K.h per house, the last with
# house 7 in an hour-to-hour limit cycle (CityLearn's LSTM houses oscillate under a stiff loop).
# Every loop with a proportional term tried (0.005-0.035 /K, integral gains 0-0.07) did worse
# under random setpoints (12.3-82.9 K.h); a proportional-only loop also leaves a standing
# offset (0.035 /K, this meaning before 2026-12-18: B11 2,476 K.h in February, README). The
# cooling season uses the same gain, untuned.
SETPOINT_GAIN_PER_KH = 0.04
SETPOINT_LOOP_START_X = 0.5  # the loop's load-curve x at reset: each house's load line
_TOL_K = 0.25  # calibration stops when every house's mean temperature is this close to the target
_MAX_RUNS = 6  # train-period simulations at most


def curve(t_out_c, mode: str = "heating") -> np.ndarray:
    """The load curve's shape s(T_out): in heating 0 at `BALANCE_C` and above, 1 at `DESIGN_C`;
    in cooling 0 at `COOLING_BALANCE_C` and below, 1 at `COOLING_DESIGN_C`."""
    t = np.asarray(t_out_c, dtype=float)
    if mode == "heating":
        return np.maximum(BALANCE_C - t, 0.0) / (BALANCE_C - DESIGN_C)
    return np.maximum(t - COOLING_BALANCE_C, 0.0) / (COOLING_DESIGN_C - COOLING_BALANCE_C)


def design_temperature_c(mode: str) -> float:
    return DESIGN_C if mode == "heating" else COOLING_DESIGN_C


def check_hvac_action(mode: str) -> str:
    if mode not in HVAC_ACTIONS:
        raise ValueError(f"hvac_action {mode!r} is not one of {list(HVAC_ACTIONS)}")
    return mode


def hvac_device(building, mode: str):
    """The CityLearn device that serves `mode` in a building."""
    return building.heating_device if mode == "heating" else building.cooling_device


def heat_pump_cop(env) -> tuple[np.ndarray, np.ndarray]:
    """COP of the district's mode per house: over the env's window (T, N) and at the mode's
    design temperature (N,)."""
    mode = env.district.hvac_mode
    heating = mode == "heating"
    devices = [hvac_device(b, mode) for b in env.citylearn_env.buildings]
    series = np.stack([np.asarray(d.get_cop(env._t_out, heating=heating), dtype=float) for d in devices], axis=1)
    design = np.array([float(d.get_cop(design_temperature_c(mode), heating=heating)) for d in devices])
    return series, design


def power_fraction(x: np.ndarray, t_out_c: float, cop: np.ndarray, design_load_kw: np.ndarray,
                   nominal_kw: np.ndarray, mode: str = "heating") -> np.ndarray:
    """Load-curve actions x (N,) -> CityLearn's power fractions (N,) at outdoor temperature
    `t_out_c`, signed as the mode (x <= 0 in cooling, >= 0 in heating)."""
    sign = 1.0 if mode == "heating" else -1.0
    load_kw = 2.0 * np.abs(np.asarray(x, dtype=float)) * design_load_kw * curve(t_out_c, mode)
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(nominal_kw > 0, load_kw / (cop * nominal_kw), 0.0)
    return sign * np.clip(frac, 0.0, 1.0)


def setpoint_curve_action(x: np.ndarray, indoor_c: np.ndarray, band: tuple[float, float],
                          loop_x: np.ndarray, mode: str = "heating") -> np.ndarray:
    """One hour of the setpoint loop: setpoint actions x (..., N), the indoor temperatures the
    agents observed [degC] and the loop's last load-curve x (..., N, unsigned) -> this hour's
    load-curve x, signed as the mode (`power_fraction` takes it; its magnitude is the next hour's
    `loop_x`)."""
    lo, hi = band
    a = np.abs(np.asarray(x, dtype=float))
    if mode == "heating":
        error = lo + a * (hi - lo) - np.asarray(indoor_c, dtype=float)
    else:
        error = np.asarray(indoor_c, dtype=float) - (hi - a * (hi - lo))
    sign = 1.0 if mode == "heating" else -1.0
    return sign * np.clip(loop_x + SETPOINT_GAIN_PER_KH * error, 0.0, 1.0)


def design_load_factor(options: dict | None, shape: tuple, hvac_action: str) -> np.ndarray:
    """The episode's factor on each house's design load from reset `options` (ones without it).
    Only load-curve actions have a design load to scale."""
    # Other keys are ignored, as PettingZoo expects of an env (its API test passes {"options": 1}).
    value = (options or {}).get("design_load_factor")
    if value is None:
        return np.ones(shape)
    f = np.asarray(value, dtype=float)
    if hvac_action not in LOAD_CURVE_ACTIONS:
        raise ValueError(f"design_load_factor needs a load-curve hvac_action {list(LOAD_CURVE_ACTIONS)}, "
                         f"not {hvac_action!r}")
    if f.shape != shape or not np.all(np.isfinite(f) & (f > 0)):
        raise ValueError(f"design_load_factor must be positive and finite of shape {shape}, got {f.tolist()}")
    return f


def design_load_path(district, data_dir: str | Path | None = None) -> Path:
    """Where the calibrated design loads of `district` are cached."""
    import citylearn

    k = key(CALIBRATION_VERSION, citylearn.__version__, district.to_dict(), BALANCE_C, DESIGN_C, COOLING_BALANCE_C,
            COOLING_DESIGN_C, _TOL_K, _MAX_RUNS, dataset_fingerprint(district, data_dir))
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
        q, report = _calibrate(district, data_dir)
        return {"hvac_mode": district.hvac_mode, "design_load_kw": q.tolist(), **report}

    entry = cached(design_load_path(district, data_dir), compute, read=read,
                   write=lambda path, v: path.write_text(json.dumps(v, indent=1)))
    return np.asarray(entry["design_load_kw"], dtype=float)


def _mean_temp(env, design, cop) -> np.ndarray:
    """Mean indoor temperature per house over the period with x = 0.5 held (design load `design`)."""
    env.reset()
    total = np.zeros(env.n_buildings)
    mode = env.district.hvac_mode
    while env.agents:
        t = env.time_step
        frac = power_fraction(np.full(env.n_buildings, 0.5), env._t_out[t], cop[t], design, env.hvac_nominal_kw, mode)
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
    sign = district.hvac_sign  # more heat warms a house, more cooling cools it
    # Start from the heat pump's own output at the design temperature, scaled as the RBC's gain.
    q0 = 0.6 * env.hvac_nominal_kw * cop_design
    q1 = 0.8 * env.hvac_nominal_kw * cop_design
    m0, m1 = _mean_temp(env, q0, cop), _mean_temp(env, q1, cop)
    runs = 2
    while np.max(np.abs(m1 - target)) > _TOL_K and runs < _MAX_RUNS:
        slope = (m1 - m0) / np.where(np.abs(q1 - q0) > 1e-9, q1 - q0, np.nan)
        step = np.where(np.isfinite(slope) & (sign * slope > 1e-6), (target - m1) / slope, 0.0)
        q0, m0 = q1, m1
        q1 = np.clip(q1 + step, 0.05 * q0, 4.0 * q0)  # bounded steps keep a poor slope estimate from diverging
        m1 = _mean_temp(env, q1, cop)
        runs += 1
    err = m1 - target
    if np.max(np.abs(err)) > _TOL_K:
        log.warning("load-curve calibration of %s: mean temperature off the band's middle by up to %.2f K after "
                    "%d train-period runs", district.name, float(np.max(np.abs(err))), runs)
    env.close()
    return q1, {"target_mean_temp_c": target, "mean_temp_c": m1.tolist(), "runs": runs}
