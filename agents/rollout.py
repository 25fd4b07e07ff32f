"""The one training-episode loop the learners share: step the env with the learner's building
actions (and a partner's actions for the other groups, e.g. the battery MPC in the hybrid), and
hand each transition to the learner as tensors of shape (A, ...)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch

from envs.parallel_env import CENTRAL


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
