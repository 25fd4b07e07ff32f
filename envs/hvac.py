"""What a building agent's `hvac` action means (its calibrated design loads: envs/calibrate.py).

The heat pump works on the side the district's season asks for (`DistrictConfig.hvac_mode`):
in a heating district `hvac` is in [0, 1], in a cooling district in [-1, 0] (CityLearn's sign:
negative cools), and in a district that does both (`hvac_mode: both`) in [-1, 1], where the
sign picks the side hour by hour. Below, x = |hvac|. Three meanings (`parallel_env(..., hvac_action=...)`):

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
  proportional loop's standing offset gives a house whose response changes in February (docs/environment.md,
  B11). The loop's state (the curve's x) is the env's, observed by the agents only with the env
  option `observe_loop` (envs/observations.py `LOOP_NAME`). In `both` the action is in [-1, 1]
  and picks `T_sp = lo + (hvac + 1) / 2 (hi - lo)` (0 is the band's middle, +1 its top), and the
  loop holds the heat pump's signed power fraction (> 0 the heating device's, < 0 the cooling
  device's), moved by `SETPOINT_GAIN_BOTH_PER_KH (T_sp - T_in)` every hour within [-1, 1]: it heats
  while the house needs heat to sit at its setpoint and cools once the house runs warm with the
  heat off, as a thermostat with one setpoint and both devices does. It starts at reset from the
  fraction that delivers the dataset's own demand at the period's first hour. Not the load
  curves: their balance points (20 degC heating, 12 degC cooling) fit one season, but in a mild
  climate a house needs heat on nights above 12 degC and cooling on sunny days below 20 degC,
  where the curves give little: on california3_summer's August days the load-curve loop left 50 %
  of house-hours out of band.

Why: CityLearn's autosized heat pumps are large for these houses. Held constant over 1-2 February
on vermont3, a power fraction of 0 leaves a mean violation of 9.7 K, 0.3 of 0.7 K, 0.5 (the
centre of a squashed Gaussian, and the mean of a uniform random warm-up) of 3.1 K and 1 of 10.7 K:
only about 0.15-0.35 of [0, 1] is comfortable, and that window moves with the weather. Cooling is
alike: over 1-3 July, cooling fractions 0 / 0.2 / 0.3 / 0.5 / 1 leave 7.3 / 1.0 / 0.5 / 1.4 / 6.6 K.
A learner that starts at the centre of its action box should start near comfort.
"""

from __future__ import annotations

import numpy as np

HVAC_ACTIONS = ("heating_curve", "power", "setpoint")
LOAD_CURVE_ACTIONS = ("heating_curve", "setpoint")  # the meanings that need the calibrated design load
# The learners' meaning unless a config says otherwise, chosen on January runs only: at the full
# budget on vermont25 the SPEC reward of the frozen policy's January episode was -120 (MAPPO) and
# -115.5 (I-SAC) in `setpoint`, against -176 to -246 (MAPPO) and -325 to -354 (I-SAC) in
# `heating_curve` (docs/environment.md, "Actions").
DEFAULT_HVAC_ACTION = "setpoint"
BALANCE_C = 20.0  # outdoor temperature at which the heating curve asks for no heat, degC
DESIGN_C = -20.0  # design outdoor temperature for heating, degC (the RBC's T_design)
COOLING_BALANCE_C = 12.0  # outdoor temperature below which the cooling curve asks for no cooling, degC
COOLING_DESIGN_C = 32.0  # design outdoor temperature for cooling, degC (Burlington VT's 0.4 % is about 31)
# The setpoint loop's integral gain: the load curve's x moves this much per K of setpoint error
# each hour [1/(K h)]. Chosen on January runs only (vermont25), by the comfort the loop keeps
# under uniform random setpoints, redrawn per house and hour (the exploration a learner starts
# from): 0.03 / 0.04 / 0.05 / 0.07 left 13.7 / 12.2 / 12.3 / 31.8 K.h per house, the last with
# house 7 in an hour-to-hour limit cycle (CityLearn's LSTM houses oscillate under a stiff loop).
# Every loop with a proportional term tried (0.005-0.035 /K, integral gains 0-0.07) did worse
# under random setpoints (12.3-82.9 K.h); a proportional-only loop also leaves a standing
# offset (0.035 /K, this meaning before 2026-12-18: B11 2,476 K.h in February, docs/environment.md). The
# cooling season uses the same gain, untuned.
SETPOINT_GAIN_PER_KH = 0.04
SETPOINT_LOOP_START_X = 0.5  # the loop's load-curve x at reset: each house's load line
# The `both` loop's integral gain on the power fraction [1/(K h)], chosen on the train periods of
# california25 (January) and california25_summer (July) only, as the one-side gain was: by the
# comfort under uniform random setpoints per house and hour, 0.07 / 0.1 / 0.15 left 31.1 / 26.4 /
# 69.2 K.h per house in January and 60.7 / 60.3 / 141.8 in July (benchmarks/setpoint_gain.py;
# docs/environment.md, "Both sides").
SETPOINT_GAIN_BOTH_PER_KH = 0.1
SIDE_SIGN = {"heating": 1.0, "cooling": -1.0}  # CityLearn's sign of each side's action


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
    """The CityLearn device that serves `mode` (a side: heating or cooling) in a building."""
    return building.heating_device if mode == "heating" else building.cooling_device


def heat_pump_cop(buildings, mode: str, t_out_c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """COP of the `mode` device of each CityLearn building: at the outdoor temperatures `t_out_c`
    (T,) [degC], (T, N), and at the mode's design temperature, (N,)."""
    heating = mode == "heating"
    devices = [hvac_device(b, mode) for b in buildings]
    series = np.stack([np.asarray(d.get_cop(t_out_c, heating=heating), dtype=float) for d in devices], axis=1)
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


def hvac_fraction(x: np.ndarray, t_out_c: float, cop: dict, design_load_kw: dict, nominal_kw: dict,
                  mode: str = "heating") -> np.ndarray:
    """Signed load-curve actions x (..., N) -> CityLearn's power fractions, each side's (`cop`,
    `design_load_kw`, `nominal_kw`: per side, (N,)) where x has its sign; `power_fraction` in one
    side's district."""
    if mode != "both":
        return power_fraction(x, t_out_c, cop[mode], design_load_kw[mode], nominal_kw[mode], mode)
    x = np.asarray(x, dtype=float)
    return sum(power_fraction(np.maximum(SIDE_SIGN[side] * x, 0.0), t_out_c, cop[side], design_load_kw[side],
                              nominal_kw[side], side) for side in ("heating", "cooling"))


def electric_kwh(u: np.ndarray, nominal_kw: dict, mode: str = "heating") -> np.ndarray:
    """Power fractions u (..., N) -> the heat pump's commanded electric energy over an hour [kWh],
    signed as u (< 0 cooling): u P, with P the side's device in `both` (`nominal_kw`: (N,) per side)."""
    u = np.asarray(u, dtype=float)
    if mode != "both":
        return u * nominal_kw[mode]
    return np.where(u > 0, u * nominal_kw["heating"], u * nominal_kw["cooling"])


def setpoint_curve_action(x: np.ndarray, indoor_c: np.ndarray, band: tuple[float, float],
                          loop_x: np.ndarray, mode: str = "heating") -> np.ndarray:
    """One hour of the setpoint loop: setpoint actions x (..., N), the indoor temperatures the
    agents observed [degC] and the loop's last load-curve x (..., N, unsigned; signed in `both`)
    -> this hour's load-curve x, signed as the mode (`power_fraction` takes it; its magnitude is
    the next hour's `loop_x`); in `both` this hour's signed power fraction, which is the next
    hour's `loop_x`."""
    from coordbench.metrics import band_bounds

    lo, hi = band_bounds(band)  # one band, or one per house
    if mode == "both":  # the loop holds the signed power fraction itself
        setpoint = lo + 0.5 * (np.asarray(x, dtype=float) + 1.0) * (hi - lo)
        return np.clip(loop_x + SETPOINT_GAIN_BOTH_PER_KH * (setpoint - np.asarray(indoor_c, dtype=float)), -1.0, 1.0)
    a = np.abs(np.asarray(x, dtype=float))
    if mode == "heating":
        error = lo + a * (hi - lo) - np.asarray(indoor_c, dtype=float)
    else:
        error = np.asarray(indoor_c, dtype=float) - (hi - a * (hi - lo))
    sign = 1.0 if mode == "heating" else -1.0
    return sign * np.clip(loop_x + SETPOINT_GAIN_PER_KH * error, 0.0, 1.0)


def needs_design_load(hvac_action: str, mode: str = "heating") -> bool:
    """Whether the meaning runs on the calibrated load curves: `heating_curve`, and `setpoint`
    but in `both` (whose loop holds a power fraction)."""
    return hvac_action == "heating_curve" or (hvac_action == "setpoint" and mode != "both")


def design_load_factor(options: dict | None, shape: tuple, hvac_action: str, mode: str = "heating") -> np.ndarray:
    """The episode's factor on each house's design load from reset `options` (ones without it).
    Only load-curve actions have a design load to scale."""
    # Other keys are the other options' (unknown ones are refused in envs/core.py `check_reset_options`).
    value = (options or {}).get("design_load_factor")
    if value is None:
        return np.ones(shape)
    f = np.asarray(value, dtype=float)
    if hvac_action in LOAD_CURVE_ACTIONS and not needs_design_load(hvac_action, mode):
        raise ValueError("design_load_factor scales the load curves' design load; in a district that heats and "
                         "cools (hvac_mode both) the setpoint loop holds a power fraction, with no design load")
    if hvac_action not in LOAD_CURVE_ACTIONS:
        raise ValueError(f"design_load_factor needs a load-curve hvac_action {list(LOAD_CURVE_ACTIONS)}, "
                         f"not {hvac_action!r}")
    if f.shape != shape or not np.all(np.isfinite(f) & (f > 0)):
        raise ValueError(f"design_load_factor must be positive and finite of shape {shape}, got {f.tolist()}")
    return f
