"""Invariants of the simulation, checked against the CityLearn package itself (on the
`citylearn` backend, whose objects hold every hour; the fast backend gives the same numbers,
tests/test_fast_backend.py)."""

import numpy as np
import pytest

from coordbench.envs import OBS_INDEX, load_district, parallel_env
from coordbench.envs.observations import state_names
from coordbench.envs.simulation import STEP_FIELDS, make_citylearn_env

T = OBS_INDEX["indoor_temp_c"]

# Bit for bit on the Intel machines where the shortcuts were measured; on an AMD EPYC (AVX2) torch's
# CPU kernels round the one block-diagonal LSTM call and CityLearn's per-house calls differently
# in the last bits (2026-12-16: at most 3.3e-4 over a random vermont25 month, relative 1.7e-5).
# Held to float rounding, far inside the fast backend's parity bound (1e-3 K).
ROUNDING = {"rtol": 1e-4, "atol": 1e-3}


def _random_episode(env, seed=0, battery=True):
    rng = np.random.default_rng(seed)
    obs, infos = env.reset()
    log = []
    while env.agents:
        acts = {a: np.array([rng.random(), rng.uniform(-1, 1) if battery else 0.0], np.float32) for a in env.agents}
        t = env.time_step
        obs, rew, term, trunc, infos = env.step(acts)
        log.append((t, acts, obs, infos, env.state()))
    return log


def test_district_load_is_sum_of_building_loads(env3):
    log = _random_episode(env3)
    n = env3.n_buildings
    names = state_names(n)  # the state's layout, as the critics' normaliser reads it
    assert len(names) == log[0][4].size and names[-1] == "district_load_kwh"
    houses = [i for i, name in enumerate(names) if name == "net_load_kwh"]
    for t, _, _, infos, state in log:
        total = sum(infos[a]["net_load_kwh"] for a in env3.building_agents)
        assert state[-1] == pytest.approx(total, rel=1e-5)
        assert total == pytest.approx(env3.citylearn_env.net_electricity_consumption[t], rel=1e-5)
        assert state[2:5 * n:5].sum() == pytest.approx(total, rel=1e-5)
        assert state[houses].sum() == pytest.approx(total, rel=1e-5)


def test_soc_stays_in_bounds_and_battery_moves(env3):
    log = _random_episode(env3, seed=3)
    soc = np.array([[inf[a]["soc"] for a in env3.building_agents] for *_, inf, _ in log])
    assert soc.min() >= 0.0 and soc.max() <= 1.0
    assert soc.max() > 0.05  # random charging does fill the batteries


def test_idle_battery_loads_equal_citylearn_own(env3):
    """With the battery idle, our loads are CityLearn's for the same heat-pump actions."""
    log = _random_episode(env3, seed=5, battery=False)
    raw, win = make_citylearn_env(env3.district, "train")
    raw.reset()
    ideal = [env3.core.stepper.ideal_load_hvac(t) for t in range(win.pre_roll)]
    actions = [h for h in ideal] + [np.array([acts[a][0] for a in env3.building_agents]) for _, acts, *_ in log]
    for hvac in actions:
        raw.step([[0.0, float(h)] if names[0] == "electrical_storage" else [float(h), 0.0]
                  for h, names in zip(hvac, raw.action_names)])
    for (t, _, _, infos, _) in log:
        for i, a in enumerate(env3.building_agents):
            assert infos[a]["net_load_kwh"] == pytest.approx(raw.buildings[i].net_electricity_consumption[t], rel=1e-6)
            assert infos[a]["battery_kwh"] == 0.0


def test_pv_is_generated_by_day_and_zero_by_night(data_dir):
    env = parallel_env(district="vermont3", period="test")
    env.reset()
    pv_noon, pv_night = [], []
    hours = env.citylearn_env.buildings[0].energy_simulation.hour
    while env.agents:
        t = env.time_step
        _, _, _, _, infos = env.step({a: np.array([0.3, 0.0], np.float32) for a in env.agents})
        pv = np.array([infos[a]["pv_kwh"] for a in env.building_agents])
        if hours[t] in (12, 13):
            pv_noon.append(pv)
        if hours[t] in (1, 2, 3, 4, 22, 23, 24):
            pv_night.append(pv)
    assert np.all(np.array(pv_night) == 0.0)
    pv_noon = np.array(pv_noon)
    assert np.all(pv_noon.mean(axis=0) > 0.1)
    # PV scales with the district's nominal sizes (8.05, 4.84, 3.45 kW)
    sizes = np.array([b.pv_kw for b in env.district.buildings])
    np.testing.assert_allclose(pv_noon / sizes, np.broadcast_to(pv_noon[:, :1] / sizes[0], pv_noon.shape), rtol=1e-4)


def test_heat_pump_is_sized_once_for_both_periods(data_dir):
    train = parallel_env(district="vermont3", period="train")
    test = parallel_env(district="vermont3", period="test")
    np.testing.assert_array_equal(train.hvac_nominal_kw, test.hvac_nominal_kw)
    assert np.all(train.hvac_nominal_kw > 1.0)
    # CityLearn's per-window autosizing would have given different machines: the point of sizing once.
    from coordbench.envs.dataset import resolve_dataset
    from coordbench.envs.simulation import _schema, window
    from citylearn.citylearn import CityLearnEnv

    d = load_district("vermont3")
    folder, raw = resolve_dataset(d)
    w = window(d, "test")
    per_period = CityLearnEnv(_schema(d, folder, raw, w.start, w.end, hvac_sizes=None))
    assert any(abs(b.heating_device.nominal_power - s) > 1e-6
               for b, s in zip(per_period.buildings, train.hvac_nominal_kw))


def test_observed_temperature_is_the_one_the_previous_action_produced(env3):
    obs, _ = env3.reset()
    buildings = env3.citylearn_env.buildings
    diffs = []
    for k in range(12):
        t = env3.citylearn_env.time_step
        obs, *_ = env3.step({a: np.array([1.0 if k % 2 else 0.0, 0.0], np.float32) for a in env3.agents})
        for i, a in enumerate(env3.building_agents):
            sim = buildings[i].energy_simulation
            assert obs[a][T] == pytest.approx(sim.indoor_dry_bulb_temperature[t], abs=1e-5)
            diffs.append(sim.indoor_dry_bulb_temperature[t] - sim.indoor_dry_bulb_temperature_without_control[t])
    assert np.max(np.abs(diffs)) > 0.5  # the LSTM's temperature, not the dataset's


def test_hvac_action_moves_the_next_observed_temperature(data_dir):
    temps = []
    for hvac in (0.0, 1.0):
        env = parallel_env(district="vermont3", period="train")
        env.reset()
        obs, *_ = env.step({a: np.array([hvac, 0.0], np.float32) for a in env.agents})
        temps.append(np.array([obs[a][T] for a in env.building_agents]))
    assert np.all(temps[1] > temps[0] + 0.1)


def test_lstm_ignores_actions_for_its_lookback_so_the_pre_roll_covers_it(data_dir):
    raw, win = make_citylearn_env(load_district("vermont3"), "train")
    lookback = raw.buildings[0].dynamics.lookback
    assert win.pre_roll > lookback
    runs = []
    for hvac in (0.0, 1.0):
        raw.reset()
        for _ in range(lookback + 2):
            raw.step([[0.0, hvac] for _ in raw.buildings])
        runs.append(np.array(raw.buildings[0].energy_simulation.indoor_dry_bulb_temperature[:lookback + 2]))
    # Measured on citylearn 3.0.2: the actions at steps 0..lookback (14 of them) are ignored
    # (ideal load), the one at step lookback + 1 is the first that moves the temperature.
    np.testing.assert_array_equal(runs[0][:lookback + 1], runs[1][:lookback + 1])
    assert runs[1][lookback + 1] > runs[0][lookback + 1] + 1.0


def test_episode_applies_exactly_the_period_hours(env3):
    log = _random_episode(env3)
    assert len(log) == env3.window.steps == 48
    assert env3.citylearn_env.terminated


def test_baseline_serves_the_dataset_heating_demand_with_idle_batteries(data_dir):
    env = parallel_env(district="vermont3", period="train")
    start, k = env.window.pre_roll, env.window.steps
    tr = env.baseline.traces
    assert np.all(tr["battery_kwh"] == 0.0) and np.all(tr["soc"] == 0.0)
    for i, b in enumerate(env.citylearn_env.buildings):
        demand = b.energy_simulation.heating_demand_without_control[start:start + k]
        cop = b.heating_device.get_cop(env.core.t_out_c[start:start + k], heating=True)
        np.testing.assert_allclose(tr["hvac_kwh"][:, i], demand / cop, rtol=1e-4, atol=1e-4)
    # ResStock's thermostat (17-18 C setpoints) leaves the 20-24 C band for much of the time
    from coordbench.metrics import exceedance_pct

    assert exceedance_pct(tr["indoor_temp_c"], env.comfort_band).mean() > 20.0
    assert env.reference_kwh == pytest.approx(np.full(k, env.baseline.district_load_kwh.mean()))


@pytest.mark.parametrize("period", ["train", "test"])
def test_baseline_is_citylearns_own_baseline_agent_bit_for_bit(period, data_dir):
    # The cached baseline steps without CityLearn's reward and observations; CityLearn's own loop
    # (BaselineAgent through env.step) must give the same series.
    from citylearn.agents.base import BaselineAgent

    from coordbench.envs.simulation import read_step
    from coordbench.envs.uncontrolled import _simulate

    d = load_district("vermont3")
    ours = _simulate(d, period, data_dir)
    env, win = make_citylearn_env(d, period, data_dir, shortcuts=False)
    agent = BaselineAgent(env)
    obs, _ = env.reset()
    rows = []
    while not env.terminated:
        t = env.time_step
        obs, *_ = env.step(agent.predict(obs))
        if t >= win.pre_roll:
            rows.append(read_step(env.buildings, t))
    for f in STEP_FIELDS:
        np.testing.assert_allclose(ours[f], np.stack([r[f] for r in rows]), err_msg=f, **ROUNDING)
    assert np.abs(ours["hvac_kwh"]).max() > 0.1 and len(rows) == win.steps


def _random_month_traces(shortcuts: bool, district: str):
    import torch

    env = parallel_env(district=district, period="train", hvac_action="power", citylearn_shortcuts=shortcuts,
                       backend="citylearn")
    rng = np.random.default_rng(11)
    torch.manual_seed(3)
    env.reset()
    rows = []
    while env.agents:
        acts = {a: rng.uniform(env.action_space(a).low, env.action_space(a).high).astype(np.float32) for a in env.agents}
        _, rewards, _, _, infos = env.step(acts)
        rows.append([[infos[a][f] for f in STEP_FIELDS] + [rewards[a]] for a in env.building_agents])
    return np.array(rows), torch.get_rng_state()


@pytest.mark.parametrize("district, shape", [("vermont25", (720, 25)), ("vermont3_summer", (48, 3))])
def test_citylearn_shortcuts_change_nothing(district, shape, data_dir):
    # Own-observation LSTM inputs, one block-diagonal LSTM call for all houses, idle thermal
    # stores not stepped, no action-feedback record, CityLearn's step without its reward and
    # final observations (envs/simulation.py): bit for bit the same month (and the same two
    # days in a cooling season), and the same torch RNG stream after it, so a learner trains the
    # same either way.
    (plain, plain_rng), (fast, fast_rng) = _random_month_traces(False, district), _random_month_traces(True, district)
    assert plain.shape == shape + (len(STEP_FIELDS) + 1,)
    np.testing.assert_allclose(fast, plain, **ROUNDING)
    assert np.array_equal(fast_rng.numpy(), plain_rng.numpy())
    assert np.ptp(plain[:, :, STEP_FIELDS.index("indoor_temp_c")]) > 5.0  # the LSTMs did move the houses
