"""The tuned-constant yardsticks (agents/constant.py) and the protocol's return in the results."""

import importlib.resources
import json
import shutil

import numpy as np
import pandas as pd
import pytest

from coordbench import registry
from coordbench.envs.parallel_env import DistrictParallelEnv
from coordbench.envs.reward import PROTOCOL_REWARD
from coordbench.metrics import RETURN_METRICS, protocol_return
from coordbench.results import read_run
from coordbench.runner import RunConfig, env_options, reward_config, run, simulate

VERMONT3 = (20.0, 24.0)


@pytest.fixture(scope="module")
def yardstick_runs(tmp_path_factory, data_dir):
    """constant_setpoint and battery_mpc_constant run on vermont3 (train: 2-3 January, test: 1-2 February)."""
    out = tmp_path_factory.mktemp("yardsticks")
    for name in ("constant_setpoint", "battery_mpc_constant"):
        run(RunConfig(controller=name, district="vermont3"), out / name, data_dir=data_dir)
    return out


def _search(folder, *parts):
    return json.loads(folder.joinpath("controller", *parts, "setpoint_search.json").read_text())


def test_the_yardsticks_are_fixed_rows_of_the_default_leaderboard():
    for name, central in (("constant_setpoint", False), ("battery_mpc_constant", True)):
        spec = registry.get(name)
        assert spec.in_leaderboard and not spec.learns and spec.base is None and spec.central_agent is central
        assert env_options(spec.make_config())["hvac_action"] == "setpoint"
    assert registry.get("constant_setpoint").make_config().grid_step_k == 0.25


def test_the_search_holds_the_best_recorded_return_each_the_protocol_return_of_a_simulated_trace(
        yardstick_runs, data_dir):
    folder = yardstick_runs / "constant_setpoint"
    search = _search(folder)
    grid = search["grid"]
    assert [g["setpoint_c"] for g in grid] == list(np.arange(20.0, 24.001, 0.25))  # the band, 0.25 K steps
    returns = [g["return"] for g in grid]
    assert search["setpoint_c"] == grid[int(np.argmax(returns))]["setpoint_c"] and search["chosen_by"] == "search"
    assert search["period"] == "train" and search["x"] == pytest.approx((search["setpoint_c"] - 20.0) / 4.0)
    for g in grid:
        assert g["return"] == pytest.approx(g["return_tracking"] + g["return_comfort"], abs=1e-12)
    # the run records the search in its train metrics too
    metrics = read_run(folder).metrics
    assert metrics["train"]["controller"]["setpoint_search"] == grid
    assert metrics["test"]["controller"]["setpoint_c"] == search["setpoint_c"]
    # Each recorded return is the protocol's return of a single-env simulation of every house at that
    # setpoint (the search's copies share one stacked LSTM: equal up to float rounding).
    env = DistrictParallelEnv(district="vermont3", period="train", hvac_action="setpoint", data_dir=data_dir)
    for g in (grid[0], next(g for g in grid if g["setpoint_c"] == search["setpoint_c"]), grid[-1]):
        x = (g["setpoint_c"] - 20.0) / 4.0
        traces = simulate(registry.get("midpoint").make_config({"x": x}).build(env), env)
        again = protocol_return(district_load=traces["net_load_kwh"].sum(axis=1), reference=env.reference_kwh,
                                temp_c=traces["indoor_temp_c"], band=VERMONT3, reward=PROTOCOL_REWARD)
        assert {k: g[k] for k in RETURN_METRICS} == pytest.approx(again, rel=1e-5, abs=1e-5), g["setpoint_c"]
        if g["setpoint_c"] == search["setpoint_c"]:  # the run itself held it, on the single env
            assert {k: metrics["train"][k] for k in RETURN_METRICS} == pytest.approx(again, rel=1e-12)
            held = read_run(folder).traces.query("period == 'train'")["hvac_action"].to_numpy()
            np.testing.assert_allclose(held, x, rtol=1e-6)
    # the hybrid's yardstick holds the same setpoint beside its battery MPC
    other = yardstick_runs / "battery_mpc_constant"
    assert _search(other, "building") == search
    assert read_run(other).metrics["train"]["controller"]["building"]["setpoint_c"] == search["setpoint_c"]


def test_the_setpoint_is_chosen_on_the_training_period_only(yardstick_runs, tmp_path, data_dir):
    # vermont3 with another test period (1 February only instead of 1-2 February: other hours,
    # another r_k) ending at the same hour, so the heat pumps, sized over the span of both
    # periods, are the same machines: only the test period's data differ.
    district = tmp_path / "vermont3_other_test.yaml"
    text = (importlib.resources.files("coordbench.envs") / "districts" / "vermont3.yaml").read_text()
    district.write_text(text.replace("name: vermont3", "name: vermont3_other_test")
                        .replace('test: {start: "02-01", days: 2}', 'test: {start: "02-02", days: 1}'))
    assert "vermont3_other_test" in district.read_text() and '"02-02", days: 1' in district.read_text()
    out = tmp_path / "run"
    run(RunConfig(controller="constant_setpoint", district=str(district)), out, data_dir=data_dir)
    first, second = read_run(yardstick_runs / "constant_setpoint"), read_run(out)
    assert second.metrics["test"]["steps"] == 24 and first.metrics["test"]["steps"] == 48
    assert second.metrics["test"]["return"] != first.metrics["test"]["return"]
    assert _search(out) == _search(yardstick_runs / "constant_setpoint")  # every grid return, the choice
    # and the search refuses any other period
    from coordbench.agents.constant import search_setpoint

    with pytest.raises(ValueError, match="train period only"):
        search_setpoint(DistrictParallelEnv(district="vermont3", period="test", data_dir=data_dir))


def test_a_fixed_setpoint_skips_the_search_and_one_outside_the_band_is_refused(tmp_path, data_dir):
    out = tmp_path / "cs21"
    metrics = run(RunConfig(controller="constant_setpoint", district="vermont3", options={"setpoint_c": 21.0}), out,
                  data_dir=data_dir)
    assert _search(out) == {"setpoint_c": 21.0, "chosen_by": "option", "x": 0.25}
    assert "setpoint_search" not in metrics["train"]["controller"]
    with pytest.raises(ValueError, match="outside the comfort band"):
        run(RunConfig(controller="constant_setpoint", district="vermont3", options={"setpoint_c": 24.5}),
            tmp_path / "cs245", data_dir=data_dir)
    with pytest.raises(ValueError, match="grid_step_k"):
        registry.get("constant_setpoint").make_config({"grid_step_k": 0.0})


def test_a_runs_recorded_return_is_the_sum_of_the_rewards_the_env_gave(finished_leaderboard, data_dir):
    # The invariant: metrics.json's return of each period is the sum over its hours of the shared
    # reward the env hands every building agent (the RBC acts in power fractions, shared credit).
    folder = finished_leaderboard / "runs" / "rbc" / "seed_0"
    recorded = read_run(folder)
    cfg = registry.get("rbc").make_config()
    opts = env_options(cfg)
    assert reward_config(opts) == PROTOCOL_REWARD
    for period in ("train", "test"):
        env = DistrictParallelEnv(district="vermont3", period=period, hvac_action=opts["hvac_action"],
                                  reward=reward_config(opts), data_dir=data_dir)
        controller = cfg.build(env)
        obs, infos = env.reset()
        controller.reset(env)
        total = tracking = comfort = 0.0
        while env.agents:
            obs, rewards, _, _, infos = env.step(controller.act(obs, infos))
            assert len(set(rewards.values())) == 1  # the shared reward: the same for every agent
            total += rewards["building_0"]
            tracking += infos["building_0"]["reward_tracking"]
            comfort += infos["building_0"]["reward_comfort"]
        m = recorded.metrics[period]
        assert m["return"] == pytest.approx(total, rel=1e-6)  # the env sums its district load in float32
        assert m["return_tracking"] == pytest.approx(tracking, rel=1e-6)
        assert m["return_comfort"] == pytest.approx(comfort, rel=1e-9)
        assert m["return"] < 0


def test_an_older_run_gets_its_return_from_its_traces_or_none(yardstick_runs, tmp_path):
    from coordbench.leaderboard import build_table, to_json, to_markdown

    out = tmp_path / "lb"
    for seed in (0, 1):
        shutil.copytree(yardstick_runs / "constant_setpoint", out / "runs" / "constant_setpoint" / f"seed_{seed}")
        folder = out / "runs" / "constant_setpoint" / f"seed_{seed}"
        config = json.loads((folder / "config.json").read_text())
        config["run"]["seed"] = seed
        (folder / "config.json").write_text(json.dumps(config))
    recorded = read_run(out / "runs" / "constant_setpoint" / "seed_0").metrics
    for seed in (0, 1):  # written before runs recorded the return
        path = out / "runs" / "constant_setpoint" / f"seed_{seed}" / "metrics.json"
        metrics = json.loads(path.read_text())
        for period in ("train", "test"):
            for key in RETURN_METRICS:
                del metrics[period][key]
        path.write_text(json.dumps(metrics))
    old = read_run(out / "runs" / "constant_setpoint" / "seed_0")
    assert old.problem is None
    for period in ("train", "test"):  # from traces.csv (6 significant digits)
        assert old.period_return(period) == pytest.approx({k: recorded[period][k] for k in RETURN_METRICS}, rel=1e-4,
                                                         abs=1e-4)
    table = build_table(out, "vermont3").iloc[0]
    assert table.seeds == 2 and table.train_return_mean == pytest.approx(recorded["train"]["return"], rel=1e-4)
    # one seed without its traces: no number for the row, never a mean of the other seed alone
    (out / "runs" / "constant_setpoint" / "seed_1" / "traces.csv").unlink()
    assert read_run(out / "runs" / "constant_setpoint" / "seed_1").period_return("train") is None
    table = build_table(out, "vermont3")
    row = table.iloc[0]
    assert row.seeds == 2 and pd.isna(row.train_return_mean) and pd.isna(row.test_return_comfort_std)
    assert row.test_nmbe_mean == pytest.approx(recorded["test"]["nmbe"], rel=1e-12)
    md = to_markdown(table, "vermont3")
    assert "| Return train | Return test |" in md and md.splitlines()[-1].count("| n/a ") == 2
    saved = json.loads(to_json(table, "vermont3"))
    assert saved["rows"][0]["train_return"] == {"mean": None, "std": None, "ci95": None}
    assert saved["columns"]["test_return_tracking"] == "Return tracking test"
    # a recorded return that is not a number makes the run a failed run
    path = out / "runs" / "constant_setpoint" / "seed_0" / "metrics.json"
    metrics = json.loads(path.read_text())
    metrics["test"]["return"] = "nan"
    path.write_text(json.dumps(metrics))
    assert "test.return is 'nan', not a finite number" in read_run(path.parent).problem
