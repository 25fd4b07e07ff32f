"""The district at the array level, which every adapter steps: the PettingZoo env
(envs/parallel_env.py), the vector env (envs/vector.py) and the TorchRL env (envs/torchrl_batch.py).

`DistrictCore(copies=E, district=..., period=...)` is E copies of a district over a period, from
the same start (CityLearn's pre-roll), with no notion of agents: actions and results are arrays
(E, N), buildings in district order.
- `hvac` in the `hvac_action` meaning (envs/hvac.py; load-curve meanings with the calibrated
  design loads of envs/calibrate.py), in [0, 1] in a heating district, [-1, 0] in a cooling
  one and [-1, 1] in one that does both; `battery` in [-1, 1], a fraction of the battery's nominal power times one hour.
- One hour: the meaning turned into CityLearn's power fractions, stepped on the backend
  (envs/backends.py), and each building's reward terms (envs/reward.py) against this episode's
  r_k [kWh] (envs/reference.py, from the uncontrolled run of envs/uncontrolled.py).
- Observations (E, N, O) and district state (E, S) in envs/observations.py's layout; with
  `observe_loop` (the `setpoint` meaning only) both end with the setpoint loops' state `loop_x`.
- `reset(options)` takes one dict of reset options per copy: `design_load_factor` (N,) and
  `reference_scale` (K,), training randomisations for that episode only; any other key is refused.
Checking actions (real numbers, shape, finite values, the box) is the adapters' (`clip` for
arrays, `real_actions` for what is not a real number: str, complex, bool).
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from coordbench.text import shown

from .backends import DEFAULT_BACKEND, DistrictStepper, check_backend
from .calibrate import by_side, design_load_kw
from .district import DistrictConfig, load_district
from .hvac import (DEFAULT_HVAC_ACTION, SETPOINT_LOOP_START_X, check_hvac_action, design_load_factor, heat_pump_cop,
                   hvac_fraction, needs_design_load, setpoint_curve_action)
from .observations import SHARED_NAMES, observation_array, observation_names, state_array, state_names
from .reference import Reference, make_reference, reference_scale
from .reward import PER_HOUSE_TRACKING, RewardConfig, house_shares, narrowed_band, reward_terms
from .uncontrolled import run_baseline

_REFERENCE = SHARED_NAMES.index("reference_kwh")  # its column among the shared features


class ActionError(ValueError):
    """An action that cannot be applied (NaN/inf, not a real number, wrong shape, missing agent)."""


# The reset options an episode takes (each copy's dict; `DistrictCore.episode_options`).
RESET_OPTIONS = ("design_load_factor", "reference_scale")
# numpy kinds of values that are not real numbers, which float64 would read silently: str
# ('0.5' read as 0.5), bytes, complex (1+2j read as 1, with a warning), bool (True read as 1).
_NOT_REAL = {"U": "str", "S": "bytes", "c": "complex", "b": "bool"}
_NOT_REAL_TYPES = (str, bytes, complex, bool, np.bool_, np.complexfloating)


def real_actions(value, what: str) -> np.ndarray:
    """`value` (an array, a list, a number, a tensor) as a float64 array, as before, refusing
    what is not made of real numbers (str, bytes, complex, bool) with an `ActionError` on `what`."""
    try:
        a = np.asarray(value)
        kind = _NOT_REAL.get(a.dtype.kind)
        if kind is None and a.dtype.kind == "O":
            bad = next((x for x in a.reshape(-1) if isinstance(x, _NOT_REAL_TYPES)), None)
            kind = None if bad is None else type(bad).__name__
        if kind is not None:
            raise ActionError(f"{what} must be real numbers, got {kind}: {shown(value)}")
        return np.asarray(a, dtype=np.float64)
    except (ValueError, TypeError) as err:
        if isinstance(err, ActionError):
            raise
        raise ActionError(f"{what} is not an array of real numbers ({type(err).__name__}: "
                          f"{str(err).splitlines()[0][:200] if str(err) else ''})") from None


def check_reset_options(options, ignored: tuple[str, ...] = ()) -> None:
    """One copy's reset options: None or a dict of `RESET_OPTIONS` (keys in `ignored` are let
    through); anything else is refused naming the option, so a misspelt one is not a silent default."""
    if options is None:
        return
    if not isinstance(options, Mapping):
        raise ValueError(f"reset options must be a dict (of {', '.join(RESET_OPTIONS)}), got "
                         f"{type(options).__name__}")
    unknown = [k for k in options if k not in RESET_OPTIONS and k not in ignored]
    if unknown:
        raise ValueError(f"unknown reset option {shown(unknown[0])} (known: {', '.join(RESET_OPTIONS)})")


def check_observe_loop(observe_loop, hvac_action: str, owner: str = "") -> bool:
    """The env option `observe_loop`: a bool, True only where a setpoint loop runs (`setpoint`);
    `owner` (a controller's name) heads the error of a config that sets it."""
    head = f"{owner}: " if owner else ""
    if not isinstance(observe_loop, (bool, np.bool_)):
        raise ValueError(f"{head}observe_loop must be true or false, got {shown(observe_loop)}")
    if observe_loop and hvac_action != "setpoint":
        raise ValueError(f"{head}observe_loop observes the setpoint loop, which only hvac_action 'setpoint' runs, "
                         f"not {hvac_action!r}")
    return bool(observe_loop)


def check_copies(copies, backend: str) -> None:
    """The arguments of the adapters of many copies (vector, TorchRL): a positive number of copies
    on the `fast` or `stacked` backend (CityLearn's own step runs one copy)."""
    if not isinstance(copies, int) or copies < 1:
        raise ValueError(f"copies must be a positive integer, got {copies!r}")
    if backend not in ("fast", "stacked"):
        raise ValueError(f"a vector env steps on backend 'fast' or 'stacked', not {backend!r}")


class DistrictCore:
    """E copies of a district's period, stepped in arrays (E, N)."""

    def __init__(self, *, copies: int = 1, district: str | Path | DistrictConfig = "vermont25", period: str = "train",
                 reference: str | Mapping | Reference | None = None, reward: RewardConfig = RewardConfig(),
                 data_dir: str | Path | None = None, hvac_action: str = DEFAULT_HVAC_ACTION,
                 citylearn_shortcuts: bool = True, backend: str = DEFAULT_BACKEND, observe_loop: bool = False):
        self.backend = check_backend(backend)
        self.hvac_action = check_hvac_action(hvac_action)
        self.observe_loop = check_observe_loop(observe_loop, self.hvac_action)
        self.district = load_district(district)
        self.data_dir = data_dir  # None: COORDBENCH_DATA_DIR, else CityLearn downloads by name
        self.period = period
        self.reward_config = reward
        self.comfort_band = self.district.comfort_band_c  # degC, the district's
        self.house_bands = self.district.house_bands  # degC: that band, or (N, 2) a band per house
        narrowed_band(self.house_bands, reward.comfort_margin_k)  # refused here, not at the first step
        self.citylearn_shortcuts = citylearn_shortcuts
        self.stepper = DistrictStepper(self.district, period, data_dir, backend=backend, copies=copies,
                                       shortcuts=citylearn_shortcuts)
        sim = self.stepper
        self.copies, self.citylearn_env, self.window = copies, sim.citylearn_env, sim.window
        self.n_buildings = sim.n_buildings
        # the names of the observation's and the state's entries (envs/observations.py)
        self.observation_names = observation_names(self.observe_loop)
        self.state_names = state_names(self.n_buildings, self.observe_loop)
        self.baseline = run_baseline(self.district, period, data_dir)
        # as given (a name, a name with parameters, a Reference; None: the district's): copies are built with it
        self.reference = self.district.reference_name if reference is None else reference
        self.reference_signal = make_reference(self.reference, self.district)
        self.reference_kwh = np.asarray(self.reference_signal.values(self.baseline), dtype=np.float64)
        if self.reference_kwh.shape != (self.window.steps,):
            raise ValueError(f"reference gives shape {self.reference_kwh.shape}, expected ({self.window.steps},)")
        # each house's share of r_k, read by the per-house tracking credits only (envs/reward.py)
        self.house_shares = house_shares(self.baseline.traces["net_load_kwh"]) \
            if reward.tracking_credit in PER_HOUSE_TRACKING else None
        self.hvac_mode, self.hvac_sign, self.hvac_sides = self.district.hvac_mode, self.district.hvac_sign, \
            self.district.hvac_sides
        self.side_nominal_kw = sim.side_nominal_kw  # kW electric, (N,) per side the season drives
        self.hvac_nominal_kw = sim.hvac_nominal_kw  # the one side's (N,); None in `both`
        self.battery_capacity_kwh = np.array([b.electrical_storage.capacity for b in sim.buildings])
        self.battery_nominal_kw = np.array([b.electrical_storage.nominal_power for b in sim.buildings])
        hvac_low, hvac_high = self.district.hvac_bounds
        self.action_low, self.action_high = np.array([hvac_low, -1.0]), np.array([hvac_high, 1.0])  # (hvac, battery)
        w, es = sim.buildings[0].weather, sim.buildings[0].energy_simulation
        self.t_out_c = sim.t_out_c  # (T,) over the window, degC
        self._t_fc = np.stack([np.asarray(getattr(w, f"outdoor_dry_bulb_temperature_predicted_{j}"), dtype=np.float64)
                               for j in (1, 2, 3)], axis=1)
        self._hour = np.asarray(es.hour, dtype=np.float64)
        self._day = np.asarray(es.day_type, dtype=np.float64)
        # (T, N) per side the season drives
        self.side_cop = {side: heat_pump_cop(sim.buildings, side, self.t_out_c)[0] for side in self.hvac_sides}
        # kW thermal at the design temperature, per house, (N,) ((2, N) in `both`: heating, cooling);
        # only the load-curve meanings need it
        self.load_curves = needs_design_load(self.hvac_action, self.hvac_mode)
        self.design_load_kw = design_load_kw(self.district, data_dir) if self.load_curves else None
        self.side_design_kw = None if self.design_load_kw is None else by_side(self.design_load_kw, self.hvac_sides)
        # this episode's, per copy (reset options)
        self.design_load_factor = np.ones((copies, self.n_buildings))  # the factor on `design_load_kw`
        self.episode_reference_kwh = np.repeat(self.reference_kwh[None], copies, axis=0)  # r_k (E, K), kWh
        self.last = None  # the step fields of the hour just simulated, each (E, N)
        self.time_step = 0  # the window's hour index (CityLearn's time step) of the next action
        self.loop_x = None  # each copy's setpoint loops: the load curve's x (E, N), unsigned (signed in `both`)
        self.done = True
        self.terms = None  # (tracking, comfort) of each building agent's last reward: (E,) or (E, N), and (E, N)

    # -- episode ----------------------------------------------------------------------------

    def episode_options(self, options: list[dict | None] | None,
                        ignored: tuple[str, ...] = ()) -> tuple[np.ndarray, np.ndarray]:
        """Each copy's reset options, checked (unknown keys refused, but those in `ignored`): the
        design-load factors (E, N) and the factors on r_k (E, K), ones where not given."""
        per_copy = options or [None] * self.copies
        if len(per_copy) != self.copies:
            raise ValueError(f"reset options for {len(per_copy)} copies, the env has {self.copies}")
        for o in per_copy:
            check_reset_options(o, ignored)
        factor = np.stack([design_load_factor(o, (self.n_buildings,), self.hvac_action, self.hvac_mode)
                           for o in per_copy])
        scale = np.stack([reference_scale(o, self.window.steps) for o in per_copy])
        return factor, scale

    def reset(self, options: list[dict | None] | None = None, ignored: tuple[str, ...] = ()) -> None:
        """Every copy back to the period's first hour (CityLearn's pre-roll run once)."""
        self.design_load_factor, scale = self.episode_options(options, ignored)
        self.episode_reference_kwh = self.reference_kwh * scale  # exact where scale is 1
        self.last = self.stepper.reset()
        self.time_step = self.stepper.t
        # in `both` the power fraction of the dataset's own demand at the first hour
        start = SETPOINT_LOOP_START_X if self.hvac_mode != "both" else self.stepper.ideal_load_hvac(self.time_step)
        self.loop_x = np.broadcast_to(start, (self.copies, self.n_buildings)).copy()  # each copy's setpoint loops
        self.terms = (np.zeros(self.copies), np.zeros((self.copies, self.n_buildings)))
        self.done = False

    def step(self, hvac: np.ndarray, battery: np.ndarray) -> np.ndarray:
        """One hour of every copy from checked actions (E, N) in the agents' units; returns each
        building agent's reward (E, N). The step fields are then in `last`, the terms in `terms`."""
        if self.done:
            raise ActionError("step() called on a finished episode; call reset() first")
        t = self.time_step
        hvac, self.loop_x = self.hvac_fraction(hvac, t, self.last["indoor_temp_c"], self.design_load_factor,
                                               self.loop_x)
        k = t - self.window.pre_roll
        self.last = self.stepper.step(hvac, battery)
        self.time_step = t + 1
        loads, temps = self.last["net_load_kwh"], self.last["indoor_temp_c"]
        track, comfort = reward_terms(loads.sum(axis=1), self.episode_reference_kwh[:, k], temps, self.house_bands,
                                      self.reward_config, loads, self.house_shares)
        self.terms = (track, comfort)
        self.done = k + 1 >= self.window.steps
        return (track[:, None] if track.ndim == 1 else track) + comfort

    def hvac_fraction(self, hvac: np.ndarray, t: int, indoor_c: np.ndarray, design_load_factor: np.ndarray,
                      loop_x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The agents' hvac actions (..., N), in the `hvac_action` meaning, as CityLearn's power
        fractions for window hour `t`, and the setpoint loop's next state. `indoor_c` [degC] is
        what the agents observed and `loop_x` the loop's last load-curve x (both read by the
        setpoint loop only; other meanings return `loop_x` as it is)."""
        if self.hvac_action == "setpoint":
            hvac = setpoint_curve_action(hvac, indoor_c, self.house_bands, loop_x, self.hvac_mode)
            loop_x = hvac if self.hvac_mode == "both" else np.abs(hvac)
        if self.load_curves:
            hvac = hvac_fraction(hvac, self.t_out_c[t], {side: c[t] for side, c in self.side_cop.items()},
                                 {side: q * design_load_factor for side, q in self.side_design_kw.items()},
                                 self.side_nominal_kw, self.hvac_mode)
        return hvac, loop_x

    def clip(self, a, j: int) -> tuple[np.ndarray, np.ndarray]:
        """Actions (E, N) of column j (0: hvac, 1: battery) checked (real numbers, shape, finite) and clipped to
        their bounds, as float64; and how many values were clipped, per copy (E,)."""
        a = real_actions(a, f"{('hvac', 'battery')[j]} actions")
        if a.shape != (self.copies, self.n_buildings):
            raise ActionError(f"actions have shape {a.shape}, expected (copies, buildings) = "
                              f"({self.copies}, {self.n_buildings})")
        if not np.all(np.isfinite(a)):
            bad = np.argwhere(~np.isfinite(a))[0]
            raise ActionError(f"action of copy {bad[0]}, building {bad[1]} is not finite: {a[tuple(bad)]}")
        clipped = np.clip(a, self.action_low[j], self.action_high[j])
        return clipped, np.count_nonzero(clipped != a, axis=1)

    def close(self) -> None:
        self.stepper.close()

    # -- what the agents see ----------------------------------------------------------------

    def observations(self) -> np.ndarray:
        """Every building agent's observation (E, N, O), float32 (`observation_names`)."""
        return observation_array(self.last, self.shared_features(), self.loop_x if self.observe_loop else None)

    def state(self) -> np.ndarray:
        """The district state of every copy (E, S), float32 (`state_names`)."""
        return state_array(self.last, self.shared_features(), self.loop_x if self.observe_loop else None)

    def shared_features(self, t: int | None = None) -> np.ndarray:
        """(E, len(SHARED_NAMES)): the features every house shares at window hour `t` (default: the
        next action's), each copy with its episode's r_k."""
        t = self.time_step if t is None else t
        hour = 2 * np.pi * self._hour[t] / 24.0
        day = 2 * np.pi * (self._day[t] - 1) / 8.0
        one = np.array([self.t_out_c[t], *self._t_fc[t], np.sin(hour), np.cos(hour), np.sin(day), np.cos(day),
                        0.0, self.hvac_sign])
        shared = np.repeat(one[None], self.copies, axis=0)
        shared[:, _REFERENCE] = self.episode_reference_kwh[:, self.reference_hour(t)]
        return shared

    def reference_hour(self, t: int) -> int:
        """The period hour k whose r_k the observation at window hour `t` reads (the pre-roll reads
        the first hour's, the end the last's)."""
        return max(min(t - self.window.pre_roll, self.window.steps - 1), 0)

    @property
    def step_index(self) -> int:
        """k, the index within the period of the hour the next action applies to."""
        return self.time_step - self.window.pre_roll

    @property
    def period_t_out_c(self) -> np.ndarray:
        """Outdoor temperature of each hour k of the period (degC, shape (K,))."""
        return self.t_out_c[self.window.pre_roll:self.window.pre_roll + self.window.steps].copy()
