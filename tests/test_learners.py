"""Every registered controller on vermont3; the learners' smoke training (a real learning check),
checkpoint round trip, repeatability; per-group assignment."""

import numpy as np
import pytest
import torch

from coordbench import registry
from coordbench.agents.rollout import local_obs, random_policy, run_episode
from coordbench.agents.training import randomised_load_options, randomised_reference_options
from coordbench.budgets import Budget, get_budget
from coordbench.envs import OBS_INDEX, parallel_env
from coordbench.runner import env_options, reward_config, simulate

ALL = sorted(n for n, s in registry.controllers().items() if not s.passive)
LEARNERS = sorted(n for n, s in registry.controllers().items() if s.learns and s.in_leaderboard)


def _env(name, period="train", district="vermont3"):
    spec = registry.get(name)
    opts = env_options(spec.make_config())
    return parallel_env(district=district, period=period, central_agent=spec.central_agent,
                        hvac_action=opts["hvac_action"], reward=reward_config(opts))


@pytest.mark.parametrize("district", ["vermont3", "vermont3_summer"])
@pytest.mark.parametrize("name", ALL)
def test_every_registered_controller_runs_an_episode(name, district, data_dir):
    # In either season: a heating district's hvac actions are in [0, 1], a cooling one's in [-1, 0],
    # and no controller asks for an action outside its box.
    spec = registry.get(name)
    env = _env(name, district=district)
    ctrl = spec.make_config().build(env)
    if hasattr(ctrl, "fit") and not spec.learns:
        ctrl.fit(env)  # model identification (the MPC); learners are trained in the smoke tests
    traces = simulate(ctrl, env)
    assert traces["net_load_kwh"].shape == (48, 3) and np.isfinite(traces["net_load_kwh"]).all()
    low, high = (0, 1) if district == "vermont3" else (-1, 0)
    assert np.all((traces["hvac_action"] >= low) & (traces["hvac_action"] <= high))
    assert traces["clipped_actions"] == 0 and np.abs(traces["hvac_action"]).max() > 0.01
    assert np.all((traces["battery_action"] >= -1) & (traces["battery_action"] <= 1))
    assert np.all(np.abs(traces["battery_kwh"]) <= env.battery_nominal_kw + 1e-6)


def _parts(ctrl):
    """(central partner, building learner): the hybrid's battery MPC beside its I-SAC, or (None, ctrl)."""
    return (ctrl.central, ctrl.building) if hasattr(ctrl, "central") else (None, ctrl)


@pytest.fixture(scope="module")
def trained(data_dir):
    """`trained(name)`: that learner after smoke training on vermont3, seed 0 (trained on first
    use, about 20 s each on 2 cores); the tests of one learner share a pytest-xdist worker."""
    done = {}

    def get(name):
        if name not in done:
            env = _env(name)
            ctrl = registry.get(name).make_config().build(env)
            ctrl.fit(env, budget=get_budget("smoke"), seed=0)
            done[name] = (env, ctrl)
        return done[name]
    return get


# Each learner's tests on one xdist worker, so it is trained once and the learners in parallel.
# isac_shared and mappo_shared too: their updates and acting differ from the per-house networks'.
TRAINED = [pytest.param(n, marks=pytest.mark.xdist_group(f"trained_{n}"))
           for n in [*LEARNERS, "isac_shared", "mappo_shared"]]


@pytest.mark.parametrize("name", TRAINED)
def test_smoke_trained_learner_beats_a_random_policy(name, trained):
    env, ctrl = trained(name)
    central, learner = _parts(ctrl)
    learner.reset(env)
    mine = run_episode(env, learner.actions, partner=central)
    rand = [run_episode(env, random_policy(env, s), partner=central) for s in range(3)]
    # The shared return on vermont3's training window: the frozen policy against uniform random actions.
    assert mine > max(rand), f"{name}: trained {mine:.1f} vs random {rand}"
    assert learner.history and len(learner.history) >= 2
    # Half the comfort band is the indoor temperature's smallest scale (agents/networks.py scale_floor).
    assert (learner.input_normalizer()[1][:, OBS_INDEX["indoor_temp_c"]] >= 2.0).all()


@pytest.mark.parametrize("name", TRAINED)
def test_training_record_splits_the_return_and_scores_the_frozen_policy(name, trained):
    env, ctrl = trained(name)
    history = _parts(ctrl)[1].history
    assert len(history) == 20  # the smoke budget: 20 vermont3 episodes
    for rec in history:
        assert rec["return"] == pytest.approx(rec["return_tracking"] + rec["return_comfort"], rel=1e-9, abs=1e-9)
        assert rec["return_tracking"] <= 0 and rec["return_comfort"] <= 0
    scored = [rec["episode"] for rec in history if "jan_exceedance_pct" in rec]
    every = _parts(ctrl)[1].eval_every
    assert every in (5, 10) and scored == list(range(every - 1, 20, every))  # every eval_every episodes
    last = history[-1]
    assert 0 <= last["jan_exceedance_pct"] <= 100 and last["jan_discomfort_kh"] >= 0
    # The score is the frozen policy's: the same episode run again gives the same return (with
    # keep_best the frozen policy is the kept one, scored after `kept_episode`).
    central, learner = _parts(ctrl)
    learner.reset(env)
    kept = history[last.get("kept_episode", last["episode"])]
    assert run_episode(env, learner.actions, partner=central) == pytest.approx(kept["jan_return"], rel=1e-9)
    # Under the SPEC's shared reward the learner's return is the protocol's; under per-house credit not.
    cfg = learner.cfg
    if cfg.tracking_credit == "shared" and cfg.comfort_credit == "shared":
        assert last["jan_protocol_return"] == pytest.approx(last["jan_return"], rel=1e-6)
    else:
        assert abs(last["jan_protocol_return"] - last["jan_return"]) > 1e-3 * abs(last["jan_return"])


@pytest.mark.parametrize("name", TRAINED)
def test_checkpoint_round_trip_gives_identical_actions(name, trained, tmp_path):
    env, ctrl = trained(name)
    ctrl.save(tmp_path / "ckpt")
    fresh = registry.get(name).make_config().build(env)
    fresh.load(tmp_path / "ckpt")
    central, learner = _parts(ctrl)
    fresh_learner = _parts(fresh)[1]
    obs = []
    run_episode(env, random_policy(env, 7), partner=central, on_step=lambda t: obs.append(t.obs))
    batch = torch.stack(obs)
    learner.reset(env)
    fresh_learner.reset(env)
    np.testing.assert_array_equal(learner.actions(batch), fresh_learner.actions(batch))
    # and the untrained network differs, so the check has teeth
    other = registry.get(name).make_config().build(env)
    other_learner = _parts(other)[1]
    other_learner.reset(env)
    assert not np.allclose(other_learner.actions(batch), learner.actions(batch))


@pytest.mark.parametrize("name", ["isac", "mappo"])
def test_same_seed_same_policy(name, data_dir):
    env = _env(name)
    budget = Budget(name="tiny", train_steps=96, description="")
    acts = []
    for _ in range(2):
        torch.manual_seed(123)  # network initialisation is the caller's seed (the runner seeds everything)
        ctrl = registry.get(name).make_config().build(env)
        ctrl.fit(env, budget=budget, seed=5)
        ctrl.reset(env)
        obs, _ = env.reset()
        acts.append(ctrl.actions(local_obs(env, obs)))
    np.testing.assert_array_equal(acts[0], acts[1])


def test_grouped_rbc_thermostat_with_battery_mpc_equals_battery_mpc(data_dir):
    env = _env("battery_mpc", "test")
    alone = simulate(registry.get("battery_mpc").make_config().build(env), env)
    grouped = simulate(registry.get("grouped").make_config({"building": "rbc", "central": "battery_mpc"}).build(env), env)
    for key in ("hvac_action", "battery_action", "net_load_kwh"):
        np.testing.assert_allclose(grouped[key], alone[key], atol=1e-6)


def test_grouped_refuses_a_controller_that_cannot_drive_the_group(data_dir):
    env = _env("grouped")
    with pytest.raises(ValueError, match="cannot drive the 'central' group"):
        registry.get("grouped").make_config({"central": "mpc"}).build(env)


@pytest.mark.parametrize("name", LEARNERS)
def test_interrupted_training_resumes_to_the_same_run(name, tmp_path, monkeypatch, data_dir, tiny_budget):
    """Ctrl-C in the middle of training keeps the training state; the rerun resumes from it and
    ends with exactly the run an uninterrupted training gives."""
    from coordbench import checkpoints
    from coordbench.results import read_run
    from coordbench.runner import RunConfig, run

    tiny_budget(5)
    monkeypatch.setattr(checkpoints, "EVERY_S", 0.0)  # save at every episode end
    cfg = RunConfig(controller=name, district="vermont3", budget="tiny")
    monkeypatch.setenv("COORDBENCH_LOGGER", "csv")  # `--logger csv`: TorchRL's csv logger beside training.csv
    run(cfg, tmp_path / "whole")
    monkeypatch.delenv("COORDBENCH_LOGGER")  # the default: training.csv only

    saves, loads = [], []
    original_save, original_load = checkpoints.TrainingCheckpoint.save, checkpoints.TrainingCheckpoint.load

    def save_then_interrupt(self, state):
        original_save(self, state)
        saves.append(state["episode"])
        if len(saves) == 2:
            raise KeyboardInterrupt

    def spy_load(self):
        state = original_load(self)
        loads.append(None if state is None else state["episode"])
        return state

    monkeypatch.setattr(checkpoints.TrainingCheckpoint, "save", save_then_interrupt)
    monkeypatch.setattr(checkpoints.TrainingCheckpoint, "load", spy_load)
    out = tmp_path / "interrupted" / name / "seed_0"  # the leaderboard's layout: the parents do not exist yet
    with pytest.raises(KeyboardInterrupt):
        run(cfg, out)
    assert not out.exists() and checkpoints.checkpoint_path(out).is_file()
    monkeypatch.setattr(checkpoints.TrainingCheckpoint, "save", original_save)
    run(cfg, out)
    assert loads == [None, saves[-1]]  # the rerun started from the second save, not from scratch
    assert not checkpoints.checkpoint_path(out).exists()
    whole, resumed = read_run(tmp_path / "whole"), read_run(out)
    wall = resumed.config["wall_time_s"]  # the training time of both attempts, not of the last one only
    assert 0 < wall["fit_resumed_s"] < wall["fit_s"] and "fit_resumed_s" not in whole.config["wall_time_s"]
    for period in ("train", "test"):
        strip = lambda m: {k: v for k, v in m.items() if k != "controller"}  # noqa: E731 (solve times vary)
        assert strip(resumed.metrics[period]) == strip(whole.metrics[period])
    history = sorted((tmp_path / "whole" / "controller").rglob("training.json"))
    assert history and all(p.read_text() == (out / p.relative_to(tmp_path / "whole")).read_text() for p in history)
    # The per-episode record written while training moved into the run folder, one row per episode
    # (the resumed run's too: rewritten from the restored history, no row twice); TorchRL's csv
    # logger, asked for, repeats its columns (at env steps), and is not written by default.
    csv = (out / "training" / "training.csv").read_text()
    assert csv == (tmp_path / "whole" / "training" / "training.csv").read_text() and len(csv.splitlines()) == 6
    assert not (out / "training" / "torchrl").exists()
    import pandas as pd

    logged = sorted((tmp_path / "whole" / "training" / "torchrl").rglob("scalars/return.csv"))
    assert len(logged) == 1
    returns = pd.read_csv(logged[0], header=None, names=["step", "value"])["value"]
    record = pd.read_csv(tmp_path / "whole" / "training" / "training.csv")
    np.testing.assert_array_equal(returns, record["return"])  # one row an episode, a kept policy's rewrite not repeated
    if "kept_episode" in record:  # keep_best scored within the 5 episodes (hybrid_tuned: every 5): logged once
        kept = pd.read_csv(logged[0].with_name("kept_episode.csv"), header=None, names=["step", "value"])["value"]
        assert kept.tolist() == [record["kept_episode"].dropna().iloc[-1]]
    assert not checkpoints.live_training_dir(out).exists()


def test_a_run_on_a_cold_cache_equals_one_on_a_warm_cache(tmp_path, monkeypatch, data_dir, tiny_budget):
    """Computing the derived data (sizing, baseline, RBC loads) must not shift the seeded RNGs."""
    import json

    from coordbench.runner import RunConfig, run

    tiny_budget(2)
    monkeypatch.setenv("COORDBENCH_CACHE_DIR", str(tmp_path / "cold-cache"))
    cfg = RunConfig(controller="isac", district="vermont3", budget="tiny")
    history = []
    for name in ("cold", "warm"):
        run(cfg, tmp_path / name)
        history.append(json.loads((tmp_path / name / "controller" / "training.json").read_text()))
    assert len(history[0]) == 2 and history[0] == history[1]


def test_training_logs_a_progress_line_per_episode_naming_the_run(tmp_path, capsys, data_dir, tiny_budget):
    """Hours-long trainings run without a terminal: each episode logs its step count, return and
    time left, prefixed with the run it belongs to (here the hybrid's I-SAC)."""
    import json
    import re

    from coordbench.cli import main

    tiny_budget(3)
    out = tmp_path / "hybrid"
    assert main(["run", "--controller", "hybrid", "--district", "vermont3", "--budget", "tiny", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "\r" not in err  # no progress bar redrawn into a stream that is not a terminal
    lines = [line for line in err.splitlines() if "isac training: episode" in line]
    assert len(lines) == 3 and all("[hybrid seed 0] isac training" in line for line in lines)
    assert [re.search(r"episode (\d+), (\d+)/144 steps", line).groups() for line in lines] == [
        ("1", "48"), ("2", "96"), ("3", "144")]
    assert "(100%)" in lines[-1] and "0h00m left" in lines[-1]
    history = json.loads(next((out / "controller").rglob("training.json")).read_text())  # one entry per episode
    logged = [float(re.search(r"return (-?[\d.]+)", line).group(1)) for line in lines]
    assert logged == [round(h["return"], 2) for h in history]


def test_variants_change_one_thing_each(data_dir):
    """The registered variants keep the SPEC's protocol but for the one thing their name says."""
    specs = registry.controllers()
    base = {"isac_auto_alpha": "isac", "isac_own_comfort": "isac", "mappo_own_comfort": "mappo",
            "mappo_shared_actor": "mappo", "mappo_randomised_load": "mappo_shared_actor",
            "mappo_heating_curve": "mappo", "isac_heating_curve": "isac", "hybrid_auto_alpha": "hybrid",
            "hybrid_own_comfort": "hybrid", "hybrid_heating_curve": "hybrid", "isac_local_reward": "isac_own_comfort",
            "mappo_local_reward": "mappo_own_comfort", "hybrid_local_reward": "hybrid_own_comfort",
            "isac_day_noise": "isac", "mappo_day_noise": "mappo", "hybrid_day_noise": "hybrid"}
    for variant, protocol in base.items():
        assert not specs[variant].in_leaderboard and specs[protocol].in_leaderboard == (
            protocol in ("isac", "mappo", "hybrid"))
        diff = {k for k, v in vars(specs[variant].make_config()).items() if v != getattr(specs[protocol].make_config(), k)}
        assert len(diff) == 1, (variant, diff)
    assert env_options(specs["hybrid_own_comfort"].make_config())["comfort_credit"] == "own"
    for name in ("isac_local_reward", "mappo_local_reward", "hybrid_local_reward"):
        assert {k: env_options(specs[name].make_config())[k] for k in ("comfort_credit", "tracking_credit")} == {
            "comfort_credit": "own", "tracking_credit": "own"}
    assert env_options(specs["hybrid"].make_config()) == {"hvac_action": "setpoint", "comfort_credit": "shared",
                                                          "tracking_credit": "shared", "w_track": 1 / 12}
    assert env_options(specs["hybrid"].make_config({"building_options": {"w_track": 1.0}}))["w_track"] == 1.0
    assert env_options(specs["rbc"].make_config())["hvac_action"] == "power"
    # `comfort_margin_k` is the learners' reward margin; the MPC's (0.5 K) narrows its QP's band, not the env's reward
    assert specs["mpc"].make_config().comfort_margin_k == 0.5 and "comfort_margin_k" not in env_options(specs["mpc"].make_config())
    assert env_options(specs["hybrid_tuned"].make_config())["comfort_margin_k"] in ([0.0, 0.5], (0.0, 0.5))
    assert env_options(specs["isac"].make_config({"comfort_margin_k": 0.25}))["comfort_margin_k"] == 0.25
    for name in ("isac", "mappo", "midpoint"):  # the learners' default meaning, and their starting point's
        assert env_options(specs[name].make_config())["hvac_action"] == "setpoint"
        assert env_options(specs[f"{name}_heating_curve"].make_config())["hvac_action"] == "heating_curve"
    assert env_options(specs["hybrid_heating_curve"].make_config())["hvac_action"] == "heating_curve"
    assert specs["hybrid_day_noise"].make_config()._building_config().noise_hold_h == 24
    for name in ("isac", "mappo"):
        assert specs[f"{name}_day_noise"].make_config().noise_hold_h == 24
        with pytest.raises(ValueError, match="noise_hold_h must be a positive integer"):
            specs[name].make_config({"noise_hold_h": 0})


@pytest.mark.parametrize("name", ["isac", "mappo"])
def test_day_noise_holds_each_exploration_draw_for_a_day(name, data_dir):
    """Held noise: on one observation, the exploration action is the same within each 24 hours
    and changes at each day's start; the protocol draws afresh every hour."""
    env = _env(name)
    obs, _ = env.reset()
    o = local_obs(env, obs)[None]  # (1, A, O): one seed, one copy
    for variant, days in ((f"{name}_day_noise", True), (name, False)):
        ctrl = registry.get(variant).make_config().build(env)
        ctrl.begin([env], [0], 96)
        policy = ctrl.behaviour(1)  # past I-SAC's random warm-up episode
        a = np.stack([policy(o) for _ in range(50)])  # (hour, 1, A, U)
        changed = [not np.array_equal(a[t], a[t - 1]) for t in range(1, 50)]
        assert changed == ([t % 24 == 0 for t in range(1, 50)] if days else [True] * 49), variant
    if name == "mappo":  # its held path at a hold of 1 is the actor's own sampling: same actions, same scores
        ctrl = registry.get(name).make_config({"noise_hold_h": 1}).build(env)
        ctrl.begin([env], [0], 96)
        acts, scores = [], []
        for draw in (ctrl.behaviour(1), ctrl._held_behaviour()):
            torch.manual_seed(7)
            acts.append(draw(o))
            scores.append(ctrl._last_log_prob)
        np.testing.assert_array_equal(acts[0], acts[1])
        torch.testing.assert_close(scores[0], scores[1], rtol=0, atol=1e-5)
        held = registry.get("mappo_day_noise").make_config().build(env)
        held.fit(env, budget=Budget(name="tiny", train_steps=96, description=""), seed=0)
        assert np.isfinite(held.history[-1]["loss_objective"])  # the update takes the held samples' scores


def test_randomised_load_varies_each_training_episode_and_never_an_evaluation(data_dir, monkeypatch):
    from coordbench.envs.parallel_env import DistrictParallelEnv
    from coordbench.envs.vector import DistrictVectorEnv

    seen = []  # the design-load factor of every reset, None where it was the calibrated 1
    for cls in (DistrictParallelEnv, DistrictVectorEnv):
        def reset(self, *args, _reset=cls.reset, **kwargs):
            out = _reset(self, *args, **kwargs)
            f = self.design_load_factor
            seen.append(None if np.all(f == 1.0) else f.copy())
            return out
        monkeypatch.setattr(cls, "reset", reset)
    env = _env("mappo_randomised_load")
    ctrl = registry.get("mappo_randomised_load").make_config({"eval_every": 1}).build(env)
    ctrl.fit(env, budget=Budget(name="tiny", train_steps=96, description=""), seed=3)
    drawn = [f for f in seen if f is not None]
    assert len(drawn) == 2  # the two training episodes (48 h each), on the collecting vector env
    assert sum(f is None for f in seen) >= 3  # the random warm-up and a frozen score after each episode: calibrated loads
    for episode, f in enumerate(drawn):  # (copies, houses), drawn from (seed, episode) alone
        assert f.shape == (1, env.n_buildings) and np.all((f >= 1 / 1.6) & (f <= 1.6))
        np.testing.assert_array_equal(f[0], randomised_load_options([3], episode, 1, env.n_buildings, 1.6)[0]
                                      ["design_load_factor"])
    assert not np.allclose(drawn[0], drawn[1])
    assert np.array_equal(env.design_load_factor, np.ones(env.n_buildings))
    assert randomised_load_options([3], 1, 1, env.n_buildings, 1.0) is None  # the protocol: no randomisation


def test_randomised_reference_is_read_by_the_policy_and_varies_each_training_day_never_an_evaluation(
        data_dir, monkeypatch):
    from coordbench.envs.parallel_env import DistrictParallelEnv
    from coordbench.envs.vector import DistrictVectorEnv

    seen = []  # each reset's factor on r_k, None where it was the period's reference
    for cls in (DistrictParallelEnv, DistrictVectorEnv):
        def reset(self, *args, _reset=cls.reset, **kwargs):
            out = _reset(self, *args, **kwargs)
            g = self.episode_reference_kwh / self.reference_kwh
            seen.append(None if np.all(g == 1.0) else g.copy())
            return out
        monkeypatch.setattr(cls, "reset", reset)
    env = _env("mappo")
    steps, ref = env.window.steps, OBS_INDEX["reference_kwh"]
    ctrl = registry.get("mappo").make_config({"eval_every": 1, "reference_spread": 1.5}).build(env)
    ctrl.fit(env, budget=Budget(name="tiny", train_steps=96, description=""), seed=3)
    drawn = [g for g in seen if g is not None]
    assert len(drawn) == 3  # the random warm-up and the two training episodes (48 h each)
    assert sum(g is None for g in seen) >= 2  # a frozen score after each episode: the period's reference
    for episode, g in enumerate([drawn[0][None]] + drawn[1:]):  # the warm-up draws as episode 0 does
        want = randomised_reference_options([3], max(episode - 1, 0), 1, steps, 1.5)[0]["reference_scale"]
        np.testing.assert_allclose(g[0], want, rtol=1e-12)
        assert np.all((g >= 1 / 1.5) & (g <= 1.5)) and len(np.unique(g[0][:24])) == 1  # held for a day
        assert g[0][0] != g[0][24]
    assert not np.allclose(drawn[1], drawn[2])
    assert ctrl.obs_norm.gain[:, ref].tolist() == [1.0] * env.n_buildings  # the reference is read...
    r = env.reference_kwh * np.concatenate(drawn[1:])  # ...and the input check knows what training showed it
    lo, hi = (v[:, ref] for v in ctrl.input_normalizer()[3:])  # (the training episodes', not the warm-up's)
    np.testing.assert_allclose(lo, r.min(), rtol=1e-6)
    np.testing.assert_allclose(hi, r.max(), rtol=1e-6)
    assert (lo < hi).all()
    protocol = registry.get("mappo").make_config().build(env)
    protocol.begin([env], [3], 96)
    protocol.prepare([env], [None])
    assert protocol.obs_norm.gain[:, ref].tolist() == [0.0] * env.n_buildings  # ...only where it varied
    assert randomised_reference_options([3], 1, 1, steps, 1.0) is None  # the protocol: no randomisation
    with pytest.raises(ValueError, match=r"mappo: reference_spread must be a number in \[1, 10\), got 0.5"):
        registry.get("mappo").make_config({"reference_spread": 0.5})


def test_isac_reads_a_randomised_reference_from_its_warm_up_on(data_dir):
    env = _env("isac")
    steps, ref = env.window.steps, OBS_INDEX["reference_kwh"]
    gains = {}
    for spread in (1.0, 1.5):
        ctrl = registry.get("isac").make_config({"reference_spread": spread, "update_threads": 1}).build(env)
        ctrl.fit(env, budget=Budget(name="tiny", train_steps=96, description=""), seed=3)
        gains[spread] = ctrl.normalizer.gain[:, ref].tolist()  # fitted at the warm-up episode's end
        warm = torch.stack(ctrl.warm)[:, 0, 0, ref]  # the warm-up's observed r_k (seed 0, house 0)
        g = randomised_reference_options([3], 0, 1, steps, spread)
        want = env.reference_kwh[:len(warm)] * (1.0 if g is None else g[0]["reference_scale"][:len(warm)])
        np.testing.assert_array_equal(warm.numpy(), want.astype(np.float32))
        seen = [env.reference_kwh * (1.0 if g is None else g[0]["reference_scale"])  # warm-up and episode 1:
                for g in (randomised_reference_options([3], e, 1, steps, spread) for e in (0, 1))]  # both trained on
        lo, hi = (v[:, ref] for v in ctrl.input_normalizer()[3:])
        np.testing.assert_allclose([lo.min(), hi.max()], [min(map(np.min, seen)), max(map(np.max, seen))], rtol=1e-6)
    assert gains == {1.0: [0.0] * env.n_buildings, 1.5: [1.0] * env.n_buildings}


def test_the_hybrids_battery_mpc_forecasts_each_episodes_scaled_reference(data_dir, monkeypatch):
    """`reference_spread` in the hybrid (its I-SAC's option): each training episode scales r_k by a
    factor per day, and the battery MPC's forecast at every hour k is that episode's scaled r_k over
    its horizon (held past the period's end), r_k g_k; at spread 1 it is today's forecast, the
    period's r_k, exactly. The frozen episodes after training forecast the period's r_k."""
    from coordbench.mpc.forecast import PerfectForecaster

    seen = []  # (k, the forecast's reference) of every MPC hour
    forecast = PerfectForecaster.forecast

    def record(self, k, horizon):
        fc = forecast(self, k, horizon)
        seen.append((k, fc.reference_kwh.copy()))
        return fc

    monkeypatch.setattr(PerfectForecaster, "forecast", record)
    env = _env("hybrid")
    steps, r = env.window.steps, env.reference_kwh
    for spread in (1.0, 1.5):
        seen.clear()
        ctrl = registry.get("hybrid").make_config(
            {"building_options": {"reference_spread": spread, "update_threads": 1}}).build(env)
        ctrl.fit(env, budget=Budget(name="tiny", train_steps=96, description=""), seed=3)
        horizon = ctrl.central.cfg.horizon
        assert [k for k, _ in seen] == list(range(steps)) * 2  # the warm-up and one trained episode
        for episode in range(2):
            g = randomised_reference_options([3], episode, 1, steps, spread)
            factor = np.ones(steps) if g is None else g[0]["reference_scale"]
            if spread != 1.0:
                assert len(np.unique(factor)) == 2 and np.all((factor >= 1 / 1.5) & (factor <= 1.5))  # one a day
            for k, got in seen[episode * steps:(episode + 1) * steps]:
                hours = np.minimum(np.arange(k, k + horizon), steps - 1)
                np.testing.assert_array_equal(got, r[hours] * factor[hours])  # the episode's r_k, computed
                if spread == 1.0:
                    np.testing.assert_array_equal(got, r[hours])  # today's forecast, bit for bit
        seen.clear()
        simulate(ctrl, env)  # frozen: the period's reference
        assert all(np.array_equal(got, r[np.minimum(np.arange(k, k + horizon), steps - 1)]) for k, got in seen)


def test_auto_alpha_tunes_the_temperature(data_dir):
    env = _env("isac_auto_alpha")
    ctrl = registry.get("isac_auto_alpha").make_config().build(env)
    ctrl.fit(env, budget=Budget(name="tiny", train_steps=96, description=""), seed=0)
    alphas = [h["alpha"] for h in ctrl.history if "alpha" in h]
    assert alphas and abs(alphas[-1] - 0.2) > 1e-3  # moved from its initial 0.2
    fixed = registry.get("isac").make_config().build(_env("isac"))
    assert fixed.alpha_opt is None and float(fixed.log_alpha.detach().exp()) == pytest.approx(0.2)


def test_own_comfort_gives_each_agent_its_house_and_mappo_a_value_per_agent(data_dir):
    env = _env("mappo_own_comfort")
    # The credit, on one hour of the heating curve's meaning (its x = 0 is an unheated house).
    curve = parallel_env(district="vermont3", period="train", hvac_action="heating_curve", reward=env.reward_config)
    curve.reset()
    _, rewards, _, _, infos = curve.step({a: np.array([0.0 if a == "building_0" else 0.5, 0.0], np.float32)
                                          for a in curve.agents})
    viol = np.array([infos[a]["comfort_violation_k"] for a in curve.building_agents])
    r = np.array([rewards[a] for a in curve.building_agents])
    np.testing.assert_allclose(r - r.mean(), viol.mean() - viol, rtol=1e-6)  # own comfort (weight 1), shared tracking
    assert viol[0] > 0 and r[0] < r[1]  # the unheated house's agent is the one that pays
    ctrl = registry.get("mappo_own_comfort").make_config().build(env)
    assert ctrl.n_values == env.n_buildings
    ctrl.fit(env, budget=Budget(name="tiny", train_steps=96, description=""), seed=0)
    assert np.isfinite(ctrl.history[-1]["loss_critic"])
    assert ctrl.value_norm.mean.shape == (env.n_buildings,) and int(ctrl.value_norm.count) == 96  # one target per hour
    local = _env("mappo_local_reward")  # own tracking too: still a value per agent, and its reward per house
    assert registry.get("mappo_local_reward").make_config().build(local).n_values == local.n_buildings
    assert local.reward_config.tracking_credit == "own" and local.house_shares.sum() == pytest.approx(1.0)


def test_shared_actor_is_one_network_acting_on_each_houses_own_observation(data_dir):
    env = _env("mappo_shared_actor")
    shared = registry.get("mappo_shared_actor").make_config().build(env)
    own = registry.get("mappo").make_config().build(env)
    count = lambda m: sum(p.numel() for p in m.actor.parameters())  # noqa: E731
    assert count(own) == env.n_buildings * count(shared)  # one set of weights, not one per house
    shared.fit(env, budget=Budget(name="tiny", train_steps=96, description=""), seed=0)
    obs, _ = env.reset()
    o = torch.as_tensor(np.stack([obs[a] for a in env.building_agents]), dtype=torch.float32)
    o[1] = o[0]
    for buf in (shared.obs_norm.loc, shared.obs_norm.scale, shared.obs_norm.gain):
        buf[1] = buf[0]  # house 1 reads exactly what house 0 reads
    act = shared.actions(o)
    np.testing.assert_allclose(act[0], act[1], atol=1e-6)  # the same (normalised) input, the same action
    assert np.abs(act[0] - act[2]).max() > 1e-3  # but each house acts on its own
    own.obs_norm.load_state_dict(shared.obs_norm.state_dict())
    assert np.abs(own.actions(o)[0] - own.actions(o)[1]).max() > 1e-3  # the protocol's actors differ per house


def test_shared_isac_is_one_network_pair_for_every_house_and_its_update_does_not_grow_with_them(data_dir, monkeypatch):
    from coordbench.agents.isac import ISAC

    env = _env("isac_shared")
    shared = registry.get("isac_shared").make_config().build(env)
    own = registry.get("isac").make_config().build(env)
    f = shared.features.shape[-1]
    assert f == 4 and shared.actor[0].shape[:2] == (1, 1) and own.actor[0].shape[:2] == (1, env.n_buildings)
    count = lambda m: sum(p.numel() for p in m.actor + m.critic)  # noqa: E731
    # one network pair, not one per house: its first layers (the actor's, both critics') f inputs wider
    assert count(own) == env.n_buildings * (count(shared) - 3 * f * shared.cfg.hidden[0])
    # an update of B transitions per house trains on B house-transitions in all
    seen = []
    real = ISAC.losses
    monkeypatch.setattr(ISAC, "losses", lambda self, obs, *a: seen.append(obs.shape) or real(self, obs, *a))
    b = shared.cfg.batch_size
    batch = {"obs": torch.randn(1, b, env.n_buildings, shared.n_obs), "action": torch.rand(1, b, env.n_buildings, 2),
             "reward": -torch.rand(1, b, env.n_buildings), "next_obs": torch.randn(1, b, env.n_buildings, shared.n_obs),
             "terminated": torch.zeros(1, b, env.n_buildings)}
    shared.update(batch)
    own.update(batch)
    assert seen == [(1, b, shared.n_obs + f), (env.n_buildings, b, own.n_obs)]
    # the same normalised observation in two houses: different actions, told apart by their sizes alone
    o = torch.zeros(env.n_buildings, shared.n_obs)
    act = shared.actions(o)
    assert np.abs(act[0] - act[1]).max() > 1e-4
    shared.features[1] = shared.features[0]
    np.testing.assert_allclose(shared.actions(o)[1], shared.actions(o)[0], atol=1e-6)


def _mappo_rollout(env, agent, steps: int, reward: torch.Tensor | None = None) -> tuple[list, list]:
    """`steps` transitions of one random episode's observations (one copy), rewards `reward` (T, A) if given."""
    from coordbench.agents.rollout import Transition

    got = []
    run_episode(env, random_policy(env, 3), on_step=got.append)
    got = got[:steps]
    rollout = [Transition(obs=t.obs[None], action=torch.as_tensor(t.action, dtype=torch.float32)[None],
                          reward=(t.reward if reward is None else reward[i])[None], next_obs=t.next_obs[None],
                          done=i == len(got) - 1, state=t.state[None], next_state=t.next_state[None])
               for i, t in enumerate(got)]
    return rollout, [-torch.rand(1, env.n_buildings) for _ in got]


def test_shared_mappo_is_one_actor_and_critic_for_every_house_and_an_update_reads_the_drawn_houses(data_dir):
    env = _env("mappo_shared")
    n = env.n_buildings
    shared = registry.get("mappo_shared").make_config({"houses_per_update": 2}).build(env)
    own = registry.get("mappo").make_config().build(env)
    count = lambda m: sum(p.numel() for p in m.loss.parameters())  # noqa: E731
    f, w = shared.features.shape[-1], shared.cfg.hidden[0]
    # the actor: one network with f more inputs than one of the SPEC's n per-house actors
    actor = lambda m: sum(p.numel() for p in m.actor.parameters())  # noqa: E731
    assert actor(own) == n * (actor(shared) - f * w)
    # the critic: its input is (observation, sizes, district mean observation), whatever n is
    assert count(shared) - actor(shared) == (2 * shared.n_obs + f + 1) * w + (w + 1) * w + w + 1
    # an update reads the drawn houses only: a NaN reward in the house left out changes nothing
    torch.manual_seed(0)
    left_out = sorted(set(range(n)) - set(torch.randperm(n)[:2].tolist()))
    assert len(left_out) == 1
    reward = -torch.rand(24, n)
    reward[:, left_out[0]] = float("nan")
    rollout, log_probs = _mappo_rollout(env, shared, 24, reward)
    torch.manual_seed(0)
    shared.update(rollout, log_probs)
    assert all(torch.isfinite(p).all() for p in shared.loss.parameters())
    # every house read where houses_per_update covers the district: the same NaN reaches the networks
    every = registry.get("mappo_shared").make_config({"houses_per_update": n}).build(env)
    every.update(rollout, log_probs)
    assert not all(torch.isfinite(p).all() for p in every.loss.parameters())
    # each house acts on its own observation, told apart by its sizes alone where they read the same
    o = torch.zeros(n, shared.n_obs)
    act = shared.actions(o)
    assert np.abs(act[0] - act[1]).max() > 1e-4
    shared.features[1] = shared.features[0]
    np.testing.assert_allclose(shared.actions(o)[1], shared.actions(o)[0], atol=1e-6)


def test_shared_mappo_refuses_share_actor_beside_it(data_dir):
    with pytest.raises(ValueError, match="share_networks already shares the actor"):
        registry.get("mappo_shared").make_config({"share_actor": True})
    with pytest.raises(ValueError, match="houses_per_update"):
        registry.get("mappo_shared").make_config({"houses_per_update": 0})


def test_value_norm_keeps_the_statistics_of_every_target_seen():
    from coordbench.agents.networks import ValueNorm

    g = torch.Generator().manual_seed(0)
    a = torch.randn(50, 2, generator=g) * torch.tensor([3.0, 10.0]) + torch.tensor([-300.0, 5.0])
    b = torch.randn(30, 2, generator=g) * 2.0 - 250.0
    vn = ValueNorm(2)
    vn.update(a)
    vn.update(b)
    both = torch.cat([a, b])
    torch.testing.assert_close(vn.mean, both.mean(0))
    torch.testing.assert_close(vn.std, both.std(0))
    x = torch.tensor([[-280.0, 0.0]])
    torch.testing.assert_close(vn.normalize(x), (x - both.mean(0)) / both.std(0))
    torch.testing.assert_close(vn.denormalize(vn.normalize(x)), x)
    off = ValueNorm(2, enabled=False)
    off.update(a)
    assert torch.equal(off.normalize(x), x) and torch.equal(off.denormalize(x), x)


@pytest.mark.parametrize("name, options", [("isac", {"observe_loop": True}), ("mappo", {"observe_loop": True}),
                                           ("hybrid", {"building_options": {"observe_loop": True}})])
def test_observe_loop_is_a_learner_option_that_reaches_its_env_and_its_inputs(name, options, data_dir):
    """`observe_loop` on I-SAC and MAPPO, and on the hybrid's I-SAC through `building_options`:
    the env the runner builds gives each agent its house's loop state (and MAPPO's critic every
    house's), the learner's normalisers read it, the frozen policy acts on it. The option is
    recorded in the env options only where it is on, so a default run's record is as before."""
    from coordbench.runner import _make_env, RunConfig

    spec = registry.get(name)
    assert "observe_loop" not in env_options(spec.make_config())
    cfg = spec.make_config(options)
    opts = env_options(cfg)
    assert opts["observe_loop"] is True
    env = _make_env("vermont3", "train", RunConfig(controller=name, options=options), None, spec.central_agent, opts)
    assert env.observe_loop and env.observation_names[-1] == "setpoint_loop_x"
    ctrl = cfg.build(env)
    learner = _parts(ctrl)[1]
    ctrl.fit(env, budget=Budget(name="tiny", train_steps=48, description=""), seed=0)
    loc, scale, gain = learner.input_normalizer()[:3]
    assert gain.shape == (3, 15) and (gain[:, -1] == 1).all()  # the random warm-up moves every loop: read
    if name == "mappo":
        gain = learner.state_norm.gain
        assert gain.shape == (1, len(env.state_names)) and (gain[0, -3:] == 1).all()  # the critic reads every loop
    traces = simulate(ctrl, env)
    assert traces["observations"].shape == (48, 3, 15)
    np.testing.assert_array_equal(traces["observations"][0, :, -1], np.float32(0.5))
    with pytest.raises(ValueError, match="observe_loop observes the setpoint loop"):
        heating = {"observe_loop": True, "hvac_action": "heating_curve"}
        hopts = env_options(spec.make_config({"building_options": heating} if name == "hybrid" else heating))
        _make_env("vermont3", "train", RunConfig(controller=name), None, spec.central_agent, hopts)


def test_a_run_with_observe_loop_checks_the_loop_input_and_records_the_option(tmp_path, data_dir, tiny_budget):
    """The runner's input check (coordbench/inputs.py) covers the observed loop by its name, and the
    run's config records the env option."""
    import json

    from coordbench.runner import RunConfig, run

    tiny_budget(1)
    metrics = run(RunConfig(controller="isac", district="vermont3", budget="tiny", options={"observe_loop": True}),
                  tmp_path / "run")
    features = metrics["test"]["inputs"]["features"]
    assert list(features)[-1] == "setpoint_loop_x" and len(features) == 15 and features["setpoint_loop_x"]["read"]
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    assert config["env_options"]["observe_loop"] is True and config["controller_config"]["observe_loop"] is True
