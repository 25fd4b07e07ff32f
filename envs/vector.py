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
that works in arrays, a thin face of the array-level district `envs/core.py` (E copies).
`envs/torchrl_batch.py` gives the same copies to TorchRL as an `EnvBase` of batch size [E].
"""

from __future__ import annotations

import random

import numpy as np
import torch

from .core import ActionError, DistrictCore, check_copies
from .reward import RewardConfig, comfort_violation
from .simulation import STEP_FIELDS
from .spaces import observation_space, state_space

# What the env shows of its core (envs/core.py), read-only: the district, its period and devices.
_CORE_ATTRIBUTES = ("district", "period", "window", "reference_kwh", "house_shares", "baseline", "comfort_band", "house_bands",
                    "n_buildings", "hvac_action", "reward_config", "observe_loop", "observation_names", "state_names")


class DistrictVectorEnv:
    """E copies of a district (building agents only: no `central` agent, no partner controllers)."""

    def __init__(self, *, copies: int, district="vermont25", period: str = "train", reference=None,
                 reward: RewardConfig = RewardConfig(), data_dir=None, hvac_action: str | None = None,
                 backend: str = "fast", observe_loop: bool = False):
        check_copies(copies, backend)
        self.backend = backend
        kwargs = {} if hvac_action is None else {"hvac_action": hvac_action}
        self.core = DistrictCore(copies=copies, district=district, period=period, reference=reference, reward=reward,
                                 data_dir=data_dir, backend=backend, observe_loop=observe_loop, **kwargs)
        self.copies = copies
        for name in _CORE_ATTRIBUTES:
            setattr(self, name, getattr(self.core, name))
        self.building_agents = [f"building_{i}" for i in range(self.n_buildings)]
        self.state_space = state_space(self.n_buildings, self.observe_loop, self.core.hvac_mode == "both")
        self.action_low, self.action_high = self.core.action_low, self.core.action_high  # (hvac, battery)
        self.observation_space = observation_space(self.observe_loop)
        self.clipped_actions = np.zeros(copies, dtype=np.int64)  # per copy, since reset

    @property
    def step_index(self) -> int:
        """k, the index within the period of the hour the next action applies to."""
        return self.core.step_index

    @property
    def design_load_factor(self) -> np.ndarray:
        """This episode's factor on each house's design load, per copy (E, N) (reset options)."""
        return self.core.design_load_factor

    @property
    def episode_reference_kwh(self) -> np.ndarray:
        """This episode's r_k per copy (E, K) (reset options), kWh."""
        return self.core.episode_reference_kwh

    def reset(self, options: list[dict | None] | None = None) -> np.ndarray:
        """Every copy back to the period's first hour; returns observations (E, N, O).
        `options`: each copy's reset options, as `DistrictParallelEnv.reset` takes them."""
        self.core.reset(options)
        self.clipped_actions[:] = 0
        return self.observations()

    def step(self, hvac, battery) -> tuple[np.ndarray, np.ndarray, bool, dict]:
        """One hour of every copy: `hvac`, `battery` (E, N). Returns observations (E, N, O), each
        agent's reward (E, N), whether the period ended (all copies end together), and infos:
        the step fields (E, N) of `simulation.STEP_FIELDS`, `comfort_violation_k` (E, N),
        `reward_tracking` (E,), or (E, N) under per-house tracking credit, and `reward_comfort` (E, N)."""
        core = self.core
        if core.done:
            raise ActionError("step() called on a finished episode; call reset() first")
        hvac, clipped = core.clip(hvac, 0)
        self.clipped_actions += clipped
        battery, clipped = core.clip(battery, 1)
        self.clipped_actions += clipped
        rewards = core.step(hvac, battery)
        last = core.last
        track, comfort = core.terms
        infos = {**{f: last[f] for f in STEP_FIELDS},
                 "comfort_violation_k": comfort_violation(last["indoor_temp_c"], self.house_bands),
                 "reward_tracking": track, "reward_comfort": comfort}
        return self.observations(), rewards, core.done, infos

    def observations(self) -> np.ndarray:
        return self.core.observations()

    def state(self) -> np.ndarray:
        """The district state of every copy (E, S), as `DistrictParallelEnv.state()` gives one."""
        return self.core.state()

    def close(self) -> None:
        self.core.close()


def copies_of(envs: list, each: int = 1) -> DistrictVectorEnv | None:
    """One vector env of `each` copies of every env in a list of single envs of the same district,
    period and options (the seeds of a learner trained together; copy i * each + j is env i's
    j-th), or None where they cannot be batched: the CityLearn backend, or a `central` agent (its
    partner controller steps each env itself). With one copy in all it is the single env's
    simulation bit for bit (tested), without the per-agent dicts."""
    first = envs[0]
    if any(e.backend == "citylearn" or e.central_agent for e in envs):
        return None
    same = ("district", "period", "reward_config", "hvac_action", "data_dir", "backend", "observe_loop")
    if any(getattr(e, a) != getattr(first, a) for e in envs for a in same) or \
            any(not np.array_equal(e.reference_kwh, first.reference_kwh) for e in envs):
        raise ValueError("district copies must share their district, period, reference, reward, hvac action, "
                         "observations and backend")
    # Building CityLearn's houses draws torch's global generator (its LSTMs' initial weights): a
    # learner that draws its exploration from it (MAPPO) must not see a different stream.
    py_state, np_state = random.getstate(), np.random.get_state()
    with torch.random.fork_rng(devices=[]):
        venv = DistrictVectorEnv(copies=len(envs) * each, district=first.district, period=first.period,
                                 reference=first.reference, reward=first.reward_config, data_dir=first.data_dir,
                                 hvac_action=first.hvac_action, backend=first.backend,
                                 observe_loop=first.observe_loop)
    random.setstate(py_state)
    np.random.set_state(np_state)
    return venv


def vector_env(**kwargs) -> DistrictVectorEnv:
    """`vector_env(copies=8, district="vermont25", period="train")`: E copies in one step."""
    return DistrictVectorEnv(**kwargs)
