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
inputs; their names are `OBS_NAMES` / `state_names(N)`, the env's own `observation_names` /
`state_names`: with `observe_loop=True` (the `setpoint` meaning) both end with the setpoint
loop's state, each house's load-curve x (`LOOP_NAME`). The episode is the period proper: the
24 h pre-roll runs inside `reset()` with idle batteries and each heat pump serving the dataset's
own heating (cooling) demand, so every controller starts the period from the same state.

`backend="fast"` (default) steps the period with `envs/fast.py`, every house at once in arrays;
`backend="citylearn"` lets CityLearn step every hour. Both give the same numbers, bit for bit
(tests/test_fast_backend.py); CityLearn's own objects hold the period's hours only with the latter.
`backend="stacked"` is `fast` with each house's LSTM run stacked over the houses, as district
copies run them: linear in the number of houses where `fast`'s block-diagonal LSTM grows as N^2
(at 100 houses 2.1 against 43 ms a step), equal to CityLearn up to float rounding (within 1e-3 K
over a month, tested). See envs/backends.py.

This module is the PettingZoo face of the array-level district `envs/core.py` (one copy): agent
names, per-agent dicts and spaces, the action checks that name an agent, infos, `render()`.

`render_mode="ansi"` makes `render()` return one line for the hour just simulated: district net
load against `r_k` and the houses outside the comfort band.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from .backends import BACKENDS, DEFAULT_BACKEND  # noqa: F401  (re-exported)
from .core import ActionError, DistrictCore, real_actions
from .district import DistrictConfig
from .hvac import DEFAULT_HVAC_ACTION
from .observations import (OBS_INDEX, OBS_NAMES, STATE_BUILDING_NAMES, STATE_SHARED_NAMES,  # noqa: F401
                           state_names)
from .reference import Reference
from .reward import RewardConfig, comfort_violation, shared_reward
from .simulation import STEP_FIELDS
from .spaces import box, building_action_space, observation_space, state_space

CENTRAL = "central"
# The reset option PettingZoo's `parallel_api_test` passes to check that reset takes options: let through.
_API_PROBE = ("options",)

# What the env shows of its core (envs/core.py), read-only: the district, its period and devices.
_CORE_ATTRIBUTES = ("backend", "hvac_action", "observe_loop", "observation_names", "state_names", "district",
                    "data_dir", "period", "reward_config", "comfort_band", "house_bands", "citylearn_shortcuts", "citylearn_env",
                    "window", "baseline", "reference", "reference_kwh", "house_shares", "n_buildings", "hvac_mode", "hvac_sign",
                    "hvac_nominal_kw", "side_nominal_kw", "hvac_sides", "battery_capacity_kwh", "battery_nominal_kw", "design_load_kw")


class DistrictParallelEnv(ParallelEnv):
    metadata = {"name": "coordbench_district_v0", "render_modes": ["ansi"], "is_parallelizable": True}

    def __init__(self, *, district: str | Path | DistrictConfig = "vermont25", period: str = "train",
                 central_agent: bool = False, reference: str | Reference | None = None,
                 reward: RewardConfig = RewardConfig(), data_dir: str | Path | None = None,
                 render_mode: str | None = None, hvac_action: str = DEFAULT_HVAC_ACTION,
                 citylearn_shortcuts: bool = True, backend: str = DEFAULT_BACKEND, observe_loop: bool = False,
                 run_seed: int = 0):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is not supported; use None or one of "
                             f"{self.metadata['render_modes']}")
        self.render_mode = render_mode
        # The run's seed, for a controller's own random streams that must not hang on the global
        # RNG's state (the MPC's forecast errors, mpc/forecast.py): the same in a run and in its
        # `evaluate`.
        self.run_seed = run_seed
        # "fast": CityLearn builds, resets and runs the pre-roll, envs/fast.py steps the period;
        # "citylearn": CityLearn steps every hour (the reference; the same numbers, tested);
        # "stacked": fast, with per-house LSTMs stacked (linear in N; float rounding apart).
        self.core = DistrictCore(copies=1, district=district, period=period, reference=reference, reward=reward,
                                 data_dir=data_dir, hvac_action=hvac_action, citylearn_shortcuts=citylearn_shortcuts,
                                 backend=backend, observe_loop=observe_loop)
        for name in _CORE_ATTRIBUTES:
            setattr(self, name, getattr(self.core, name))
        self.central_agent = central_agent
        n = self.n_buildings
        self.building_agents = [f"building_{i}" for i in range(n)]
        self.possible_agents = self.building_agents + ([CENTRAL] if central_agent else [])
        self.agents = []
        both = self.district.hvac_mode == "both"
        self.state_space = state_space(n, self.observe_loop, both)
        self.observation_spaces = {a: observation_space(self.observe_loop, both) for a in self.building_agents}
        hvac_low, hvac_high = self.district.hvac_bounds
        if central_agent:
            self.observation_spaces[CENTRAL] = self.state_space
            self.action_spaces = {a: box(hvac_low, hvac_high, 1) for a in self.building_agents}
            self.action_spaces[CENTRAL] = box(-1.0, 1.0, n)
        else:
            self.action_spaces = {a: building_action_space(self.core.action_low, self.core.action_high)
                                  for a in self.building_agents}
        self.applied_actions = None  # (hvac, battery) of the last step, after clipping
        self._clipped = {a: 0 for a in self.possible_agents}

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
        episode's r_k, in the reward, the observations and the state alike (a training randomisation,
        so the policy sees the reference vary; a `central` agent's controller that forecasts r_k reads
        this episode's, `episode_reference_kwh`, as the battery MPC's forecaster does); every reset
        without it restores the period's reference. Any other option is refused, but `options`,
        which PettingZoo's API test passes (`{"options": 1}`) to check that reset takes them."""
        self.core.reset([options], _API_PROBE)
        self._clipped = {a: 0 for a in self.possible_agents}
        self.agents = list(self.possible_agents)
        return self._observations(), self._infos()

    def step(self, actions: dict):
        if not self.agents:
            raise ActionError("step() called on a finished episode; call reset() first")
        hvac, battery = self._parse(actions)
        self.applied_actions = (hvac, battery)  # after clipping, in the agents' units (fresh arrays, not mutated)
        core = self.core
        own = core.step(hvac[None], battery[None])[0]  # each agent's reward: its tracking + its comfort term
        done = core.done
        obs, infos = self._observations(), self._infos()
        rewards = {a: float(own[i]) for i, a in enumerate(self.building_agents)}
        if self.central_agent:
            last = core.last
            y = float(last["net_load_kwh"][0].sum())
            rewards[CENTRAL] = shared_reward(y, core.episode_reference_kwh[0, core.step_index - 1],
                                             last["indoor_temp_c"][0], self.comfort_band, self.reward_config)
        terminations = {a: done for a in self.agents}
        truncations = {a: False for a in self.agents}
        if done:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        return self.core.state()[0]

    def render(self) -> str | None:
        """`"ansi"`: one line for the hour just simulated (before the first step: the last pre-roll
        hour), e.g. `k 12/48  district 9.84 kWh  r_k 8.31 kWh  error +1.53 kWh  out of band 1/3 (max 0.42 K)`."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='ansi' to the constructor")
            return None
        last = self.core.last
        if last is None:
            return "not reset"
        k = self.step_index  # hours of the period already simulated
        y = float(last["net_load_kwh"][0].sum())
        viol = comfort_violation(last["indoor_temp_c"][0], self.house_bands)
        if k <= 0:
            return f"k 0/{self.window.steps}  pre-roll done  district {y:.2f} kWh"
        r = float(self.episode_reference_kwh[k - 1])
        return (f"k {k}/{self.window.steps}  district {y:.2f} kWh  r_k {r:.2f} kWh  error {y - r:+.2f} kWh  "
                f"out of band {int(np.count_nonzero(viol > 0))}/{self.n_buildings} (max {float(viol.max()):.2f} K)")

    def close(self):
        self.core.close()

    # -- the core's episode, as one copy -------------------------------------------------

    @property
    def step_index(self) -> int:
        """k, the index within the period of the hour the next action applies to."""
        return self.core.step_index

    @property
    def time_step(self) -> int:
        """The window's hour index (CityLearn's `time_step`) of the next action."""
        return self.core.time_step

    @property
    def period_t_out_c(self) -> np.ndarray:
        """Outdoor temperature of each hour k of the period (degC, shape (K,))."""
        return self.core.period_t_out_c

    @property
    def design_load_factor(self) -> np.ndarray:
        """This episode's factor on each house's `design_load_kw` (N,) (reset options)."""
        return self.core.design_load_factor[0]

    @property
    def episode_reference_kwh(self) -> np.ndarray:
        """This episode's r_k (K,) (reset options), kWh."""
        return self.core.episode_reference_kwh[0]

    # -- helpers ------------------------------------------------------------------------

    def _observations(self) -> dict:
        obs = self.core.observations()[0]
        out = {a: obs[i] for i, a in enumerate(self.building_agents)}
        if self.central_agent:
            out[CENTRAL] = self.state()
        return out

    def _infos(self) -> dict:
        last = {f: v[0] for f, v in self.core.last.items()}
        viol = comfort_violation(last["indoor_temp_c"], self.house_bands)
        track, comfort = (term[0] for term in self.core.terms)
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
        rows = [real_actions(actions[a], f"action for {a}").reshape(-1) for a in agents]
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


def parallel_env(**kwargs) -> DistrictParallelEnv:
    """PettingZoo-style constructor: `parallel_env(district="vermont25", period="train", central_agent=False)`."""
    return DistrictParallelEnv(**kwargs)
