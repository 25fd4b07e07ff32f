"""PettingZoo and TorchRL API conformance (wrapper, collector, render modes), and multi-step determinism, on vermont3."""

import numpy as np
import pytest
import torch
from pettingzoo.test import parallel_api_test

from coordbench.envs import CENTRAL, OBS_INDEX, parallel_env


@pytest.mark.parametrize("central", [False, True])
def test_parallel_api(data_dir, central):
    env = parallel_env(district="vermont3", period="train", central_agent=central)
    parallel_api_test(env, num_cycles=100)
    assert env.agents == []  # the 48 h episode ended for everyone together


def _wrapped(central: bool):
    """vermont3 in TorchRL's own PettingZooWrapper: a `building` group (and `central`)."""
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    env = parallel_env(district="vermont3", period="train", central_agent=central)
    group_map = {"building": list(env.building_agents)}
    if central:
        group_map["central"] = [CENTRAL]
    return env, PettingZooWrapper(env, group_map=group_map, categorical_actions=False, use_mask=False)


@pytest.mark.parametrize("central", [False, True])
def test_torchrl_wrapper_specs(data_dir, central):
    from torchrl.envs.utils import check_env_specs

    env, wrapped = _wrapped(central)
    check_env_specs(wrapped, seed=0)
    td = wrapped.rollout(60, break_when_any_done=True)
    assert td.shape[0] == env.window.steps
    assert td[-1]["next", "building", "done"].all()
    assert ("next", "building", "reward") in td.keys(True)


@pytest.mark.parametrize("central", [False, True])
def test_torchrl_collector(data_dir, central):
    # TorchRL's own Collector over its PettingZooWrapper, random policy, no custom glue: batches
    # run across the 48 h episode's end and reset through it.
    from torchrl.collectors import Collector

    env, wrapped = _wrapped(central)
    collector = Collector(wrapped, None, frames_per_batch=40, total_frames=120)
    batches = list(collector)
    collector.shutdown()
    assert [b.shape[0] for b in batches] == [40, 40, 40]
    td = torch.cat(batches)
    done = td["next", "building", "done"].squeeze(-1).all(-1)
    assert done.nonzero().squeeze(-1).tolist() == [47, 95]  # one 48 h episode ends every 48 frames
    low, high = (torch.as_tensor(x) for x in (env.action_space("building_0").low, env.action_space("building_0").high))
    act = td["building", "action"]
    assert ((act >= low) & (act <= high)).all()
    hours = td["building", "observation"][..., OBS_INDEX["hour_cos"]]
    assert torch.equal(hours[0], hours[48]) and not torch.equal(hours[0], hours[1])  # the reset restarted the period
    if central:
        assert td["central", "action"].shape == (120, 1, env.n_buildings)


@pytest.mark.parametrize("central", [False, True])
def test_render_mode(data_dir, central):
    env = parallel_env(district="vermont3", period="train", central_agent=central)
    assert env.render_mode is None and env.metadata["render_modes"] == ["ansi"]
    with pytest.warns(UserWarning, match="without a render_mode"):
        assert env.render() is None  # no mode asked for: a warning, nothing drawn
    env = parallel_env(district="vermont3", period="train", central_agent=central, render_mode="ansi")
    env.reset()
    assert env.render().startswith("k 0/48")
    obs, *_, infos = env.step({a: env.action_space(a).high for a in env.agents})  # heat pumps flat out
    line = env.render()
    y = sum(infos[a]["net_load_kwh"] for a in env.building_agents)
    n_out = sum(infos[a]["comfort_violation_k"] > 0 for a in env.building_agents)
    assert line.startswith(f"k 1/48  district {y:.2f} kWh  r_k {env.reference_kwh[0]:.2f} kWh")
    assert f"out of band {n_out}/3" in line
    with pytest.raises(ValueError, match="render_mode 'human' is not supported"):
        parallel_env(district="vermont3", period="train", central_agent=central, render_mode="human")


def _trajectory(seed: int, env=None):
    """A whole vermont3 test episode under seeded uniform actions: observations, rewards, infos."""
    env = env or parallel_env(district="vermont3", period="test")
    rng = np.random.default_rng(seed)
    obs, infos = env.reset(seed=seed)
    out, rewards, all_infos = [np.stack([obs[a] for a in env.building_agents])], [], [infos]
    while env.agents:
        actions = {a: rng.uniform(env.action_space(a).low, env.action_space(a).high).astype(np.float32)
                   for a in env.agents}
        obs, rew, _, _, infos = env.step(actions)
        out.append(np.stack([obs[a] for a in env.building_agents]))
        rewards.append([rew[a] for a in env.building_agents])
        all_infos.append(infos)
    return np.stack(out), np.array(rewards), all_infos, env


def test_multistep_determinism(data_dir):
    obs_a, rew_a, infos_a, env = _trajectory(7)
    assert len(rew_a) == env.window.steps == 48  # the whole episode
    obs_b, rew_b, infos_b, _ = _trajectory(7)
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(rew_a, rew_b)
    assert infos_a == infos_b  # every numeric info, every step, exactly
    obs_c, _, infos_c, _ = _trajectory(8)
    assert not np.array_equal(obs_a, obs_c) and infos_a != infos_c  # the actions matter
    # reset() on the same instance reproduces the trajectory too
    obs_d, rew_d, infos_d, _ = _trajectory(7, env)
    np.testing.assert_array_equal(obs_a, obs_d)
    np.testing.assert_array_equal(rew_a, rew_d)
    assert infos_a == infos_d


def test_building_and_stepping_an_env_leaves_the_process_settings_alone(data_dir, monkeypatch):
    """Thread counts are the caller's (the simulation scopes its own one thread), and CityLearn's
    offline switch is set only while it builds."""
    import os

    monkeypatch.delenv("CITYLEARN_OFFLINE", raising=False)
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        env = parallel_env(district="vermont3", period="train")
        env.reset()
        for _ in range(3):
            env.step({a: env.action_space(a).sample() for a in env.agents})
        assert torch.get_num_threads() == 2
        assert "CITYLEARN_OFFLINE" not in os.environ
    finally:
        torch.set_num_threads(before)
