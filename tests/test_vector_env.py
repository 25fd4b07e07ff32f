"""District copies (envs/vector.py): copy e of a vector env is the district a single env simulates
under copy e's actions, in both action meanings and across episodes; bad actions are refused."""

import numpy as np
import pytest
import torch

from coordbench.envs import ActionError, parallel_env, vector_env
from coordbench.envs.simulation import STEP_FIELDS

E = 3


def _random_actions(venv, rng, steps):
    return rng.uniform(venv.action_low, venv.action_high, (steps, E, venv.n_buildings, 2)).astype(np.float32)


def _single(district, period, hvac_action, actions, observe_loop=False):
    """Each copy's actions through its own DistrictParallelEnv (fast backend): (E, K, N, fields)."""
    out = []
    for e in range(E):
        env = parallel_env(district=district, period=period, hvac_action=hvac_action, observe_loop=observe_loop)
        obs, _ = env.reset()
        rows = []
        for a in actions[:, e]:
            obs, rew, _, _, info = env.step({b: a[i] for i, b in enumerate(env.building_agents)})
            rows.append([[info[b][f] for f in STEP_FIELDS] + [rew[b], info[b]["comfort_violation_k"]] + list(obs[b])
                         for b in env.building_agents])
        out.append(rows)
    return np.array(out), env


@pytest.mark.parametrize("hvac_action, observe_loop", [("heating_curve", False), ("power", False),
                                                       ("setpoint", False), ("setpoint", True)])
def test_copies_simulate_what_separate_envs_simulate(hvac_action, observe_loop, data_dir):
    venv = vector_env(copies=E, district="vermont3", period="train", hvac_action=hvac_action,
                      observe_loop=observe_loop)
    rng = np.random.default_rng(7)
    actions = _random_actions(venv, rng, venv.window.steps)
    ref, single = _single("vermont3", "train", hvac_action, actions, observe_loop)
    for episode in range(2):  # a reset starts every copy again from the same state
        obs = venv.reset()
        assert obs.shape == (E, 3, 15 if observe_loop else 14)
        rows = []
        for k, a in enumerate(actions):
            assert venv.step_index == k
            obs, rew, done, info = venv.step(a[..., 0], a[..., 1])
            assert done == (k == venv.window.steps - 1)
            rows.append(np.concatenate([np.stack([info[f] for f in STEP_FIELDS], -1), rew[..., None],
                                        info["comfort_violation_k"][..., None], obs], axis=-1))
        got = np.stack(rows, axis=1)  # (E, K, N, fields)
        assert got.shape == ref.shape
        temp, load = STEP_FIELDS.index("indoor_temp_c"), STEP_FIELDS.index("net_load_kwh")
        # The parity tolerances; torch's LSTM at batch E rounds differently from batch 1.
        np.testing.assert_allclose(got[..., temp], ref[..., temp], rtol=0, atol=1e-3)
        np.testing.assert_allclose(got[..., load], ref[..., load], rtol=0, atol=1e-4)
        np.testing.assert_allclose(got, ref, rtol=1e-4, atol=1e-4)
        # the copies really were driven apart by their actions
        assert np.abs(got[0, :, :, temp] - got[1, :, :, temp]).max() > 1.0
    # the district state of each copy, as the single env builds it (the last copy, after the period)
    np.testing.assert_allclose(venv.state()[E - 1], single.state(), rtol=1e-4, atol=1e-4)
    assert venv.clipped_actions.tolist() == [0] * E


def test_one_copy_is_the_single_env_bit_for_bit(data_dir):
    venv = vector_env(copies=1, district="vermont3", period="test")
    rng = np.random.default_rng(3)
    actions = rng.uniform(0, 1, (venv.window.steps, 1, 3, 2)).astype(np.float32) * [1, 2] - [0, 1]
    ref, _ = _single_one("vermont3", "test", actions)
    venv.reset()
    got = []
    for a in actions:
        _, rew, _, info = venv.step(a[..., 0], a[..., 1])
        got.append(np.concatenate([np.stack([info[f] for f in STEP_FIELDS], -1), rew[..., None]], -1)[0])
    np.testing.assert_array_equal(np.array(got), ref)


def _single_one(district, period, actions):
    env = parallel_env(district=district, period=period)
    env.reset()
    rows = []
    for a in actions[:, 0]:
        _, rew, _, _, info = env.step({b: a[i] for i, b in enumerate(env.building_agents)})
        rows.append([[info[b][f] for f in STEP_FIELDS] + [rew[b]] for b in env.building_agents])
    return np.array(rows), env


def test_every_adapter_gives_the_observed_loop_alike_bit_for_bit(data_dir):
    """`observe_loop=True` on one copy: the PettingZoo env, the vector env and the TorchRL env give
    the same observations and states, bit for bit, the loops' x at their end as the core holds it;
    their spaces and specs have the extra entries; `copies_of` keeps the option."""
    from tensordict import TensorDict
    from torchrl.envs.utils import check_env_specs

    from coordbench.envs import torchrl_env
    from coordbench.envs.vector import copies_of

    env = parallel_env(district="vermont3", period="test", observe_loop=True)
    venv = vector_env(copies=1, district="vermont3", period="test", observe_loop=True)
    tenv = torchrl_env(copies=1, district="vermont3", period="test", observe_loop=True)
    check_env_specs(tenv)
    n, o, s = env.n_buildings, len(env.observation_names), len(env.state_names)
    assert (o, s) == (15, 5 * n + 11 + n)  # each house 5, the shared 10 and the district load, each loop
    assert venv.observation_space == env.observation_space("building_0") and venv.state_space == env.state_space
    assert tenv.observation_spec["building", "observation"].shape == (1, n, o)
    assert tenv.observation_spec["state"].shape == (1, s)
    assert venv.observation_names == env.observation_names and venv.state_names == env.state_names
    rng = np.random.default_rng(11)
    actions = rng.uniform([0, -1], [1, 1], (env.window.steps, n, 2)).astype(np.float32)
    obs, _ = env.reset()
    vobs = venv.reset()
    td = tenv.reset()
    for k, a in enumerate(actions):
        single = np.stack([obs[b] for b in env.building_agents])
        np.testing.assert_array_equal(vobs[0], single)
        np.testing.assert_array_equal(td["building", "observation"][0].numpy(), single)
        np.testing.assert_array_equal(td["state"][0].numpy(), env.state())
        np.testing.assert_array_equal(venv.state()[0], env.state())
        np.testing.assert_array_equal(single[:, -1], env.core.loop_x[0].astype(np.float32))
        np.testing.assert_array_equal(env.state()[-n:], env.core.loop_x[0].astype(np.float32))
        assert (k == 0) == np.all(single[:, -1] == 0.5)  # the loops start at the load line and move
        obs, _, _, _, _ = env.step({b: a[i] for i, b in enumerate(env.building_agents)})
        vobs, _, _, _ = venv.step(a[None, :, 0], a[None, :, 1])
        td = tenv.step(TensorDict({"building": TensorDict({"action": torch.from_numpy(a[None])}, batch_size=(1, n))},
                                  batch_size=(1,)))["next"]
    np.testing.assert_array_equal(vobs[0], np.stack([obs[b] for b in env.building_agents]))
    pair = copies_of([env, parallel_env(district="vermont3", period="test", observe_loop=True)])
    assert pair.observe_loop and pair.reset().shape == (2, n, 15)
    with pytest.raises(ValueError, match="district copies must share"):
        copies_of([env, parallel_env(district="vermont3", period="test")])


def test_bad_actions_are_refused_and_out_of_box_ones_clipped_and_counted(data_dir):
    venv = vector_env(copies=2, district="vermont3", period="train")
    venv.reset()
    with pytest.raises(ActionError, match="shape"):
        venv.step(np.zeros((3, 2)), np.zeros((2, 3)))
    nan = np.full((2, 3), 0.5)
    nan[1, 2] = np.nan
    with pytest.raises(ActionError, match="copy 1, building 2 is not finite"):
        venv.step(nan, np.zeros((2, 3)))
    venv.step(np.array([[0.5, 1.5, 0.5], [0.5, 0.5, 0.5]]), np.array([[0.0, 0.0, -3.0], [0.0, 0.0, 0.0]]))
    assert venv.clipped_actions.tolist() == [2, 0]
    with pytest.raises(ValueError, match="copies must be a positive integer"):
        vector_env(copies=0, district="vermont3")


def test_episodes_on_copies_are_the_episodes_stepped_in_turn(data_dir):
    """`run_episodes` on the vector env of 2 envs gives each env's return, return parts and traces."""
    from coordbench.agents.rollout import run_episodes
    from coordbench.envs.vector import copies_of

    envs = [parallel_env(district="vermont3", period="test") for _ in range(2)]
    venv = copies_of(envs)
    assert venv.copies == 2 and copies_of(envs[:1]).copies == 1
    assert copies_of([parallel_env(district="vermont3", period="test", backend="citylearn")]) is None

    def policy(seed):
        rng = np.random.default_rng(seed)
        return lambda obs: rng.uniform([0, -1], [1, 1], (*obs.shape[:2], 2)).astype(np.float32)

    seen = {"list": [], "vector": []}
    out = {}
    for name, target in (("list", envs), ("vector", venv)):
        stats = [{}, {}]
        rets = run_episodes(target, policy(5), on_step=lambda t, n=name: seen[n].append(t), stats=stats)
        out[name] = (rets, stats)
    (r_list, s_list), (r_vec, s_vec) = out["list"], out["vector"]
    assert r_vec == pytest.approx(r_list, rel=1e-5)
    assert r_list[0] != pytest.approx(r_list[1], rel=1e-3)  # two copies, two trajectories
    for a, b in zip(s_list, s_vec):
        np.testing.assert_allclose(b["indoor_temp_c"], a["indoor_temp_c"], atol=1e-3)
        assert b["comfort"] == pytest.approx(a["comfort"], rel=1e-5)
    assert len(seen["list"]) == len(seen["vector"]) == 48
    for a, b in zip(seen["list"], seen["vector"]):
        assert b.obs.shape == a.obs.shape == (2, 3, 14) and b.state.shape == a.state.shape
        np.testing.assert_allclose(b.next_state.numpy(), a.next_state.numpy(), rtol=1e-4, atol=1e-3)
        assert b.done == a.done


def test_mappo_collecting_from_two_copies_learns(data_dir):
    """MAPPO's `copies = 2`: one pass is two episodes side by side; the budget counts both, the
    history has a record per episode, and the smoke-trained policy beats random actions."""
    from coordbench import registry
    from coordbench.agents.rollout import random_policy, run_episode
    from coordbench.budgets import get_budget

    env = parallel_env(district="vermont3", period="train")
    learner = registry.get("mappo").make_config({"copies": 2}).build(env)
    learner.fit(env, budget=get_budget("smoke"), seed=0)
    assert [h["episode"] for h in learner.history] == list(range(20))  # 960 steps of 48 h episodes
    assert "jan_exceedance_pct" in learner.history[9] and "jan_exceedance_pct" not in learner.history[8]
    mine = run_episode(env, learner.actions)
    rand = [run_episode(env, random_policy(env, s)) for s in range(3)]
    assert mine > max(rand), f"trained {mine:.1f} vs random {rand}"
    with pytest.raises(ValueError, match="copies must be a positive integer"):
        registry.get("mappo").make_config({"copies": 0})
    with pytest.raises(ValueError, match="needs the fast backend"):
        cl = parallel_env(district="vermont3", period="train", backend="citylearn")
        registry.get("mappo").make_config({"copies": 2}).build(cl).fit(cl, budget=get_budget("smoke"), seed=0)


def test_torchrl_collector_takes_the_copies_without_glue(data_dir):
    """`envs.torchrl_env`: TorchRL's spec check passes, its `Collector` gathers a whole period of
    every copy, and the rewards it recorded are what the vector env gives for the same actions."""
    from torchrl.collectors import Collector
    from torchrl.envs.utils import check_env_specs

    from coordbench.envs import torchrl_env

    env = torchrl_env(copies=E, district="vermont3", period="train")
    check_env_specs(env)
    batch = next(iter(Collector(env, None, frames_per_batch=E * 48, total_frames=E * 48)))  # None: random actions
    assert batch.shape == (E, 48)
    assert batch["next", "done"][:, -1].all() and not batch["next", "done"][:, :-1].any()
    actions = batch["building", "action"].numpy()  # (E, 48, N, 2)
    assert np.ptp(actions[..., 0]) > 0.5  # the random policy spans the box
    venv = vector_env(copies=E, district="vermont3", period="train")
    obs = venv.reset()
    np.testing.assert_array_equal(batch["building", "observation"][:, 0].numpy(), obs)
    for k in range(48):
        obs, rew, _, _ = venv.step(actions[:, k, :, 0], actions[:, k, :, 1])
        np.testing.assert_array_equal(batch["next", "building", "reward"][:, k, :, 0].numpy(), rew.astype(np.float32))
        np.testing.assert_array_equal(batch["next", "state"][:, k].numpy(), venv.state())


def test_local_reward_is_each_house_own_terms_on_single_env_and_copies(data_dir):
    """Own tracking and comfort credit (the *_local_reward variants): agent i's reward is
    -w_track Huber(y_ik - s_i r_k) - v_ik, s_i r_k its own mean baseline load under the constant
    reference; the same on a vector env's copy, bit for bit."""
    from coordbench.envs.reward import RewardConfig, huber, shared_reward

    cfg = RewardConfig(comfort_credit="own", tracking_credit="own")
    env = parallel_env(district="vermont3", period="test", reward=cfg)
    venv = vector_env(copies=1, district="vermont3", period="test", reward=cfg)
    base = env.baseline.traces["net_load_kwh"]
    np.testing.assert_allclose(env.house_shares * env.reference_kwh[0], base.mean(axis=0), rtol=1e-6)  # float32 traces
    env.reset()
    venv.reset()
    rng = np.random.default_rng(5)
    actions = (rng.uniform(0, 1, (24, 3, 2)) * [1, 2] - [0, 1]).astype(np.float32)
    for k, a in enumerate(actions):
        acts = {b: a[i] for i, b in enumerate(env.building_agents)}
        _, rew, _, _, info = env.step(acts)
        _, vrew, _, vinfo = venv.step(a[None, :, 0], a[None, :, 1])
        load = np.array([info[b]["net_load_kwh"] for b in env.building_agents])
        viol = np.array([info[b]["comfort_violation_k"] for b in env.building_agents])
        want = -cfg.w_track * huber(load - env.house_shares * env.reference_kwh[k], 1.0) - viol
        got = np.array([rew[b] for b in env.building_agents])
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(vrew[0], got)
        np.testing.assert_array_equal(vinfo["reward_tracking"][0], [info[b]["reward_tracking"] for b in env.building_agents])
    assert len(set(got.tolist())) == 3  # the houses' rewards differ


def test_a_reference_scale_moves_one_episode_reward_and_observations_on_single_env_and_copies(data_dir):
    """The reset option `reference_scale` (training randomisation of r_k): this episode's reward
    and observed r_k are g_k r_k, in the single env and per copy of a vector env; the physics is
    untouched and the next plain reset is the period's reference again."""
    from coordbench.envs.observations import OBS_INDEX
    from coordbench.envs.reward import RewardConfig, huber, shared_reward

    cfg = RewardConfig(comfort_credit="own", tracking_credit="own")
    env = parallel_env(district="vermont3", period="train", reward=cfg)
    venv = vector_env(copies=2, district="vermont3", period="train", reward=cfg)
    steps, r = env.window.steps, env.reference_kwh
    g = np.repeat([1.4, 0.7, 1.1], 24)[:steps]
    g = np.concatenate([g, np.ones(steps - len(g))])
    rng = np.random.default_rng(2)
    actions = (rng.uniform(0, 1, (30, 3, 2)) * [1, 2] - [0, 1]).astype(np.float32)
    ref = OBS_INDEX["reference_kwh"]

    def episode(options):
        obs, _ = env.reset(options=options)
        vobs = venv.reset(options=[options, None])
        assert obs[env.building_agents[0]][ref] == np.float32(r[0] * (1.0 if options is None else g[0]))  # float32 obs
        out = []
        for k, a in enumerate(actions):
            obs, rew, _, _, info = env.step({b: a[i] for i, b in enumerate(env.building_agents)})
            vobs, vrew, _, vinfo = venv.step(np.stack([a[:, 0]] * 2), np.stack([a[:, 1]] * 2))
            load = np.array([info[b]["net_load_kwh"] for b in env.building_agents])
            viol = np.array([info[b]["comfort_violation_k"] for b in env.building_agents])
            gk = 1.0 if options is None else g[k]
            want = -cfg.w_track * huber(load - env.house_shares * gk * r[k], 1.0) - viol
            np.testing.assert_allclose([rew[b] for b in env.building_agents], want, rtol=0, atol=1e-12)
            assert obs[env.building_agents[0]][ref] == np.float32(r[k + 1] * (1.0 if options is None else g[k + 1]))
            for c, gc in enumerate((gk, 1.0)):  # copy 0 scaled as the single env, copy 1 plain
                vwant = -cfg.w_track * huber(vinfo["net_load_kwh"][c] - env.house_shares * gc * r[k], 1.0) \
                    - vinfo["comfort_violation_k"][c]
                np.testing.assert_allclose(vrew[c], vwant, rtol=0, atol=1e-12)
            assert vobs[0, 0, ref] == obs[env.building_agents[0]][ref] and vobs[1, 0, ref] == np.float32(r[k + 1])
            assert venv.state()[0, -3] == obs[env.building_agents[0]][ref]  # the critic's state sees it too
            out.append(load)
        return np.array(out)

    plain = episode(None)
    scaled = episode({"reference_scale": g})
    np.testing.assert_array_equal(scaled, plain)  # the reference moves the reward, never the physics
    np.testing.assert_array_equal(episode(None), plain)
    assert not np.array_equal(env.episode_reference_kwh, g * r) and np.array_equal(env.episode_reference_kwh, r)
    with pytest.raises(ValueError, match=rf"reference_scale must be positive and finite of shape \({steps},\)"):
        env.reset(options={"reference_scale": np.zeros(steps)})
    # in the central mode too (the hybrid's reference_spread): the episode's r_k is the scaled one, in
    # the central agent's reward and infos, the building agents' observations and the state
    central = parallel_env(district="vermont3", period="train", central_agent=True)
    obs, _ = central.reset(options={"reference_scale": g})
    np.testing.assert_array_equal(central.episode_reference_kwh, r * g)
    assert obs["building_0"][ref] == np.float32(r[0] * g[0]) and obs["central"][-3] == np.float32(r[0] * g[0])
    _, rew, _, _, info = central.step({**{b: np.array([0.5], np.float32) for b in central.building_agents},
                                       "central": np.zeros(3, np.float32)})
    assert info["central"]["reference_kwh"] == r[0] * g[0]
    y = info["central"]["district_load_kwh"]
    temps = np.array([info[b]["indoor_temp_c"] for b in central.building_agents])
    assert rew["central"] == shared_reward(y, r[0] * g[0], temps, central.comfort_band, central.reward_config)
    central.reset()
    np.testing.assert_array_equal(central.episode_reference_kwh, r)
