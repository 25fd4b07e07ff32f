"""E copies of one district stepped together: the batched environment for learners that collect
from many copies (MAPPO's `copies`) and for scoring many policies at once.

`DistrictVectorEnv(copies=E, district=..., period=...)` takes and gives arrays, no per-agent
dicts: actions `hvac` and `battery` of shape (E, N) in the building agents' units (the same
meaning, bounds and clipping as `DistrictParallelEnv`), observations (E, N, O) in `OBS_NAMES`
order, the district state (E, S) in `state_names(N)`' order, rewards (E, N). Copy e is the district
`DistrictParallelEnv` simulates, from the same start (CityLearn's pre-roll, run once per reset),
driven by copy e's actions; the copies share one fast-backend step (`envs/fast.py`, arrays
(E, N), one LSTM call with batch E). Against E separate envs the only difference is float
rounding in the per-house LSTMs at E > 1 (tests/test_vector_env.py bounds it). `backend`
("fast" or "stacked") is the single env's: with one copy, "fast" keeps its exact block LSTM.

A PettingZoo `ParallelEnv` has no batch dimension; this class is its batched sibling for code
that works in arrays. `envs/torchrl_batch.py` gives the same copies to TorchRL as an `EnvBase`
of batch size [E].
"""

from __future__ import annotations

import random

import numpy as np
import torch

from .fast import FastDistrict
from .hvac import SETPOINT_LOOP_START_X, design_load_factor
from .parallel_env import OBS_INDEX, OBS_NAMES, STATE_BUILDING_NAMES, ActionError, DistrictParallelEnv
from .reference import reference_scale
from .reward import RewardConfig, comfort_violation, reward_terms
from .simulation import STEP_FIELDS, block_lstm

_REFERENCE = OBS_INDEX["reference_kwh"] - 4  # its column among the shared observations


class DistrictVectorEnv:
    """E copies of a district (building agents only: no `central` agent, no partner controllers)."""

    def __init__(self, *, copies: int, district="vermont25", period: str = "train", reference="constant_mean",
                 reward: RewardConfig = RewardConfig(), data_dir=None, hvac_action: str | None = None,
                 backend: str = "fast"):
        if not isinstance(copies, int) or copies < 1:
            raise ValueError(f"copies must be a positive integer, got {copies!r}")
        if backend not in ("fast", "stacked"):
            raise ValueError(f"a vector env steps on backend 'fast' or 'stacked', not {backend!r}")
        self.backend = backend
        kwargs = {} if hvac_action is None else {"hvac_action": hvac_action}
        # The single env builds everything a copy shares (CityLearn, baseline, reference, calibration)
        # and runs the pre-roll; its own stepping is not used.
        self.env = DistrictParallelEnv(district=district, period=period, reference=reference, reward=reward,
                                       data_dir=data_dir, backend="citylearn", **kwargs)
        self.copies = copies
        self.fast = FastDistrict(self.env.citylearn_env, block_lstm, copies=copies, exact=backend == "fast")
        e = self.env
        for name in ("district", "period", "window", "reference_kwh", "house_shares", "baseline", "comfort_band",
                     "n_buildings", "hvac_action", "reward_config", "building_agents", "state_space"):
            setattr(self, name, getattr(e, name))
        space = e.action_space(e.building_agents[0])
        self.action_low, self.action_high = space.low.astype(np.float64), space.high.astype(np.float64)
        self.observation_space = e.observation_space(e.building_agents[0])
        self.clipped_actions = np.zeros(copies, dtype=np.int64)  # per copy, since reset
        self.design_load_factor = np.ones((copies, self.n_buildings))  # this episode's, per copy (reset options)
        self.episode_reference_kwh = np.repeat(self.reference_kwh[None], copies, axis=0)  # (E, K), per copy (reset options)
        self._t, self._done, self._last = 0, True, None

    @property
    def step_index(self) -> int:
        """k, the index within the period of the hour the next action applies to."""
        return self._t - self.window.pre_roll

    def reset(self, options: list[dict | None] | None = None) -> np.ndarray:
        """Every copy back to the period's first hour; returns observations (E, N, O).
        `options`: each copy's reset options, as `DistrictParallelEnv.reset` takes them."""
        e = self.env
        per_copy = options or [None] * self.copies
        if len(per_copy) != self.copies:
            raise ValueError(f"reset options for {len(per_copy)} copies, the vector env has {self.copies}")
        self.design_load_factor = np.stack([design_load_factor(o, (self.n_buildings,), self.hvac_action)
                                            for o in per_copy])
        self.episode_reference_kwh = np.stack([self.reference_kwh * reference_scale(o, self.window.steps)
                                               for o in per_copy])
        e.reset()
        self.fast.start()
        self._t = e.time_step
        self._last = {f: np.repeat(np.asarray(v)[None], self.copies, axis=0) for f, v in e._last.items()}
        self.clipped_actions[:] = 0
        self._loop_x = np.full((self.copies, self.n_buildings), SETPOINT_LOOP_START_X)  # each copy's loops
        self._done = False
        return self.observations()

    def step(self, hvac, battery) -> tuple[np.ndarray, np.ndarray, bool, dict]:
        """One hour of every copy: `hvac`, `battery` (E, N). Returns observations (E, N, O), each
        agent's reward (E, N), whether the period ended (all copies end together), and infos:
        the step fields (E, N) of `simulation.STEP_FIELDS`, `comfort_violation_k` (E, N),
        `reward_tracking` (E,), or (E, N) under own tracking credit, and `reward_comfort` (E, N)."""
        if self._done:
            raise ActionError("step() called on a finished episode; call reset() first")
        hvac, battery = self._checked(hvac, 0), self._checked(battery, 1)
        e, t = self.env, self._t
        hvac, self._loop_x = e.hvac_fraction(hvac, t, self._last["indoor_temp_c"], self.design_load_factor,
                                             self._loop_x)
        k = t - self.window.pre_roll
        self._last = self.fast.step(hvac, battery)
        self._t = t + 1
        temps = self._last["indoor_temp_c"]
        loads = self._last["net_load_kwh"]
        track, comfort = reward_terms(loads.sum(axis=1), self.episode_reference_kwh[:, k], temps, self.comfort_band,
                                      self.reward_config, loads, self.house_shares)
        self._done = k + 1 >= self.window.steps
        infos = {**{f: self._last[f] for f in STEP_FIELDS}, "comfort_violation_k": comfort_violation(temps, self.comfort_band),
                 "reward_tracking": track, "reward_comfort": comfort}
        return self.observations(), (track[:, None] if track.ndim == 1 else track) + comfort, self._done, infos

    def observations(self) -> np.ndarray:
        last = self._last
        local = np.stack([last["indoor_temp_c"], last["soc"], last["net_load_kwh"], last["pv_kwh"]], axis=-1)
        shared = np.broadcast_to(self._exogenous()[:, None], (*local.shape[:2], len(OBS_NAMES) - 4))
        return np.concatenate([local, shared], axis=-1).astype(np.float32)

    def state(self) -> np.ndarray:
        """The district state of every copy (E, S), as `DistrictParallelEnv.state()` gives one."""
        last = self._last
        per_building = np.stack([last[name] for name in STATE_BUILDING_NAMES], axis=-1).reshape(self.copies, -1)
        shared = self._exogenous()
        load = last["net_load_kwh"].sum(axis=1)[:, None]
        return np.concatenate([per_building, shared, load], axis=1).astype(np.float32)

    def close(self) -> None:
        self.env.close()

    def _exogenous(self) -> np.ndarray:
        """(E, len(OBS_NAMES) - 4): the shared observations, each copy with its episode's r_k."""
        shared = np.repeat(self.env._exogenous(self._t)[None], self.copies, axis=0)
        shared[:, _REFERENCE] = self.episode_reference_kwh[:, self.env._reference_hour(self._t)]
        return shared

    def _checked(self, a, j: int) -> np.ndarray:
        a = np.asarray(a, dtype=np.float64)
        if a.shape != (self.copies, self.n_buildings):
            raise ActionError(f"actions have shape {a.shape}, expected (copies, buildings) = "
                              f"({self.copies}, {self.n_buildings})")
        if not np.all(np.isfinite(a)):
            bad = np.argwhere(~np.isfinite(a))[0]
            raise ActionError(f"action of copy {bad[0]}, building {bad[1]} is not finite: {a[tuple(bad)]}")
        clipped = np.clip(a, self.action_low[j], self.action_high[j])
        self.clipped_actions += np.count_nonzero(clipped != a, axis=1)
        return clipped


def copies_of(envs: list, each: int = 1) -> DistrictVectorEnv | None:
    """One vector env of `each` copies of every env in a list of single envs of the same district,
    period and options (the seeds of a learner trained together; copy i * each + j is env i's
    j-th), or None where they cannot be batched: the CityLearn backend, or a `central` agent (its
    partner controller steps each env itself). With one copy in all it is the single env's
    simulation bit for bit (tested), without the per-agent dicts."""
    first = envs[0]
    if any(e.backend == "citylearn" or e.central_agent for e in envs):
        return None
    same = ("district", "period", "reward_config", "hvac_action", "data_dir", "backend")
    if any(getattr(e, a) != getattr(first, a) for e in envs for a in same) or \
            any(not np.array_equal(e.reference_kwh, first.reference_kwh) for e in envs):
        raise ValueError("district copies must share their district, period, reference, reward, hvac action and "
                         "backend")
    # Building CityLearn's houses draws torch's global generator (its LSTMs' initial weights): a
    # learner that draws its exploration from it (MAPPO) must not see a different stream.
    py_state, np_state = random.getstate(), np.random.get_state()
    with torch.random.fork_rng(devices=[]):
        venv = DistrictVectorEnv(copies=len(envs) * each, district=first.district, period=first.period,
                                 reference=first.reference, reward=first.reward_config, data_dir=first.data_dir,
                                 hvac_action=first.hvac_action, backend=first.backend)
    random.setstate(py_state)
    np.random.set_state(np_state)
    return venv


def vector_env(**kwargs) -> DistrictVectorEnv:
    """`vector_env(copies=8, district="vermont25", period="train")`: E copies in one step."""
    return DistrictVectorEnv(**kwargs)
