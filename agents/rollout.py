"""The one training-episode loop the learners share: step the env with the learner's building
actions (and a partner's actions for the other groups, e.g. the battery MPC in the hybrid), and
hand each transition to the learner as tensors of shape (A, ...); and the progress report of a
training."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch

from coordbench.envs.parallel_env import CENTRAL

log = logging.getLogger(__name__)


@dataclass(frozen=True, kw_only=True)
class Transition:
    obs: torch.Tensor  # (A, O) local observations before the action
    action: torch.Tensor  # (A, U)
    reward: float  # the shared district reward
    next_obs: torch.Tensor  # (A, O)
    done: bool  # the period ended (a time limit the agents can see through the hour features)
    state: torch.Tensor  # (S,) district state before the action (for centralized critics)
    next_state: torch.Tensor


def local_obs(env, observations) -> torch.Tensor:
    return torch.as_tensor(np.stack([observations[a] for a in env.building_agents]), dtype=torch.float32)


def building_actions(env, actions: np.ndarray) -> dict:
    return {a: np.asarray(actions[i], dtype=np.float32) for i, a in enumerate(env.building_agents)}


def random_policy(env, seed: int) -> Callable[[torch.Tensor], np.ndarray]:
    """Uniform over each building agent's action box: the yardstick a learner must beat."""
    rng = np.random.default_rng(seed)
    space = env.action_space(env.building_agents[0])
    return lambda obs: rng.uniform(space.low, space.high, (env.n_buildings, space.shape[0])).astype(np.float32)


def run_episode(env, policy: Callable[[torch.Tensor], np.ndarray], partner=None,
                on_step: Callable[[Transition], None] | None = None) -> float:
    """One episode of `policy` (local obs (A, O) -> actions (A, U)); returns the episode return."""
    obs, infos = env.reset()
    if partner is not None:
        partner.reset(env)
    state = torch.as_tensor(env.state())
    total = 0.0
    while env.agents:
        o = local_obs(env, obs)
        act = np.asarray(policy(o), dtype=np.float32)
        actions = building_actions(env, act)
        if env.central_agent:
            if partner is None:
                raise ValueError("in central mode a learner of the building agents needs a partner for `central`")
            actions[CENTRAL] = partner.act(obs, infos)[CENTRAL]
        obs, rewards, terms, _, infos = env.step(actions)
        reward = float(rewards[env.building_agents[0]])
        next_state = torch.as_tensor(env.state())
        total += reward
        if on_step is not None:
            on_step(Transition(obs=o, action=torch.as_tensor(act), reward=reward, next_obs=local_obs(env, obs),
                               done=bool(terms[env.building_agents[0]]), state=state, next_state=next_state))
        state = next_state
    return total


class TrainingProgress:
    """A training's progress over its budget: a bar on a terminal, and one log line per episode
    (steps done, return, the episode's rate in steps/s, time left at that rate), for the
    hours-long runs that have no terminal."""

    def __init__(self, name: str, *, total: int, done: int = 0):
        from tqdm import tqdm

        self.name, self.total, self.done = name, total, done
        self._mark = (done, time.monotonic())  # (steps, time) at the last episode end
        self.bar = tqdm(total=total, initial=done, desc=f"{name} train", unit="step", leave=False, disable=None)

    def step(self) -> None:
        self.done += 1
        self.bar.update(1)

    def episode(self, episode: int, ret: float, losses: dict) -> None:
        """After episode `episode` (0-based, counted over resumes) with return `ret`."""
        self.bar.set_postfix(ret=f"{ret:.1f}", **{k: f"{v:.3g}" for k, v in losses.items()})
        # The last episode's rate: a learner's first episodes (random warm-up, no updates) run faster.
        now = time.monotonic()
        rate = (self.done - self._mark[0]) / max(now - self._mark[1], 1e-9)  # steps/s
        self._mark = (self.done, now)
        left = max(self.total - self.done, 0) / rate if rate > 0 else 0.0
        log.info("%s training: episode %d, %d/%d steps (%.0f%%), return %.2f, %.1f steps/s, %dh%02dm left",
                 self.name, episode + 1, self.done, self.total, 100 * self.done / self.total, ret, rate,
                 left // 3600, left % 3600 // 60)

    def close(self) -> None:
        self.bar.close()
