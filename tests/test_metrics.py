"""Metrics and reward against hand-worked examples."""

import numpy as np
import pytest

from coordbench import metrics
from coordbench.envs.reward import RewardConfig, huber, shared_reward

BAND = (20.0, 24.0)


def test_nmbe_cvrmse_hand_worked():
    r = np.full(4, 10.0)
    # errors 0, +2, -2, 0: no bias; RMS error sqrt(8/4) = 1.414 kWh on a 10 kWh reference.
    y = np.array([10.0, 12.0, 8.0, 10.0])
    assert metrics.nmbe_pct(y, r) == pytest.approx(0.0)
    assert metrics.cvrmse_pct(y, r) == pytest.approx(100 * np.sqrt(2) / 10)
    # a constant +1 kWh offset: 10 % bias and 10 % CV(RMSE)
    assert metrics.nmbe_pct(np.full(4, 11.0), r) == pytest.approx(10.0)
    assert metrics.cvrmse_pct(np.full(4, 11.0), r) == pytest.approx(10.0)
    # NMBE normalises by the mean reference, not per step
    assert metrics.nmbe_pct(np.array([6.0, 14.0]), np.array([5.0, 15.0])) == pytest.approx(0.0)
    assert metrics.nmbe_pct(np.array([6.0, 16.0]), np.array([5.0, 15.0])) == pytest.approx(10.0)


def test_comfort_hand_worked_including_a_building_that_never_leaves_the_band():
    temps = np.array([[21.0, 19.0], [21.0, 25.0], [23.9, 22.0], [20.0, 18.5]])  # (K=4, N=2)
    np.testing.assert_allclose(metrics.violation_k(temps, BAND)[:, 1], [1.0, 1.0, 0.0, 1.5])
    np.testing.assert_allclose(metrics.exceedance_pct(temps, BAND), [0.0, 75.0])
    np.testing.assert_allclose(metrics.discomfort_kh(temps, BAND), [0.0, 3.5])
    np.testing.assert_allclose(metrics.discomfort_kh(temps, BAND, dt_h=0.25), [0.0, 0.875])


def test_spatial_variability_hand_worked():
    ctrl = np.array([[1.0, 2.0, 3.0], [2.0, 2.0, 2.0], [5.0, 1.0, 3.0]])
    rbc = np.array([[1.0, 1.0, 1.0], [2.0, 2.0, 2.0], [1.0, 1.0, 1.0]])
    # dy rows: (0, 1, 2) -> sigma sqrt(2/3); (0, 0, 0) -> 0; (4, 0, 2) -> sqrt(8/3)
    sigma = metrics.spatial_sigma_kwh(ctrl, rbc)
    np.testing.assert_allclose(sigma, [np.sqrt(2 / 3), 0.0, np.sqrt(8 / 3)])
    m = metrics.period_metrics(load=ctrl, temp_c=np.full((3, 3), 22.0), reference=np.full(3, 6.0),
                               baseline_load=np.ones((3, 3)), rbc_load=rbc, band=BAND)
    assert m["sv_med_kwh"] == pytest.approx(np.sqrt(2 / 3))
    # per building, median |dy|: (0, 0, 4) -> 0; (1, 0, 0) -> 0; (2, 0, 2) -> 2
    np.testing.assert_allclose(m["per_building"]["sv_med_kwh"], [0.0, 0.0, 2.0])
    # district loads 6, 6, 9 against 6: bias 1 kWh = 16.67 %; per building the share is 1/3 -> r_i = 2
    assert m["nmbe"] == pytest.approx(100 / 6 * 1.0)
    # building means 8/3, 5/3, 8/3 kWh against r_i = 2 kWh
    np.testing.assert_allclose(m["per_building"]["nmbe"], [100 / 2 * (8 / 3 - 2), 100 / 2 * (5 / 3 - 2),
                                                           100 / 2 * (8 / 3 - 2)])
    assert m["exceedance_pct"] == 0.0 and m["discomfort_kh"] == 0.0


def test_huber_and_shared_reward():
    assert huber(0.5, 1.0) == pytest.approx(0.125)
    assert huber(-3.0, 1.0) == pytest.approx(2.5)  # delta (|e| - delta/2)
    cfg = RewardConfig(w_track=2.0, w_comfort=3.0, delta_kwh_per_building=1.0)
    # 2 houses, e = 6 kWh -> 3 kWh/house -> Huber 2.5; violations 1 K and 0 K -> C = 0.5
    r = shared_reward(26.0, 20.0, np.array([19.0, 22.0]), BAND, cfg)
    assert r == pytest.approx(-(2.0 * 2.5 + 3.0 * 0.5))
    assert shared_reward(20.0, 20.0, np.array([21.0, 22.0]), BAND, cfg) == 0.0


def test_own_comfort_credit_by_hand():
    from coordbench.envs.reward import agent_rewards

    cfg = RewardConfig(w_track=2.0, w_comfort=3.0, comfort_credit="own")
    # error 6 kWh over 2 houses = 3 kWh/house: Huber 2.5, tracking term 5; violations 1 K and 0 K.
    r = agent_rewards(26.0, 20.0, np.array([19.0, 22.0]), BAND, cfg)
    np.testing.assert_allclose(r, [-(5.0 + 3.0), -5.0])
    assert r.mean() == pytest.approx(shared_reward(26.0, 20.0, np.array([19.0, 22.0]), BAND, cfg))  # the mean is shared
    shared = agent_rewards(26.0, 20.0, np.array([19.0, 22.0]), BAND, RewardConfig(w_track=2.0, w_comfort=3.0))
    np.testing.assert_array_equal(shared, [-6.5, -6.5])
    with pytest.raises(ValueError, match="comfort_credit 'mine'"):
        RewardConfig(comfort_credit="mine")
    for bad in (float("nan"), -1.0, float("inf")):
        with pytest.raises(ValueError, match="reward weight w_track"):
            RewardConfig(w_track=bad)


def test_own_tracking_credit_by_hand():
    from coordbench.envs.reward import agent_rewards, house_shares, reward_terms

    # baseline means 3 and 1 kWh: shares 0.75 and 0.25 of r = 20 kWh, i.e. 15 and 5 kWh.
    shares = house_shares(np.array([[2.0, 0.5], [4.0, 1.5]]))
    np.testing.assert_allclose(shares, [0.75, 0.25])
    cfg = RewardConfig(w_track=2.0, w_comfort=3.0, comfort_credit="own", tracking_credit="own")
    # house errors 15.5 - 15 = 0.5 (Huber 0.125) and 10.5 - 5 = 5.5 (Huber 5.0); violations 1 and 0 K.
    r = agent_rewards(26.0, 20.0, np.array([19.0, 22.0]), BAND, cfg, np.array([15.5, 10.5]), shares)
    np.testing.assert_allclose(r, [-(2.0 * 0.125 + 3.0), -(2.0 * 5.0)])
    # E = 2 district copies at once: the second copy on the reference exactly scores 0 tracking
    track, comfort = reward_terms(np.array([26.0, 20.0]), 20.0, np.array([[19.0, 22.0], [21.0, 22.0]]), BAND, cfg,
                                  np.array([[15.5, 10.5], [15.0, 5.0]]), shares)
    np.testing.assert_allclose(track, [[-0.25, -10.0], [0.0, 0.0]])
    np.testing.assert_allclose(comfort, [[-3.0, 0.0], [0.0, 0.0]])
    with pytest.raises(ValueError, match="needs each house's net load"):
        agent_rewards(26.0, 20.0, np.array([19.0, 22.0]), BAND, cfg)
    with pytest.raises(ValueError, match="positive mean baseline district load"):
        house_shares(np.array([[-1.0, 0.5]]))
    with pytest.raises(ValueError, match="tracking_credit 'mine'"):
        RewardConfig(tracking_credit="mine")


def test_default_weights_rank_the_comfortable_midpoint_above_colder_houses(data_dir):
    """The learners' reward must not pay for cold houses. vermont25 January, every heat pump held at
    a constant point of the heating curve, batteries idle (measured: 0.4 leaves 49 % of house-hours
    out of band, 0.5 leaves 5.7 %). With the first weights (w_track = w_comfort = 1) the colder 0.4
    scored better (-1283 against -1348); with the default (1/12 and 1, the MPC's exchange rate) 0.5 wins."""
    from coordbench.agents.rollout import run_episode
    from coordbench.envs import parallel_env

    cfg = RewardConfig()
    assert cfg.w_track == pytest.approx(1 / 12) and cfg.w_comfort == 1.0
    env = parallel_env(district="vermont25", period="train", hvac_action="heating_curve")
    parts = {}
    for x in (0.4, 0.5):
        s = {}
        run_episode(env, lambda o, x=x: np.tile(np.array([x, 0.0], np.float32), (env.n_buildings, 1)), stats=s)
        parts[x] = (s["tracking"] / cfg.w_track, s["comfort"])  # (minus the summed Huber loss, minus the K.h per house)

    def ret(x, w_track):
        return w_track * parts[x][0] + parts[x][1]

    assert ret(0.5, cfg.w_track) > ret(0.4, cfg.w_track) + 200
    assert ret(0.4, 1.0) > ret(0.5, 1.0)  # the defect the default weight removes
    assert -parts[0.4][1] > 10 * -parts[0.5][1]  # 0.4 is the colder one by far


def test_difference_tracking_credit_by_hand():
    from coordbench.envs.reward import agent_rewards, house_shares, reward_terms

    shares = house_shares(np.array([[2.0, 0.5], [4.0, 1.5]]))  # 0.75 and 0.25 of r = 20 kWh: 15 and 5 kWh
    cfg = RewardConfig(w_track=2.0, w_comfort=3.0, tracking_credit="difference")
    # district 26 kWh over 2 houses: error 3 kWh/house, on the linear branch (delta 1): slope 1.
    # House deviations 15.5 - 15 = 0.5 and 10.5 - 5 = 5.5; shared comfort 0.5 K each.
    r = agent_rewards(26.0, 20.0, np.array([19.0, 22.0]), BAND, cfg, np.array([15.5, 10.5]), shares)
    np.testing.assert_allclose(r, [-(2.0 * 0.5 + 1.5), -(2.0 * 5.5 + 1.5)])
    # quadratic branch: district 20.8 kWh, error 0.4 kWh/house, slope 0.4; deviations -0.2 and 1.0.
    # Below r_k (district 18 kWh, error -1 kWh/house, slope -1): the house above its share is paid.
    track, _ = reward_terms(np.array([20.8, 18.0]), 20.0, np.array([[21.0, 22.0], [21.0, 22.0]]), BAND, cfg,
                            np.array([[14.8, 6.0], [12.0, 6.0]]), shares)
    np.testing.assert_allclose(track, [[2.0 * 0.4 * 0.2, -2.0 * 0.4 * 1.0], [2.0 * -3.0, 2.0 * 1.0]])
    # summed over the houses: -w_track Huber'(e/N) e, the N shared terms' first-order change
    np.testing.assert_allclose(track.sum(axis=1), [-2.0 * 0.4 * 0.8, -2.0 * -1.0 * -2.0])
    with pytest.raises(ValueError, match="difference tracking credit needs each house's net load"):
        agent_rewards(26.0, 20.0, np.array([19.0, 22.0]), BAND, cfg)


def test_comfort_margin_by_hand():
    from coordbench.envs.reward import agent_rewards, narrowed_band, reward_terms

    # margin 0.5 K: the agents' band is 20.5-23.5 degC. Houses at 20.2 (inside the band, 0.3 K
    # inside the margin), 23.9 (0.4 K) and 19.0 (1.5 K) degC; own credit: their own violations.
    temps = np.array([20.2, 23.9, 19.0])
    cfg = RewardConfig(w_track=0.0, comfort_credit="own", comfort_margin_k=0.5)
    _, comfort = reward_terms(30.0, 30.0, temps, BAND, cfg)
    np.testing.assert_allclose(comfort, [-0.3, -0.4, -1.5])
    # shared credit: the mean, 2.2 / 3; no margin: today's term, the band's own violations
    np.testing.assert_allclose(agent_rewards(30.0, 30.0, temps, BAND, RewardConfig(w_track=0.0, comfort_margin_k=0.5)),
                               [-2.2 / 3] * 3)
    np.testing.assert_array_equal(reward_terms(30.0, 30.0, temps, BAND, RewardConfig(w_track=0.0, comfort_credit="own"))[1],
                                  [-0.0, -0.0, -1.0])
    # a band per house narrows house by house; the metrics' band stays as it was
    per_house = np.array([[20.0, 24.0], [19.0, 22.0]])
    np.testing.assert_array_equal(narrowed_band(per_house, 0.5), [[20.5, 23.5], [19.5, 21.5]])
    np.testing.assert_array_equal(metrics.violation_k(np.array([20.2]), BAND), [0.0])
    # a pair: (low edge, high edge); the high edge's margin alone leaves 20.2 degC uncounted
    np.testing.assert_array_equal(narrowed_band(per_house, (0.0, 0.5)), [[20.0, 23.5], [19.0, 21.5]])
    _, comfort = reward_terms(30.0, 30.0, temps, BAND, RewardConfig(w_track=0.0, comfort_credit="own", comfort_margin_k=(0, 0.5)))
    np.testing.assert_allclose(comfort, [0.0, -0.4, -1.0])
    with pytest.raises(ValueError, match=r"comfort_margin_k 1.5 K leaves no band: the narrowest band is 3 K wide"):
        narrowed_band(per_house, 1.5)
    with pytest.raises(ValueError, match=r"comfort_margin_k \(2.0, 1.0\) K leaves no band"):
        narrowed_band(per_house, (2.0, 1.0))
    for bad in (-0.1, float("nan"), "a", (0.1,), (0.1, -1), True):
        with pytest.raises(ValueError, match="comfort_margin_k = .* must be a finite number >= 0"):
            RewardConfig(comfort_margin_k=bad)
    from coordbench import registry
    with pytest.raises(ValueError, match="comfort_margin_k = 'a' must be"):
        registry.get("isac").make_config({"comfort_margin_k": "a"})


def test_comfort_margin_reaches_the_hybrids_building_agents_and_not_the_metrics(data_dir):
    """The option on the hybrid's building agents sets its env's reward: each agent's comfort term
    counts from the narrowed band while `comfort_violation_k` (the metrics') counts from the band."""
    from coordbench import registry
    from coordbench.envs import parallel_env
    from coordbench.runner import env_options, reward_config

    cfg = registry.get("hybrid").make_config({"building_options": {"comfort_credit": "own", "comfort_margin_k": 1.0}})
    opts = env_options(cfg)
    assert opts["comfort_margin_k"] == 1.0 and "comfort_margin_k" not in env_options(registry.get("hybrid").make_config({}))
    env = parallel_env(district="vermont3", period="train", hvac_action="setpoint", reward=reward_config(opts))
    env.reset(seed=0)
    for _ in range(6):  # every setpoint at 20.4 degC (0.1 of the band): the houses settle near the low edge
        _, _, _, _, infos = env.step({a: np.array([0.1, 0.0], np.float32) for a in env.agents})
    temps = np.array([infos[a]["indoor_temp_c"] for a in env.building_agents])
    assert np.any((temps > 20.0) & (temps < 21.0))  # inside the band, inside the margin
    np.testing.assert_allclose([infos[a]["reward_comfort"] for a in env.building_agents],
                               -(np.maximum(0, 21.0 - temps) + np.maximum(0, temps - 23.0)))
    np.testing.assert_allclose([infos[a]["comfort_violation_k"] for a in env.building_agents],
                               np.maximum(0, 20.0 - temps) + np.maximum(0, temps - 24.0))
    with pytest.raises(ValueError, match="comfort_margin_k 2.5 K leaves no band"):
        parallel_env(district="vermont3", period="train", reward=RewardConfig(comfort_margin_k=2.5))


def test_protocol_return_hand_worked_two_houses_two_hours():
    from coordbench.envs.reward import PROTOCOL_REWARD

    # Hour 1: houses 2 + 3 = 5 kWh against r = 3: e/N = 1 kWh per house, on the quadratic branch:
    #   Huber = 1^2 / 2 = 0.5; temperatures 19.5 and 22 degC: violations 0.5 and 0 K, C = 0.25.
    # Hour 2: 4 + 5 = 9 kWh against 3: e/N = 3, on the linear branch: Huber = 1 (3 - 1/2) = 2.5;
    #   24.5 and 25 degC: violations 0.5 and 1 K, C = 0.75.
    # tracking = -(1/12)(0.5 + 2.5) = -0.25, comfort = -(0.25 + 0.75) = -1, return -1.25.
    loads = np.array([[2.0, 3.0], [4.0, 5.0]])
    temps = np.array([[19.5, 22.0], [24.5, 25.0]])
    r = np.array([3.0, 3.0])
    got = metrics.protocol_return(district_load=loads.sum(axis=1), reference=r, temp_c=temps, band=BAND,
                                  reward=PROTOCOL_REWARD)
    assert got == pytest.approx({"return": -1.25, "return_tracking": -0.25, "return_comfort": -1.0}, abs=1e-12)
    # the shared reward of each hour, summed: the same number
    assert got["return"] == pytest.approx(sum(shared_reward(y, 3.0, t, BAND, PROTOCOL_REWARD)
                                              for y, t in zip(loads.sum(axis=1), temps)), abs=1e-12)
    assert PROTOCOL_REWARD == RewardConfig()  # the protocol's weights are the defaults
    # a run's period metrics carry it
    m = metrics.period_metrics(load=loads, temp_c=temps, reference=r, baseline_load=np.ones((2, 2)), rbc_load=None,
                               band=BAND, reward=PROTOCOL_REWARD)
    assert {k: m[k] for k in metrics.RETURN_METRICS} == got
    with pytest.raises(ValueError, match=r"temp_c \(K, N\)"):
        metrics.protocol_return(district_load=r, reference=r, temp_c=temps[0], band=BAND, reward=PROTOCOL_REWARD)


def test_equity_by_hand():
    from coordbench.metrics import equity

    # K.h 0, 0, 0, 0, 10 over 5 houses: sum_ij |x_i - x_j| = 2 * 4 * 10 = 80, 2 N^2 mean = 2 * 25 * 2
    # = 100: Gini 0.8 = (N - 1) / N; the worst fifth (1 house) bears all of it.
    assert equity([0.0, 0.0, 0.0, 0.0, 10.0]) == pytest.approx({"gini_kh": 0.8, "worst_kh": 10.0, "worst20_share": 1.0})
    # equal houses: Gini 0, the worst ceil(6 / 5) = 2 houses of 6 bear 2/6
    assert equity([3.0] * 6) == pytest.approx({"gini_kh": 0.0, "worst_kh": 3.0, "worst20_share": 1 / 3})
    # 1, 2, 3, 4: sum_ij |x_i - x_j| = 2 (1+2+3+1+2+1) = 20, 2 N^2 mean = 2 * 16 * 2.5 = 80: 0.25;
    # the worst ceil(0.8) = 1 house bears 4 / 10
    assert equity([1.0, 2.0, 3.0, 4.0]) == pytest.approx({"gini_kh": 0.25, "worst_kh": 4.0, "worst20_share": 0.4})
    nobody = equity([0.0, 0.0])
    assert nobody["gini_kh"] == 0.0 and nobody["worst_kh"] == 0.0 and np.isnan(nobody["worst20_share"])
    with pytest.raises(ValueError, match="equity needs each house's K.h"):
        equity([1.0, -2.0])


def test_lorenz_points_by_hand():
    from coordbench.figures import lorenz_points

    houses, share = lorenz_points([3.0, 0.0, 1.0])  # sorted 0, 1, 3 of 4 K.h
    np.testing.assert_allclose(houses, [0, 1 / 3, 2 / 3, 1])
    np.testing.assert_allclose(share, [0, 0, 0.25, 1])
    np.testing.assert_allclose(lorenz_points([0.0, 0.0])[1], [0, 0.5, 1])  # nobody: the diagonal
