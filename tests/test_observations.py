"""What the learners see: a normaliser fitted on training data must not blow up on the test period."""

import numpy as np
import pytest
import torch

from coordbench import registry
from coordbench.agents.networks import Normalizer, scale_floor
from coordbench.agents.rollout import local_obs, random_policy, run_episode
from coordbench.envs import OBS_INDEX, OBS_NAMES, parallel_env


def test_normalizer_drops_constant_features_and_clips():
    x = torch.tensor([[[1.0, 5.0, 0.0]], [[3.0, 5.0, 0.0]], [[5.0, 5.0, 0.0]]])  # (T=3, A=1, F=3)
    norm = Normalizer(1, 3)
    norm.fit(x)
    assert norm.gain.tolist() == [[1.0, 0.0, 0.0]]
    z = norm.z(torch.tensor([[[5.0, -1000.0, 7.0]]]))
    assert z.tolist() == [[[1.0, 0.0, 0.0]]]  # std 2 around 3; the constant features read 0 whatever they hold
    far = norm(torch.tensor([[[3.0 + 2 * 40.0, 5.0, 0.0]]]))
    assert far[0, 0, 0].item() == Normalizer.CLIP  # 40 standard deviations out is clipped to 5
    norm.fit(x, torch.tensor([4.0, 3.0, 0.0]))  # a floor widens a narrower scale, never a constant's gain
    assert norm.scale.tolist() == [[4.0, 1.0, 1.0]] and norm.gain.tolist() == [[1.0, 0.0, 0.0]]
    norm.fit(x, torch.tensor([1.0, 0.0, 0.0]))
    assert norm.scale.tolist() == [[2.0, 1.0, 1.0]]
    assert scale_floor(["soc", "indoor_temp_c"], (20.0, 24.0)).tolist() == [0.0, 2.0]


def test_normalizer_keeps_the_range_training_fed_it_and_loads_a_model_saved_without_one():
    norm = Normalizer(2, 2)
    assert torch.isnan(norm.seen_lo).all() and torch.isnan(norm.seen_hi).all()  # nothing seen yet
    norm.fit(torch.tensor([[[100.0, 100.0]] * 2, [[-100.0, -100.0]] * 2]))  # statistics only, not training
    assert torch.isnan(norm.seen_lo).all()
    norm.see(torch.tensor([[1.0, 5.0], [0.0, 2.0]]))  # (A, F): one step
    norm.see(torch.tensor([[[-3.0, 5.0], [2.0, 2.0]], [[4.0, 6.0], [1.0, -1.0]]]))  # (C, A, F): two copies
    assert norm.seen_lo.tolist() == [[-3.0, 5.0], [0.0, -1.0]] and norm.seen_hi.tolist() == [[4.0, 6.0], [2.0, 2.0]]
    assert [a.tolist() for a in norm.arrays(slice(1, 2))[3:]] == [[[0.0, -1.0]], [[2.0, 2.0]]]
    old = {k: v for k, v in norm.state_dict().items() if k in ("loc", "scale", "gain")}  # saved before ranges
    again = Normalizer(2, 2)
    again.load_state_dict(old)
    assert torch.equal(again.scale, norm.scale) and torch.equal(again.gain, norm.gain)
    assert torch.isnan(again.seen_lo).all() and torch.isnan(again.seen_hi).all()
    again.load_state_dict(norm.state_dict())
    assert torch.equal(again.seen_lo, norm.seen_lo) and torch.equal(again.seen_hi, norm.seen_hi)


def test_january_warmup_normaliser_keeps_february_rbc_observations_in_range(data_dir):
    # The defect this guards against: r_k is constant within an episode, got unit scale from the
    # January warm-up, and read z = -38 in February on vermont25.
    train = parallel_env(district="vermont25", period="train")
    warm = []
    run_episode(train, random_policy(train, 0), on_step=lambda tr: warm.append(tr.obs))
    norm = Normalizer(train.n_buildings, len(OBS_NAMES))
    norm.fit(torch.stack(warm), scale_floor(OBS_NAMES, train.comfort_band))  # as the learners fit it
    assert (norm.gain[:, OBS_INDEX["reference_kwh"]] == 0).all()  # constant in January: not an input
    # The setpoint loop holds the warm-up's houses within about 0.6 K (std): without the floor of
    # half the band (2 K), the RBC's February read z = 7.7 on house 3 (27.1 degC).
    assert (norm.scale[:, OBS_INDEX["indoor_temp_c"]] == 2.0).all()

    test = parallel_env(district="vermont25", period="test")
    rbc = registry.get("rbc").make_config({}).build(test)
    obs, infos = test.reset()
    rbc.reset(test)
    feb = [local_obs(test, obs)]
    while test.agents:
        obs, _, _, _, infos = test.step(rbc.act(obs, infos))
        feb.append(local_obs(test, obs))
    z = norm.z(torch.stack(feb)).abs().amax(dim=(0, 1))  # per feature, over hours and houses
    worst = {name: round(float(v), 2) for name, v in zip(OBS_NAMES, z)}
    assert max(worst.values()) < 5, worst
    assert np.isfinite(list(worst.values())).all()


def test_observe_loop_appends_each_houses_setpoint_loop_state_and_changes_nothing_else(data_dir):
    """`observe_loop=True` (issue 47, item 5): a building agent's observation is the default one plus
    its house's setpoint-loop state, the load curve's x (0.5 at reset, then what the loop applied
    in the hour just simulated, x' = clip(x + 0.04 (20 + 4 a - T_in), 0, 1) by hand); the district
    state gains every house's after the district load; the default is the observation as it was
    built before the option (the step fields and the shared features, nothing more)."""
    from coordbench.envs.observations import LOOP_NAME, state_names
    from coordbench.envs.spaces import box

    plain = parallel_env(district="vermont3", period="train")
    loop = parallel_env(district="vermont3", period="train", observe_loop=True)
    n = loop.n_buildings
    assert plain.observation_names == OBS_NAMES and loop.observation_names == OBS_NAMES + (LOOP_NAME,)
    assert plain.state_names == state_names(n) and loop.state_names == state_names(n) + (LOOP_NAME,) * n
    assert plain.observation_space("building_0") == box(-np.inf, np.inf, len(OBS_NAMES))  # as before
    assert plain.state_space == box(-np.inf, np.inf, len(state_names(n)))
    space = loop.observation_space("building_0")
    assert space.shape == (15,) and (space.low[-1], space.high[-1]) == (0.0, 1.0)
    assert np.all(space.low[:-1] == -np.inf) and np.all(space.high[:-1] == np.inf)
    assert loop.state_space.shape == (len(state_names(n)) + n,)
    assert (loop.state_space.low[-n:] == 0).all() and (loop.state_space.high[-n:] == 1).all()

    setpoints = np.array([[0.9, 0.1, 0.5], [0.9, 0.1, 0.5], [0.2, 1.0, 0.5], [0.2, 1.0, 0.5]], np.float32)
    obs_p, info_p = plain.reset()
    obs_l, _ = loop.reset()
    x = np.full(n, 0.5)
    for k in range(len(setpoints) + 1):
        p = np.stack([obs_p[a] for a in plain.building_agents])
        got = np.stack([obs_l[a] for a in loop.building_agents])
        # the default observation is what it always was: own step fields, then the shared features
        own = np.array([[info_p[a][f] for f in OBS_NAMES[:4]] for a in plain.building_agents])
        want = np.concatenate([own, np.repeat(plain.core.shared_features()[0][None], n, axis=0)], axis=1)
        np.testing.assert_array_equal(p, want.astype(np.float32))
        np.testing.assert_array_equal(got[:, :-1], p)  # the same district: the loop's state is only observed
        np.testing.assert_array_equal(got[:, -1], x.astype(np.float32))  # the hand-computed loop
        np.testing.assert_array_equal(got[:, -1], loop.core.loop_x[0].astype(np.float32))
        np.testing.assert_array_equal(loop.state()[:-n], plain.state())
        np.testing.assert_array_equal(loop.state()[-n:], x.astype(np.float32))
        if k == len(setpoints):
            break
        a = setpoints[k]  # setpoints across the band, as the agents send them (float32)
        # the loop by hand, on the indoor temperature the agents observed (own[:, 0], float64 as the loop reads it)
        x = np.clip(x + 0.04 * (20.0 + a.astype(float) * 4.0 - own[:, 0]), 0.0, 1.0)
        obs_p, _, _, _, info_p = plain.step({b: np.array([a[i], 0], np.float32) for i, b in enumerate(plain.agents)})
        obs_l, _, _, _, _ = loop.step({b: np.array([a[i], 0.0], np.float32) for i, b in enumerate(loop.agents)})
    assert np.ptp(x) > 0.05 and not np.allclose(x, 0.5)  # the houses' loops moved apart
    # the loop runs in the setpoint meaning only; the option is a bool
    with pytest.raises(ValueError, match=r"observe_loop observes the setpoint loop, which only hvac_action "
                                         r"'setpoint' runs, not 'heating_curve'"):
        parallel_env(district="vermont3", period="train", hvac_action="heating_curve", observe_loop=True)
    with pytest.raises(ValueError, match="observe_loop must be true or false, got 'yes'"):
        parallel_env(district="vermont3", period="train", observe_loop="yes")


def test_a_central_agent_beside_observed_loops_sees_them_at_the_end_of_its_state(data_dir):
    """In the central mode (the hybrid) the `central` agent's observation is the state, the loops'
    x at its end; the battery MPC reads its houses' SOC and heat-pump energy from the state's
    building-major block, so it acts as it does without them."""
    states, actions = {}, {}
    for loop in (False, True):
        env = parallel_env(district="vermont3", period="train", central_agent=True, observe_loop=loop)
        mpc = registry.get("battery_mpc").make_config().build(env)
        obs, infos = env.reset()
        mpc.reset(env)
        states[loop], actions[loop] = [], []
        for _ in range(3):
            act = mpc.act(obs, infos)
            act.update({a: np.array([0.8], np.float32) for a in env.building_agents})
            states[loop].append(obs["central"])
            actions[loop].append(act["central"])
            obs, _, _, _, infos = env.step(act)
        assert env.observation_space("central").shape == (len(env.state_names),)
    n = 3
    for s0, s1 in zip(states[False], states[True]):
        np.testing.assert_array_equal(s1[:-n], s0)
    assert not np.all(states[True][-1][-n:] == 0.5)
    np.testing.assert_array_equal(np.array(actions[True]), np.array(actions[False]))
