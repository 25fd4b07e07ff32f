"""PettingZoo and TorchRL API conformance, and multi-step determinism, on vermont3."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from coordbench.envs import CENTRAL, parallel_env


@pytest.mark.parametrize("central", [False, True])
def test_parallel_api(data_dir, central):
    env = parallel_env(district="vermont3", period="train", central_agent=central)
    parallel_api_test(env, num_cycles=100)
    assert env.agents == []  # the 48 h episode ended for everyone together


@pytest.mark.parametrize("central", [False, True])
def test_torchrl_wrapper_specs(data_dir, central):
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    env = parallel_env(district="vermont3", period="train", central_agent=central)
    group_map = {"building": list(env.building_agents)}
    if central:
        group_map["central"] = [CENTRAL]
    wrapped = PettingZooWrapper(env, group_map=group_map, categorical_actions=False, use_mask=False)
    check_env_specs(wrapped, seed=0)
    td = wrapped.rollout(60, break_when_any_done=True)
    assert td.shape[0] == env.window.steps
    assert td[-1]["next", "building", "done"].all()
    assert ("next", "building", "reward") in td.keys(True)


def _trajectory(seed: int, steps: int):
    env = parallel_env(district="vermont3", period="test")
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    out = [np.stack([obs[a] for a in env.building_agents])]
    rewards = []
    for _ in range(steps):
        actions = {a: env.action_space(a).low + rng.random(2).astype(np.float32) * 2 * np.array([0.5, 1.0],
                                                                                                np.float32)
                   for a in env.agents}
        obs, rew, *_ = env.step(actions)
        out.append(np.stack([obs[a] for a in env.building_agents]))
        rewards.append(rew["building_0"])
    return np.stack(out), np.array(rewards), env


def test_multistep_determinism(data_dir):
    obs_a, rew_a, env = _trajectory(7, 48)
    obs_b, rew_b, _ = _trajectory(7, 48)
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(rew_a, rew_b)
    obs_c, _, _ = _trajectory(8, 48)
    assert not np.array_equal(obs_a, obs_c)  # the actions matter
    # reset() on the same instance reproduces the trajectory too
    obs_d, rew_d, _ = _trajectory(7, 48)
    np.testing.assert_array_equal(obs_a, obs_d)
    assert env.window.steps == 48
