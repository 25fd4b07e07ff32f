"""The hvac action's meaning: the heating curve keeps a house comfortable at the action's midpoint."""

import json

import numpy as np
import pytest

from coordbench.envs import parallel_env
from coordbench.envs.hvac import DESIGN_C, SETPOINT_GAIN_PER_KH, curve, power_fraction, setpoint_curve_action


def test_power_fraction_by_hand():
    # Q = 2 x Q_d (20 - T_out) / 40; at T_out = 0 and x = 0.5: Q = Q_d / 2 = 5 kW thermal from
    # Q_d = 10, at COP 2.5 that is 2 kW electric, a fifth of a 10 kW heat pump.
    frac = power_fraction(np.array([0.5, 1.0, 0.0]), 0.0, np.array([2.5, 2.5, 2.5]), np.array([10.0, 10.0, 10.0]),
                          np.array([10.0, 1.0, 10.0]))
    np.testing.assert_allclose(frac, [0.2, 1.0, 0.0])  # the second asks 4 kW of a 1 kW pump: clipped
    assert curve(DESIGN_C) == 1.0 and curve(25.0) == 0.0


def test_setpoint_loop_by_hand():
    # Band 20-24 degC. Heating: x = 0.5 asks for 22 degC; from the load line (0.5), a house at 22
    # stays on it, one 4 K colder gets 0.5 + 4 g, one 4 K warmer 0.5 - 4 g; x = 0 asks for 20 degC,
    # x = 1 for 24. The loop integrates: the next hour starts from this hour's x.
    g = SETPOINT_GAIN_PER_KH
    band = (20.0, 24.0)
    heat = setpoint_curve_action(np.array([0.5, 0.5, 0.5, 0.0, 1.0]), np.array([22.0, 18.0, 26.0, 22.0, 22.0]),
                                 band, np.full(5, 0.5), "heating")
    np.testing.assert_allclose(heat, [0.5, 0.5 + 4 * g, 0.5 - 4 * g, 0.5 - 2 * g, 0.5 + 2 * g])
    again = setpoint_curve_action(np.array([0.5, 0.5]), np.array([18.0, 21.0]), band, heat[1:3], "heating")
    np.testing.assert_allclose(again, [0.5 + 8 * g, 0.5 - 3 * g])  # 4 K cold twice; 1 K cold after 4 K warm
    # Cooling mirrors it, signed as CityLearn's cooling (negative): x = -1 asks for 20 degC, the
    # most cooling; a house warmer than its setpoint gets more cooling. The state is unsigned.
    cool = setpoint_curve_action(np.array([-0.5, -0.5, -1.0, -0.0]), np.array([22.0, 26.0, 22.0, 22.0]),
                                 band, np.array([0.5, 0.5, 0.5, 0.3]), "cooling")
    np.testing.assert_allclose(cool, [-0.5, -(0.5 + 4 * g), -(0.5 + 2 * g), -(0.3 - 2 * g)])
    # The loop's x stays within [0, 1] (off to twice the load line), so it never winds up.
    np.testing.assert_allclose(setpoint_curve_action(np.array([0.5, 0.5]), np.array([60.0, -20.0]), band,
                                                     np.array([0.5, 0.5])), [0.0, 1.0])


def _constant_action_violation(period: str, x: float, hvac_action: str) -> np.ndarray:
    env = parallel_env(district="vermont3", period=period, hvac_action=hvac_action)
    env.reset()
    viol = []
    while env.agents:
        _, _, _, _, infos = env.step({a: np.array([x, 0.0], np.float32) for a in env.agents})
        viol.append([infos[a]["comfort_violation_k"] for a in env.building_agents])
    return np.array(viol)


def test_midpoint_of_the_default_action_keeps_every_house_near_the_band(data_dir):
    # February, never seen by the calibration (January only). Measured: every house within 1 K of
    # the band in every hour (mean violation 0.00 K), against a 3.1 K mean violation for the same
    # midpoint in CityLearn's power fraction.
    curve_viol = _constant_action_violation("test", 0.5, "heating_curve")
    within = (curve_viol <= 1.0).mean(axis=0)
    assert within.min() >= 0.9, within
    power_viol = _constant_action_violation("test", 0.5, "power")
    assert power_viol.mean() > 2.0 > 10 * curve_viol.mean()


def test_the_setpoint_loop_holds_every_setpoint_across_the_band(data_dir):
    # February (the gain was chosen on January). Measured on vermont3: at x = 0 / 0.5 / 1
    # (setpoints 20 / 22 / 24 degC) every house's mean indoor temperature is within 0.17 K of its
    # setpoint; at the middle no house leaves the band in any hour, at the band's edges a house
    # sits on the edge (mean violation 0.12-0.33 K, at most 1.7 K); the heating curve's ends
    # leave houses far out of band (x = 0: no heat).
    from coordbench import registry
    from coordbench.runner import simulate

    env = parallel_env(district="vermont3", period="test", hvac_action="setpoint")
    yardstick = simulate(registry.get("midpoint").make_config().build(env), env)  # x = 0.5 throughout
    for x in (0.0, 0.5, 1.0):
        env.reset()
        temps, viol = [], []
        while env.agents:
            _, _, _, _, infos = env.step({a: np.array([x, 0.0], np.float32) for a in env.agents})
            temps.append(env.core.last["indoor_temp_c"][0])
            viol.append([infos[a]["comfort_violation_k"] for a in env.building_agents])
        np.testing.assert_allclose(np.mean(temps, axis=0), 20.0 + 4.0 * x, atol=0.25)
        assert np.mean(viol) < (0.4 if x in (0.0, 1.0) else 0.01), x
        if x == 0.5:
            np.testing.assert_array_equal(yardstick["indoor_temp_c"], np.array(temps))
    assert _constant_action_violation("test", 0.0, "heating_curve").mean() > 1.0


def test_calibration_uses_the_train_period_and_hits_the_band_middle(data_dir):
    # The test env reads the train-period calibration.
    env = parallel_env(district="vermont3", period="test", hvac_action="heating_curve")
    assert np.all(env.design_load_kw > 0)
    from coordbench.envs.calibrate import design_load_path
    from coordbench.envs.district import load_district

    report = json.loads(design_load_path(load_district("vermont3")).read_text())
    np.testing.assert_allclose(report["design_load_kw"], env.design_load_kw)
    np.testing.assert_allclose(report["mean_temp_c"], 22.0, atol=0.25)
    # Held at x = 0.5 on January, the mean indoor temperature is the band's middle, house by house.
    train = parallel_env(district="vermont3", period="train", hvac_action="heating_curve")
    train.reset()
    temps = []
    while train.agents:
        train.step({a: np.array([0.5, 0.0], np.float32) for a in train.agents})
        temps.append(train.core.last["indoor_temp_c"][0])
    np.testing.assert_allclose(np.mean(temps, axis=0), 22.0, atol=0.25)


def test_a_design_load_factor_scales_one_episode_and_a_plain_reset_restores_it(data_dir):
    # Training randomisation (agents/training.py): x = 0.5 with a house's Q_d scaled by 1.6 asks
    # 1.6 times the heat, so that house runs warmer; 1/1.6 colder; 1 is the calibrated house.
    env = parallel_env(district="vermont3", period="train", hvac_action="heating_curve")

    def month(options):
        env.reset(options=options)
        temps = []
        while env.agents:
            env.step({a: np.array([0.5, 0.0], np.float32) for a in env.agents})
            temps.append(env.core.last["indoor_temp_c"][0])
        return np.array(temps)

    plain = month(None)
    scaled = month({"design_load_factor": np.array([1.6, 1.0, 1 / 1.6])})
    assert scaled[:, 0].mean() > plain[:, 0].mean() + 2 and scaled[:, 2].mean() < plain[:, 2].mean() - 2
    np.testing.assert_array_equal(scaled[:, 1], plain[:, 1])  # houses do not interact thermally
    np.testing.assert_array_equal(month(None), plain)  # the next plain reset is the calibrated district again
    with pytest.raises(ValueError, match=r"design_load_factor must be positive and finite of shape \(3,\)"):
        env.reset(options={"design_load_factor": np.array([1.0, 0.0, 1.0])})
    power = parallel_env(district="vermont3", period="train", hvac_action="power")
    with pytest.raises(ValueError, match=r"design_load_factor needs a load-curve hvac_action \['heating_curve', "
                                         r"'setpoint'\], not 'power'"):
        power.reset(options={"design_load_factor": np.ones(3)})


def test_unknown_hvac_action_is_one_line_error(data_dir):
    with pytest.raises(ValueError, match=r"hvac_action 'kw' is not one of \['heating_curve', 'power', 'setpoint'\]"):
        parallel_env(district="vermont3", period="train", hvac_action="kw")


def test_midpoint_row_is_the_constant_midpoint_probe(data_dir):
    # The `midpoint` yardstick (the learners' starting point) runs the probe above: the same
    # violations, hour by hour, batteries idle.
    from coordbench import registry
    from coordbench.metrics import violation_k
    from coordbench.runner import simulate

    env = parallel_env(district="vermont3", period="test", hvac_action="heating_curve")
    traces = simulate(registry.get("midpoint").make_config().build(env), env)
    viol = violation_k(traces["indoor_temp_c"], env.comfort_band)
    np.testing.assert_allclose(viol, _constant_action_violation("test", 0.5, "heating_curve"), atol=1e-12)
    assert np.all(traces["hvac_action"] == 0.5) and np.all(traces["battery_action"] == 0.0)
