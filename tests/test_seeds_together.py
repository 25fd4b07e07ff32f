"""Seeds of a learner trained together (runner.run_seeds, `--seeds-together`): each seed's run
folder is the one a training alone writes, records that it was trained with the others, and
every seed learns."""

import json

import numpy as np
import pytest

from coordbench import budgets, registry
from coordbench.agents.rollout import local_obs, random_policy, run_episode
from coordbench.envs import parallel_env
from coordbench.results import read_run
from coordbench.runner import RunConfig, run, run_seeds


@pytest.fixture
def tiny(tiny_budget):
    tiny_budget(3)


def _same_run(a, b):
    ra, rb = read_run(a), read_run(b)
    for period in ("train", "test"):
        assert ra.metrics[period] == rb.metrics[period], period
    assert ra.traces.equals(rb.traces)
    strip = lambda c: {k: v for k, v in c.items() if k not in ("wall_time_s", "training")}  # noqa: E731
    assert strip(ra.config) == strip(rb.config)
    return ra, rb


def test_one_seed_through_run_seeds_is_the_run_alone(tmp_path, tiny, data_dir):
    cfg = RunConfig(controller="isac", district="vermont3", budget="tiny", seed=2)
    run(cfg, tmp_path / "alone")
    run_seeds([cfg], [tmp_path / "together"])
    alone, together = _same_run(tmp_path / "alone", tmp_path / "together")
    assert alone.config["training"] == together.config["training"] == {"trained_with_seeds": [2]}
    for rel in ("controller/training.json", "training/training.csv"):
        assert (tmp_path / "alone" / rel).read_text() == (tmp_path / "together" / rel).read_text()


def test_seeds_trained_together_write_the_runs_trained_alone(tmp_path, tiny, data_dir):
    """Two seeds of the hybrid (I-SAC beside each copy's battery MPC) trained together: each run
    folder has the numbers of that seed trained alone, up to float rounding in the stacked
    matmuls (amplified by training: at the reward weights of 1/12 and 1 one metric differed by
    1.1e-4 relative, hence 1e-3), and says it was trained with the other seed."""
    cfgs = [RunConfig(controller="hybrid", district="vermont3", budget="tiny", seed=s) for s in (0, 1)]
    outs = [tmp_path / "together" / f"seed_{s}" for s in (0, 1)]
    run_seeds(cfgs, outs)
    for cfg, out in zip(cfgs, outs):
        run(cfg, tmp_path / "alone" / f"seed_{cfg.seed}")
        alone, together = read_run(tmp_path / "alone" / f"seed_{cfg.seed}"), read_run(out)
        assert together.config["training"] == {"trained_with_seeds": [0, 1]}
        for period in ("train", "test"):
            for key in ("nmbe", "cvrmse", "exceedance_pct", "discomfort_kh"):
                assert together.metrics[period][key] == pytest.approx(alone.metrics[period][key], rel=1e-3, abs=1e-6)
        hist = [json.loads((p / "controller" / "building" / "training.json").read_text())
                for p in (tmp_path / "alone" / f"seed_{cfg.seed}", out)]
        assert [h["return"] for h in hist[1]] == pytest.approx([h["return"] for h in hist[0]], rel=1e-3)
        assert (out / "training" / "training.csv").is_file()
    a, b = (read_run(o).metrics["test"]["cvrmse"] for o in outs)
    assert a != b  # two seeds, two trainings (both keep vermont3 in band: their discomfort is 0 K.h)
    assert not list((tmp_path / "together").glob(".*"))  # no checkpoint or live record left behind


def test_every_seed_of_a_batched_run_beats_a_random_policy(data_dir):
    """The learning check of tests/test_learners.py, for each of 2 seeds trained together."""
    envs = [parallel_env(district="vermont3", period="train") for _ in range(2)]
    learner = registry.get("isac").make_config().build_seeds(envs)
    learner.fit_seeds(envs, budgets.get_budget("smoke"), [0, 1])
    env = envs[0]
    rand = [run_episode(env, random_policy(env, s)) for s in range(3)]
    for i in range(2):
        mine = run_episode(env, learner.seed_view(i, env).actions)
        assert mine > max(rand), f"seed {i}: trained {mine:.1f} vs random {rand}"
    obs = local_obs(env, env.reset()[0])
    assert not np.allclose(learner.seed_actions(0, obs), learner.seed_actions(1, obs))  # three policies, not one


def test_seeds_together_refuses_a_learner_without_the_flag_and_mixed_configs(tmp_path, data_dir):
    with pytest.raises(ValueError, match="cannot train seeds together"):
        run_seeds([RunConfig(controller="mappo", district="vermont3", seed=s) for s in (0, 1)],
                  [tmp_path / "a", tmp_path / "b"])
    with pytest.raises(ValueError, match="share every run option but the seed"):
        run_seeds([RunConfig(controller="isac", district="vermont3", seed=0),
                   RunConfig(controller="isac", district="vermont3", seed=1, budget="smoke")],
                  [tmp_path / "a", tmp_path / "b"])


def test_leaderboard_groups_the_unfinished_seeds_of_each_learner_that_can():
    from coordbench.leaderboard import _group_seeds

    jobs = [(RunConfig(controller=c, seed=s), f"{c}/{s}") for c, s in
            (("rbc", 0), ("isac", 0), ("mappo", 0), ("isac", 2), ("mappo", 1), ("hybrid", 1))]
    grouped = _group_seeds(jobs)
    assert [(j[0].controller, j[0].seed) if isinstance(j[0], RunConfig) else [(c.controller, c.seed) for c in j[0]]
            for j in grouped] == [("rbc", 0), [("isac", 0), ("isac", 2)], ("mappo", 0), ("mappo", 1), ("hybrid", 1)]
    assert grouped[1][1] == ["isac/0", "isac/2"]


def test_a_run_records_the_code_it_started_with(tmp_path, tiny, monkeypatch, data_dir):
    """A process keeps the modules it imported: a checkout changed under a running training must
    not relabel its numbers. Both runners record the version at the (training's) start, and the
    later one beside it."""
    from coordbench import runner

    versions = iter(["a" * 40])
    monkeypatch.setattr(runner, "code_version", lambda: next(versions, "b" * 40))
    cfg = RunConfig(controller="isac", district="vermont3", budget="tiny", seed=0)
    run_seeds([cfg], [tmp_path / "together"])
    versions = iter(["a" * 40])
    run(cfg, tmp_path / "alone")
    for out in ("together", "alone"):
        config = read_run(tmp_path / out).config
        assert (config["code_version"], config["code_version_at_write"]) == ("a" * 40, "b" * 40), out
