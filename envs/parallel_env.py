"""A CityLearn district as a PettingZoo `ParallelEnv`, one agent per building.

Actions (float32, per building agent `building_i`):
- `hvac`: the heat pump (CityLearn's `cooling_or_heating_device`), on the side the district's
  `hvac_mode` names: in [0, 1] in a heating district, in [-1, 0] in a cooling one (CityLearn's
  sign: negative cools). |hvac| has one of three meanings (`hvac_action`, see `envs/hvac.py`):
  the hour's setpoint across the comfort band, held by an integrating loop on the load curve
  (`"setpoint"`, default), a multiple of the house's calibrated load curve, 0.5 = its own load
  line (`"heating_curve"`; the cooling curve in a cooling district), or the fraction of the
  active device's nominal electric power (`"power"`, CityLearn's).
- `battery` in [-1, 1]: battery energy this hour as a fraction of its nominal power times one
  hour (CityLearn's `electrical_storage`); > 0 charges, < 0 discharges. CityLearn may deliver
  less (efficiency curves, SOC limits); what it did is in the infos and traces.
With `central_agent=True` the building agents act on `hvac` only and an extra agent `central`
owns every battery: its action is the `battery` value of each building, in district order.

Observations (float32) describe the state after the previous hour plus this hour's exogenous
inputs; their names are `OBS_NAMES` / `state_names(N)`. The episode is the period proper: the
24 h pre-roll runs inside `reset()` with idle batteries and each heat pump serving the dataset's
own heating (cooling) demand, so every controller starts the period from the same state.

`backend="fast"` (default) steps the period with `envs/fast.py`, every house at once in arrays;
`backend="citylearn"` lets CityLearn step every hour. Both give the same numbers, bit for bit
(tests/test_fast_backend.py); CityLearn's own objects hold the period's hours only with the latter.
`backend="stacked"` is `fast` with each house's LSTM run stacked over the houses, as district
copies run them: linear in the number of houses where `fast`'s block-diagonal LSTM grows as N^2
(at 100 houses 2.1 against 43 ms a step), equal to CityLearn up to float rounding (within 1e-3 K
over a month, tested).

`render_mode="ansi"` makes `render()` return one line for the hour just simulated: district net
load against `r_k` and the houses outside the comfort band.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from .baseline import run_baseline
from .district import DistrictConfig, load_district
from .fast import FastDistrict
from .hvac import (DEFAULT_HVAC_ACTION, LOAD_CURVE_ACTIONS, SETPOINT_LOOP_START_X, check_hvac_action,
                   design_load_factor, design_load_kw, heat_pump_cop, hvac_device, power_fraction,
                   setpoint_curve_action)
from .reference import Reference, make_reference, reference_scale
from .reward import RewardConfig, comfort_violation, house_shares, reward_terms, shared_reward
from .simulation import STEP_FIELDS, block_lstm, make_citylearn_env, read_step, step_state
from .threads import torch_threads

CENTRAL = "central"
BACKENDS = ("fast", "stacked", "citylearn")
DEFAULT_BACKEND = "fast"

OBS_NAMES = (
    "indoor_temp_c",  # LSTM indoor temperature after the previous action, degC
    "soc",  # battery state of charge, fraction of capacity
    "net_load_kwh",  # own net grid import over the previous hour, kWh
    "pv_kwh",  # own PV generation over the previous hour, kWh
    "outdoor_temp_c",  # this hour, degC
    "outdoor_temp_forecast_1_c",  # the dataset's three outdoor-temperature forecasts
    "outdoor_temp_forecast_2_c",
    "outdoor_temp_forecast_3_c",
    "hour_sin", "hour_cos",  # hour label h (hour ending at h), period 24
    "day_sin", "day_cos",  # CityLearn day_type 1..7 (Mon..Sun), 8 = holiday
    "reference_kwh",  # district reference r_k for this hour, kWh
    "hvac_mode",  # +1: the heat pump heats (hvac >= 0), -1: it cools (hvac <= 0); the district's season
)
STATE_BUILDING_NAMES = ("indoor_temp_c", "soc", "net_load_kwh", "pv_kwh", "hvac_kwh")
STATE_SHARED_NAMES = OBS_NAMES[4:] + ("district_load_kwh",)


def state_names(n_buildings: int) -> tuple[str, ...]:
    """The names of `state()`'s entries, in order: each building's `STATE_BUILDING_NAMES`
    (building-major), then `STATE_SHARED_NAMES`."""
    return STATE_BUILDING_NAMES * n_buildings + STATE_SHARED_NAMES
OBS_INDEX = {name: i for i, name in enumerate(OBS_NAMES)}


class ActionError(ValueError):
    """An action that cannot be applied (NaN/inf, wrong shape, missing agent)."""


def _box(low, high, n):
    return spaces.Box(low=np.full(n, low, np.float32), high=np.full(n, high, np.float32), dtype=np.float32)


class DistrictParallelEnv(ParallelEnv):
    metadata = {"name": "coordbench_district_v0", "render_modes": ["ansi"], "is_parallelizable": True}

    def __init__(self, *, district: str | Path | DistrictConfig = "vermont25", period: str = "train",
                 central_agent: bool = False, reference: str | Reference = "constant_mean",
                 reward: RewardConfig = RewardConfig(), data_dir: str | Path | None = None,
                 render_mode: str | None = None, hvac_action: str = DEFAULT_HVAC_ACTION,
                 citylearn_shortcuts: bool = True, backend: str = DEFAULT_BACKEND):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is not supported; use None or one of "
                             f"{self.metadata['render_modes']}")
        self.render_mode = render_mode
        if backend not in BACKENDS:
            raise ValueError(f"backend {backend!r} is not one of {list(BACKENDS)}")
        # "fast": CityLearn builds, resets and runs the pre-roll, envs/fast.py steps the period;
        # "citylearn": CityLearn steps every hour (the reference; the same numbers, tested);
        # "stacked": fast, with per-house LSTMs stacked (linear in N; float rounding apart).
        self.backend = backend
        self.hvac_action = check_hvac_action(hvac_action)
        self.district = load_district(district)
        self.data_dir = data_dir  # None: COORDBENCH_DATA_DIR, else CityLearn downloads by name
        self.period = period
        self.central_agent = central_agent
        self.reward_config = reward
        self.comfort_band = self.district.comfort_band_c
        # Bit-identical shortcuts through CityLearn (envs/simulation.py); False: CityLearn's plain step.
        self.citylearn_shortcuts = citylearn_shortcuts
        self.citylearn_env, self.window = make_citylearn_env(self.district, period, data_dir,
                                                             shortcuts=citylearn_shortcuts)
        self.baseline = run_baseline(self.district, period, data_dir)
        self.reference = reference  # as given (a name or a Reference): district copies are built with it
        self.reference_kwh = np.asarray(make_reference(reference).values(self.baseline), dtype=np.float64)
        if self.reference_kwh.shape != (self.window.steps,):
            raise ValueError(f"reference gives shape {self.reference_kwh.shape}, expected ({self.window.steps},)")
        # each house's share of r_k, read by the own-tracking variants only (envs/reward.py)
        self.house_shares = house_shares(self.baseline.traces["net_load_kwh"]) \
            if reward.tracking_credit == "own" else None

        cl = self.citylearn_env
        self._buildings = cl.buildings
        n = self.n_buildings = len(self._buildings)
        self.building_agents = [f"building_{i}" for i in range(n)]
        self.possible_agents = self.building_agents + ([CENTRAL] if central_agent else [])
        self.agents = []
        # CityLearn's per-building action order, so our (hvac, battery) can be placed in it.
        for b, names in zip(cl.buildings, cl.action_names):
            if sorted(names) != ["cooling_or_heating_device", "electrical_storage"]:
                raise ValueError(f"building {b.name} has CityLearn actions {names}; coordbench drives exactly "
                                 "cooling_or_heating_device and electrical_storage")
        self._cl_index = [(names.index("cooling_or_heating_device"), names.index("electrical_storage"))
                          for names in cl.action_names]
        self.hvac_mode, self.hvac_sign = self.district.hvac_mode, self.district.hvac_sign
        # The nominal electric power of the device the season drives, kW
        self.hvac_nominal_kw = np.array([hvac_device(b, self.hvac_mode).nominal_power for b in self._buildings])
        self.battery_capacity_kwh = np.array([b.electrical_storage.capacity for b in self._buildings])
        self.battery_nominal_kw = np.array([b.electrical_storage.nominal_power for b in self._buildings])
        w = cl.buildings[0].weather
        es = cl.buildings[0].energy_simulation
        self._t_out = np.asarray(w.outdoor_dry_bulb_temperature, dtype=np.float64)
        self._t_fc = np.stack([np.asarray(getattr(w, f"outdoor_dry_bulb_temperature_predicted_{j}"), dtype=np.float64)
                               for j in (1, 2, 3)], axis=1)
        self._hour = np.asarray(es.hour, dtype=np.float64)
        self._cop, _ = heat_pump_cop(self)  # (T, N) COP of the season's device over the window
        # kW thermal at the design temperature, per house; only the load-curve meanings need it
        self.design_load_kw = design_load_kw(self.district, data_dir) if hvac_action in LOAD_CURVE_ACTIONS else None
        self._day = np.asarray(es.day_type, dtype=np.float64)

        n_state = len(STATE_BUILDING_NAMES) * n + len(STATE_SHARED_NAMES)
        self.state_space = _box(-np.inf, np.inf, n_state)
        obs_space = _box(-np.inf, np.inf, len(OBS_NAMES))
        self.observation_spaces = {a: obs_space for a in self.building_agents}
        hvac_low, hvac_high = self.district.hvac_bounds
        if central_agent:
            self.observation_spaces[CENTRAL] = self.state_space
            self.action_spaces = {a: _box(hvac_low, hvac_high, 1) for a in self.building_agents}
            self.action_spaces[CENTRAL] = _box(-1.0, 1.0, n)
        else:
            self.action_spaces = {
                a: spaces.Box(low=np.array([hvac_low, -1.0], np.float32), high=np.array([hvac_high, 1.0], np.float32),
                              dtype=np.float32) for a in self.building_agents}
        self._last = None
        self.design_load_factor = np.ones(n)  # this episode's scale of `design_load_kw` (reset options)
        self.episode_reference_kwh = self.reference_kwh  # this episode's r_k (reset options), kWh
        self.applied_actions = None  # (hvac, battery) of the last step, after clipping
        self._t = 0  # CityLearn's time step of the next action (the window's hour index)
        self._fast = FastDistrict(cl, block_lstm, exact=backend == "fast") if backend != "citylearn" else None

    # -- PettingZoo API ------------------------------------------------------------------

    # Plain lookups: an lru_cache on a method would keep every env (and its CityLearnEnv) alive.
    def observation_space(self, agent):
        return self.observation_spaces[agent]

    def action_space(self, agent):
        return self.action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Back to the period's first hour. The simulation is deterministic; `seed` is accepted for
        the API. `options={"design_load_factor": f}` (N,) scales each house's design load `Q_d`
        for this episode only (load-curve actions; a training randomisation, `agents/training.py`);
        every reset without it restores f = 1. `options={"reference_scale": g}` (K,) multiplies this
        episode's r_k, in the reward and the observations alike (a training randomisation, so the
        policy sees the reference vary; not with a `central` agent, whose controllers forecast the
        period's r_k); every reset without it restores the period's reference."""
        self.design_load_factor = design_load_factor(options, (self.n_buildings,), self.hvac_action)
        scale = reference_scale(options, self.window.steps)
        if self.central_agent and np.any(scale != 1.0):
            raise ValueError("reference_scale (a learner's reference_spread) is a building learner's training "
                             "option: a central agent's controllers forecast the period's reference")
        self.episode_reference_kwh = self.reference_kwh * scale  # exact where scale is 1
        cl = self.citylearn_env
        with torch_threads(1):
            cl.reset()
        self._clipped = {a: 0 for a in self.possible_agents}
        self._loop_x = np.full(self.n_buildings, SETPOINT_LOOP_START_X)
        self._terms = (0.0, np.zeros(self.n_buildings))  # (tracking, comfort per agent) of the last reward
        while cl.time_step < self.window.pre_roll:
            t = cl.time_step
            step_state(cl, self._to_citylearn(self._ideal_load_hvac(t), np.zeros(self.n_buildings)),
                       self.citylearn_shortcuts)
            self._last = read_step(self._buildings, t)
        self._t = cl.time_step
        if self._fast is not None:
            self._fast.start()
        self.agents = list(self.possible_agents)
        return self._observations(), self._infos()

    def step(self, actions: dict):
        if not self.agents:
            raise ActionError("step() called on a finished episode; call reset() first")
        hvac, battery = self._parse(actions)
        self.applied_actions = (hvac, battery)  # after clipping, in the agents' units (fresh arrays, not mutated)
        t = self._t
        hvac, self._loop_x = self.hvac_fraction(hvac, t, self._last["indoor_temp_c"], self.design_load_factor,
                                                self._loop_x)
        k = t - self.window.pre_roll
        if self._fast is not None:
            self._last = {f: v[0] for f, v in self._fast.step(hvac[None], battery[None]).items()}  # the one copy
        else:
            step_state(self.citylearn_env, self._to_citylearn(hvac, battery), self.citylearn_shortcuts)
            self._last = read_step(self._buildings, t)
        self._t = t + 1
        y = float(self._last["net_load_kwh"].sum())
        temps = self._last["indoor_temp_c"]
        self._terms = reward_terms(y, self.episode_reference_kwh[k], temps, self.comfort_band, self.reward_config,
                                   self._last["net_load_kwh"], self.house_shares)
        own = self._terms[0] + self._terms[1]  # each agent's reward: its tracking + its comfort term
        done = k + 1 >= self.window.steps
        obs, infos = self._observations(), self._infos()
        rewards = {a: float(own[i]) for i, a in enumerate(self.building_agents)}
        if self.central_agent:
            rewards[CENTRAL] = shared_reward(y, self.episode_reference_kwh[k], temps, self.comfort_band, self.reward_config)
        terminations = {a: done for a in self.agents}
        truncations = {a: False for a in self.agents}
        if done:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def hvac_fraction(self, hvac: np.ndarray, t: int, indoor_c: np.ndarray, design_load_factor: np.ndarray,
                      loop_x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The agents' hvac actions (..., N), in this env's `hvac_action` meaning, as CityLearn's
        power fractions for window hour `t`, and the setpoint loop's next state. `indoor_c` [degC]
        is what the agents observed and `loop_x` the loop's last load-curve x (both read by the
        setpoint loop only; other meanings return `loop_x` as it is). District copies
        (envs/vector.py) call it with a copy axis."""
        if self.hvac_action == "setpoint":
            hvac = setpoint_curve_action(hvac, indoor_c, self.comfort_band, loop_x, self.hvac_mode)
            loop_x = np.abs(hvac)
        if self.hvac_action in LOAD_CURVE_ACTIONS:
            hvac = power_fraction(hvac, self._t_out[t], self._cop[t], self.design_load_kw * design_load_factor,
                                  self.hvac_nominal_kw, self.hvac_mode)
        return hvac, loop_x

    def state(self) -> np.ndarray:
        last = self._last
        per_building = np.stack([last[name] for name in STATE_BUILDING_NAMES], axis=1).ravel()
        shared = np.append(self._exogenous(), last["net_load_kwh"].sum())
        return np.concatenate([per_building, shared]).astype(np.float32)

    def render(self) -> str | None:
        """`"ansi"`: one line for the hour just simulated (before the first step: the last pre-roll
        hour), e.g. `k 12/48  district 9.84 kWh  r_k 8.31 kWh  error +1.53 kWh  out of band 1/3 (max 0.42 K)`."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='ansi' to the constructor")
            return None
        if self._last is None:
            return "not reset"
        k = self.step_index  # hours of the period already simulated
        y = float(self._last["net_load_kwh"].sum())
        viol = comfort_violation(self._last["indoor_temp_c"], self.comfort_band)
        if k <= 0:
            return f"k 0/{self.window.steps}  pre-roll done  district {y:.2f} kWh"
        r = float(self.episode_reference_kwh[k - 1])
        return (f"k {k}/{self.window.steps}  district {y:.2f} kWh  r_k {r:.2f} kWh  error {y - r:+.2f} kWh  "
                f"out of band {int(np.count_nonzero(viol > 0))}/{self.n_buildings} (max {float(viol.max()):.2f} K)")

    def close(self):
        self.citylearn_env.close()

    # -- helpers ------------------------------------------------------------------------

    @property
    def step_index(self) -> int:
        """k, the index within the period of the hour the next action applies to."""
        return self._t - self.window.pre_roll

    @property
    def time_step(self) -> int:
        """The window's hour index (CityLearn's `time_step`) of the next action."""
        return self._t

    @property
    def period_t_out_c(self) -> np.ndarray:
        """Outdoor temperature of each hour k of the period (degC, shape (K,))."""
        return self._t_out[self.window.pre_roll:self.window.pre_roll + self.window.steps].copy()

    def _exogenous(self, t: int | None = None) -> np.ndarray:
        """The observations every agent shares at window hour `t` (default: the next action's)."""
        t = self._t if t is None else t
        hour = 2 * np.pi * self._hour[t] / 24.0
        day = 2 * np.pi * (self._day[t] - 1) / 8.0
        return np.array([self._t_out[t], *self._t_fc[t], np.sin(hour), np.cos(hour), np.sin(day), np.cos(day),
                         self.episode_reference_kwh[self._reference_hour(t)], self.hvac_sign])

    def _reference_hour(self, t: int) -> int:
        """The period hour k whose r_k the observation at window hour `t` reads (the pre-roll reads
        the first hour's, the end the last's)."""
        return max(min(t - self.window.pre_roll, self.window.steps - 1), 0)

    def _observations(self) -> dict:
        last = self._last
        local = np.stack([last["indoor_temp_c"], last["soc"], last["net_load_kwh"], last["pv_kwh"]], axis=1)
        shared = np.broadcast_to(self._exogenous(), (self.n_buildings, len(OBS_NAMES) - 4))
        obs = np.concatenate([local, shared], axis=1).astype(np.float32)
        out = {a: obs[i] for i, a in enumerate(self.building_agents)}
        if self.central_agent:
            out[CENTRAL] = self.state()
        return out

    def _infos(self) -> dict:
        last = self._last
        viol = comfort_violation(last["indoor_temp_c"], self.comfort_band)
        track, comfort = self._terms
        tracks = np.broadcast_to(track, viol.shape).tolist()  # the shared term, or each house's own
        columns = zip(*(last[f].tolist() for f in STEP_FIELDS), viol.tolist(), tracks, np.asarray(comfort).tolist())
        infos = {a: {**dict(zip(STEP_FIELDS, row)), "comfort_violation_k": row[-3], "reward_tracking": row[-2],
                     "reward_comfort": row[-1], "clipped_actions": self._clipped[a]}
                 for a, row in zip(self.building_agents, columns)}
        if self.central_agent:
            k = min(max(self.step_index - 1, 0), self.window.steps - 1)
            infos[CENTRAL] = {"district_load_kwh": float(last["net_load_kwh"].sum()),
                              "reference_kwh": float(self.episode_reference_kwh[k]),
                              "clipped_actions": self._clipped[CENTRAL]}
        return infos

    def _checked(self, agents: list[str], actions: dict, size: int) -> np.ndarray:
        """The agents' actions as one (len(agents), size) array, clipped to their box; a wrong
        size or a non-finite value is refused naming the first agent that sent it."""
        rows = [np.asarray(actions[a], dtype=np.float64).reshape(-1) for a in agents]
        for agent, row in zip(agents, rows):
            if row.size != size:
                raise ActionError(f"action for {agent} has {row.size} values, expected {size}")
        a = np.stack(rows)
        finite = np.isfinite(a).all(axis=1)
        if not finite.all():
            i = int(np.argmin(finite))
            raise ActionError(f"action for {agents[i]} is not finite: {a[i].tolist()}")
        space = self.action_spaces[agents[0]]  # the building agents share one box
        clipped = np.clip(a, space.low, space.high)
        for i in np.flatnonzero((clipped != a).any(axis=1)):
            self._clipped[agents[i]] += int(np.count_nonzero(clipped[i] != a[i]))
        return clipped

    def _parse(self, actions: dict) -> tuple[np.ndarray, np.ndarray]:
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ActionError(f"no action for agent(s) {missing}")
        unknown = [a for a in actions if a not in self.possible_agents]
        if unknown:
            raise ActionError(f"action for unknown agent(s) {unknown}")
        if self.central_agent:
            hvac = self._checked(self.building_agents, actions, 1)[:, 0]
            battery = self._checked([CENTRAL], actions, self.n_buildings)[0]
        else:
            both = self._checked(self.building_agents, actions, 2)
            hvac, battery = both[:, 0].copy(), both[:, 1].copy()
        return hvac, battery

    def _to_citylearn(self, hvac: np.ndarray, battery: np.ndarray) -> list[list[float]]:
        out = []
        for (ih, ib), h, b in zip(self._cl_index, hvac, battery):
            a = [0.0, 0.0]
            a[ih], a[ib] = float(h), float(b)
            out.append(a)
        return out

    def _ideal_load_hvac(self, t: int) -> np.ndarray:
        """HVAC action that delivers the dataset's own heating (cooling) demand at step t (the pre-roll)."""
        out = np.zeros(self.n_buildings)
        heating = self.hvac_mode == "heating"
        for i, b in enumerate(self._buildings):
            sim = b.energy_simulation
            demand = (sim.heating_demand_without_control if heating else sim.cooling_demand_without_control)[t]
            cop = hvac_device(b, self.hvac_mode).get_cop(self._t_out[t], heating=heating)
            if self.hvac_nominal_kw[i] > 0:
                out[i] = demand / (cop * self.hvac_nominal_kw[i])
        return self.hvac_sign * np.clip(out, 0.0, 1.0)


def parallel_env(**kwargs) -> DistrictParallelEnv:
    """PettingZoo-style constructor: `parallel_env(district="vermont25", period="train", central_agent=False)`."""
    return DistrictParallelEnv(**kwargs)
