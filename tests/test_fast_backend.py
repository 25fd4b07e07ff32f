"""The fast backend (envs/fast.py) against CityLearn stepping every hour: the same numbers, bit
for bit, under random actions, the RBC and the MPC, in both seasons and across episodes."""

import json

import numpy as np
import pytest

from coordbench.envs import parallel_env
from coordbench.envs.simulation import STEP_FIELDS
from coordbench.results import read_run
from coordbench.runner import RunConfig, run


def _episodes(backend: str, district: str, period: str, seed: int, episodes: int = 1, central: bool = False):
    env = parallel_env(district=district, period=period, hvac_action="power", backend=backend, central_agent=central)
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(episodes):
        env.reset()
        while env.agents:
            acts = {a: rng.uniform(env.action_space(a).low, env.action_space(a).high).astype(np.float32)
                    for a in env.agents}
            obs, rewards, _, _, infos = env.step(acts)
            rows.append([[infos[a][f] for f in STEP_FIELDS] + [rewards[a]] + list(obs[a])
                         for a in env.building_agents])
    return np.array(rows)


@pytest.mark.parametrize("district, period", [("vermont3", "train"), ("vermont3", "test"), ("vermont3_summer", "train"),
                                              ("california3", "train"), ("california3_summer", "test")])
def test_random_actions_give_citylearns_numbers_bit_for_bit(district, period, data_dir):
    # Every field read from the simulation, every reward and observation, every hour, 3 seeds;
    # measured on vermont25 too (benchmarks/fast_backend.py): identical over whole months.
    for seed in range(3):
        fast, ref = _episodes("fast", district, period, seed), _episodes("citylearn", district, period, seed)
        assert fast.shape == (48, 3, len(STEP_FIELDS) + 1 + 14)
        np.testing.assert_array_equal(fast, ref)
    assert np.ptp(ref[:, :, STEP_FIELDS.index("soc")]) > 0.2  # the batteries did move


@pytest.mark.parametrize("district", ["vermont3", "vermont3_summer"])
def test_the_stacked_backend_is_citylearn_up_to_float_rounding(district, data_dir):
    # Per-house LSTMs stacked (linear in the houses) instead of fast's exact block module: every
    # temperature within 1e-3 K and load within 1e-4 kWh of CityLearn's, over two episodes.
    stacked = _episodes("stacked", district, "train", seed=2, episodes=2)
    ref = _episodes("citylearn", district, "train", seed=2, episodes=2)
    t, y = STEP_FIELDS.index("indoor_temp_c"), STEP_FIELDS.index("net_load_kwh")
    np.testing.assert_allclose(stacked[..., t], ref[..., t], rtol=0, atol=1e-3)
    np.testing.assert_allclose(stacked[..., y], ref[..., y], rtol=0, atol=1e-4)
    np.testing.assert_allclose(stacked, ref, rtol=1e-4, atol=1e-4)
    assert np.ptp(ref[..., t]) > 2.0  # the houses' temperatures did move
    # One copy of a stacked vector env is the stacked single env, bit for bit.
    from coordbench.envs import vector_env

    env = parallel_env(district=district, period="test", hvac_action="power", backend="stacked")
    venv = vector_env(copies=1, district=district, period="test", hvac_action="power", backend="stacked")
    env.reset()
    venv.reset()
    rng = np.random.default_rng(0)
    while env.agents:
        a = rng.uniform(0, 1, (env.n_buildings, 2)) * [1, 2] - [0, 1]
        a[:, 0] *= np.sign(env.hvac_sign)
        _, _, _, _, infos = env.step({b: a[i] for i, b in enumerate(env.building_agents)})
        got = venv.step(a[None, :, 0], a[None, :, 1])[3]["indoor_temp_c"][0]
        np.testing.assert_array_equal(got, [infos[b]["indoor_temp_c"] for b in env.building_agents])


def test_a_second_episode_and_the_central_agent_are_identical_too(data_dir):
    fast = _episodes("fast", "vermont3", "train", seed=5, episodes=2, central=True)
    ref = _episodes("citylearn", "vermont3", "train", seed=5, episodes=2, central=True)
    np.testing.assert_array_equal(fast, ref)


@pytest.mark.parametrize("controller", ["rbc", "mpc"])
def test_rbc_and_mpc_runs_are_identical_on_both_backends(controller, tmp_path, data_dir):
    runs = {b: run(RunConfig(controller=controller, district="vermont3", backend=b), tmp_path / b)
            for b in ("fast", "citylearn")}
    for period in ("train", "test"):
        for k in ("nmbe", "cvrmse", "exceedance_pct", "discomfort_kh", "sv_med_kwh"):
            assert runs["fast"][period][k] == runs["citylearn"][period][k]
    traces = {b: read_run(tmp_path / b).traces for b in runs}
    np.testing.assert_array_equal(traces["fast"].drop(columns="period").to_numpy(),
                                  traces["citylearn"].drop(columns="period").to_numpy())
    recorded = json.loads((tmp_path / "fast" / "config.json").read_text())["run"]
    assert recorded["backend"] == "fast"


def test_an_unknown_backend_is_a_one_line_error(data_dir):
    with pytest.raises(ValueError, match=r"backend 'gpu' is not one of \['fast', 'stacked', 'citylearn'\]"):
        parallel_env(district="vermont3", backend="gpu")


def test_what_the_fast_backend_does_not_simulate_is_refused_not_approximated(data_dir):
    from coordbench.envs.fast import FastDistrict, Unsupported
    from coordbench.envs.simulation import block_lstm

    env = parallel_env(district="vermont3", backend="citylearn")
    b = env.citylearn_env.buildings[1]
    b.simulate_power_outage = True  # CityLearn would cut loads in outage hours; the arrays would not
    with pytest.raises(Unsupported, match=r"147002: outages, EV chargers, deferrable loads and charging constraints"):
        FastDistrict(env.citylearn_env, block_lstm)


@pytest.mark.parametrize("backend", ["fast", "citylearn"])
def test_the_callers_grad_mode_does_not_change_the_numbers(backend, data_dir):
    # Under torch.no_grad() (TorchRL's collectors reset and step so) PyTorch takes its inference
    # path through CityLearn's LSTMs, which rounded the first hour differently by 2e-6 K.
    import torch

    def temps():
        env = parallel_env(district="vermont3", period="train", backend=backend)
        obs, _ = env.reset()
        out = [[obs[a][0] for a in env.building_agents]]
        for k in range(12):
            obs, *_ = env.step({a: np.array([0.1 * (k % 8), 0.0], np.float32) for a in env.agents})
            out.append([obs[a][0] for a in env.building_agents])
        return np.array(out)

    with torch.no_grad():
        quiet = temps()
    np.testing.assert_array_equal(quiet, temps())
