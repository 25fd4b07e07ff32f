"""Exploration per action dimension (issue 47, item 4): the noise hold per dimension
(agents/noise.py) for I-SAC and MAPPO, SAC's temperature per dimension (agents/isac.py), and a
smoke-budget check that a trained policy's actions moved away from its initial ones."""

import dataclasses
import json
import math

import numpy as np
import pytest
import torch

from coordbench import registry
from coordbench.agents.batched import TanhGaussian
from coordbench.agents.isac import TANH_MAX_ENTROPY
from coordbench.agents.noise import HeldNoise, check_hold
from coordbench.agents.rollout import local_obs, random_policy, run_episode
from coordbench.budgets import get_budget
from coordbench.envs import parallel_env
from coordbench.runner import env_options, reward_config


def _env(name, options=None, central_agent=False):
    cfg = registry.get(name).make_config(options)
    opts = env_options(cfg)
    return parallel_env(district="vermont3", period="train", central_agent=central_agent,
                        hvac_action=opts["hvac_action"], reward=reward_config(opts))


def _counter(width=2):
    """A draw that returns [[k, 100 + k]] on its k-th call (k from 0): which draw each value came from."""
    calls = []

    def draw():
        k = len(calls)
        calls.append(k)
        return torch.tensor([[float(k), 100.0 + k]])[:, :width]
    return draw, calls


# -- the hold per dimension ------------------------------------------------------------------------

def test_held_noise_per_dimension_on_a_hand_checked_sequence():
    # [3, 1]: a draw every call (the battery is due every hour); hvac keeps the draw of calls 0, 3, 6.
    draw, calls = _counter()
    noise = HeldNoise([3, 1], draw)
    got = [noise()[0].tolist() for _ in range(7)]
    assert got == [[0, 100], [0, 101], [0, 102], [3, 103], [3, 104], [3, 105], [6, 106]]
    assert calls == list(range(7))
    # [2, 3]: a draw at calls 0, 2, 3, 4, 6 (draws 0-4); hvac takes it at 0, 2, 4, 6, battery at 0, 3, 6.
    draw, calls = _counter()
    noise = HeldNoise([2, 3], draw)
    got = [noise()[0].tolist() for _ in range(7)]
    assert got == [[0, 100], [0, 100], [1, 100], [1, 102], [3, 102], [3, 102], [4, 104]]
    assert len(calls) == 5
    # which dimensions change at which call
    changed = [[a != b for a, b in zip(got[t], got[t - 1])] for t in range(1, 7)]
    assert changed == [[False, False], [True, False], [False, True], [True, False], [False, False], [True, True]]


@pytest.mark.parametrize("hold", [1, 3, 24])
def test_an_int_hold_draws_as_before(hold):
    """An int (and a list of equal holds) draws once every `hold` calls from the same generator, in
    the same order: the tensors of the draws of a fresh generator of the same seed, each held."""
    want_gen = torch.Generator().manual_seed(5)
    want = []
    for t in range(50):
        if t % hold == 0:
            value = torch.randn((6, 1, 2), generator=want_gen)
        want.append(value)
    for given in (hold, [hold, hold]):
        gen = torch.Generator().manual_seed(5)
        noise = HeldNoise(given, lambda: torch.randn((6, 1, 2), generator=gen))
        got = [noise() for _ in range(50)]
        assert all(torch.equal(g, w) for g, w in zip(got, want)), given
        assert torch.equal(gen.get_state(), want_gen.get_state())  # no extra draw consumed


def test_hold_validation_is_one_line(data_dir):
    for bad, match in ((0, "positive integer"), (1.5, "positive integer"), (True, "positive integer"),
                       ([24, 0], "positive integer"), ([24, 1.0], "positive integer"), ([], "positive integer"),
                       ([24, "1"], "positive integer"), ([24, 1, 1], "has 3 entries")):
        for name in ("isac", "mappo"):
            with pytest.raises(ValueError, match=match) as err:
                registry.get(name).make_config({"noise_hold_h": bad})
            assert "\n" not in str(err.value)
    check_hold([24, 1], 2)
    with pytest.raises(ValueError, match=r"has 1 entry; give one per action dimension .*\['hvac', 'battery'\]"):
        registry.get("isac").make_config({"noise_hold_h": [24]}).build(_env("isac"))
    with pytest.raises(ValueError, match=r"\['hvac'\] \(in the central mode"):  # the hybrid's I-SAC acts on hvac only
        registry.get("hybrid").make_config({"building_options": {"noise_hold_h": [24, 1]}}).build(
            _env("hybrid", central_agent=True))
    registry.get("hybrid").make_config({"building_options": {"noise_hold_h": [24]}}).build(
        _env("hybrid", central_agent=True))


def test_a_per_dimension_hold_is_an_option_recorded_as_given(tmp_path, data_dir):
    """`--option noise_hold_h=[24,1]`, a run record's options and the run's recorded config carry it as a list."""
    from coordbench.cli import _run_config, build_parser
    from coordbench.runner import run_config_from_record, setting_differences

    args = build_parser().parse_args(["run", "--controller", "isac", "--option", "noise_hold_h=[24, 1]",
                                      "--out", str(tmp_path / "x")])
    cfg = _run_config(args)
    assert cfg.options == {"noise_hold_h": [24, 1]}
    record = json.loads(json.dumps(dataclasses.asdict(cfg)))
    assert run_config_from_record(record, tmp_path) == cfg
    controller = registry.get("isac").make_config(cfg.options)
    saved = json.loads(json.dumps({"controller_config": dataclasses.asdict(controller)}))
    assert saved["controller_config"]["noise_hold_h"] == [24, 1]
    assert setting_differences(saved, cfg, tmp_path, exact=False) == []
    other = dataclasses.replace(cfg, options={"noise_hold_h": [24, 2]})
    assert setting_differences(saved, other, tmp_path) == ["noise_hold_h=[24, 1] (now [24, 2])"]


@pytest.mark.parametrize("name", ["isac", "mappo"])
def test_learners_hold_hvac_for_a_day_and_redraw_the_battery_hourly(name, data_dir):
    """`[24, 1]` on one observation: the exploration hvac action changes only at each day's start,
    the battery's every hour; and it is the hourly exploration (the same draws) with the hvac
    dimension held, dimension by dimension."""
    env = _env(name)
    obs, _ = env.reset()
    o = local_obs(env, obs)[None]  # (1, A, O)
    acts = {}
    for hold in ([24, 1], 1):
        torch.manual_seed(3)  # MAPPO's networks and draws come from torch's global generator, I-SAC's from the seed's
        ctrl = registry.get(name).make_config({"noise_hold_h": hold}).build(env)
        ctrl.begin([env], [0], 96)
        policy = ctrl._held_behaviour() if name == "mappo" else ctrl.behaviour(1)
        acts[str(hold)] = np.stack([policy(o) for _ in range(50)])[:, 0]  # (hour, A, U)
    held, hourly = acts["[24, 1]"], acts["1"]
    changed = np.abs(np.diff(held, axis=0)).max(1) > 0  # (49, U): did dimension u change at hour t + 1
    assert changed[:, 0].tolist() == [t % 24 == 0 for t in range(1, 50)]
    assert changed[:, 1].all()
    np.testing.assert_array_equal(held[:, :, 1], hourly[:, :, 1])
    np.testing.assert_array_equal(held[:, :, 0], hourly[(np.arange(50) // 24) * 24, :, 0])


# -- SAC's temperature per dimension -----------------------------------------------------------------

def test_per_dimension_log_probabilities_sum_to_the_joint_one_and_are_each_dimensions_own():
    gen = torch.Generator().manual_seed(0)
    low, high = torch.tensor([0.0, -1.0]), torch.tensor([1.0, 1.0])
    dist = TanhGaussian(low, high)
    out = torch.randn(5, 64, 4, generator=gen) * 2  # (G, B, 2U): loc and raw scale of hvac, battery
    noise = torch.randn(5, 64, 2, generator=gen)
    action, joint = dist.rsample(out, noise)
    action_d, per = dist.rsample_dims(out, noise)
    assert per.shape == (5, 64, 2) and torch.equal(action, action_d)
    torch.testing.assert_close(per.sum(-1), joint, rtol=0, atol=1e-5)
    # each dimension's term is the log-density of that dimension alone (its own bounds, loc, scale)
    for u in range(2):
        one = TanhGaussian(low[u:u + 1], high[u:u + 1])
        a_u, lp_u = one.rsample(out[..., [u, 2 + u]], noise[..., u:u + 1])
        torch.testing.assert_close(a_u[..., 0], action[..., u], rtol=0, atol=0)
        torch.testing.assert_close(lp_u, per[..., u], rtol=0, atol=1e-5)
    # and the joint one is TorchRL's TanhNormal's (away from the bounds, where its safe tanh clamps)
    from torchrl.modules import TanhNormal

    mild, small = out * 0.3, noise * 0.5
    action, joint = dist.rsample(mild, small)
    loc, scale = dist.params(mild)
    ref = TanhNormal(loc, scale, low=low, high=high).log_prob(action)
    torch.testing.assert_close(joint, ref, rtol=0, atol=1e-3)


def test_tanh_gaussians_most_entropy_is_the_constant():
    """H(tanh(N(0, s))) on (-1, 1) by Gauss-Hermite quadrature, maximised over s: 0.6836 nats at s ~ 0.874."""
    x, w = np.polynomial.hermite_e.hermegauss(200)
    w = w / w.sum()

    def entropy(s):
        u = s * x
        return 0.5 * math.log(2 * math.pi * math.e * s * s) + np.sum(w * 2 * (math.log(2) - u - np.logaddexp(0, -2 * u)))
    grid = np.linspace(0.5, 1.3, 801)
    values = [entropy(s) for s in grid]
    assert max(values) == pytest.approx(TANH_MAX_ENTROPY, abs=1e-4)
    assert grid[int(np.argmax(values))] == pytest.approx(0.874, abs=0.005)


def test_entropy_options_need_auto_alpha_and_reachable_targets(data_dir):
    spec = registry.get("isac")
    for opts in ({"target_entropy": -2.0}, {"alpha_per_dim": True}):
        with pytest.raises(ValueError, match="needs auto_alpha"):
            spec.make_config(opts)
    for bad in ("low", [-1.0, float("nan")], [], [-1.0, -1.0, -1.0], True):
        with pytest.raises(ValueError, match="target_entropy"):
            spec.make_config({"auto_alpha": True, "target_entropy": bad})
    env = _env("isac")
    with pytest.raises(ValueError, match=r"target_entropy 0 for hvac is above .* -0.010 nats"):
        spec.make_config({"auto_alpha": True, "target_entropy": [0.0, -1.0]}).build(env)
    with pytest.raises(ValueError, match="has 1 entry;"):
        spec.make_config({"auto_alpha": True, "target_entropy": [-1.0]}).build(env)
    default = spec.make_config({"auto_alpha": True}).build(env)
    assert default.target_entropy == -2.0 and default.log_alpha.shape == (1,)  # SAC's -|A|, one temperature
    joint = spec.make_config({"auto_alpha": True, "target_entropy": [-3.0, -1.0]}).build(env)
    assert joint.target_entropy == -4.0 and joint.log_alpha.shape == (1,)
    per = spec.make_config({"auto_alpha": True, "alpha_per_dim": True}).build(env)
    assert per.target_entropy.tolist() == [-1.0, -1.0] and per.log_alpha.shape == (1, 2)


def _batch(n_agents, n_obs, n_act, b, gen):
    obs = torch.randn(b, n_agents, n_obs, generator=gen) * 3 + 1
    return {"obs": obs, "action": torch.rand(b, n_agents, n_act, generator=gen),
            "reward": -torch.rand(b, n_agents, generator=gen) * 10,
            "next_obs": obs + 0.1 * torch.randn(b, n_agents, n_obs, generator=gen),
            "terminated": torch.zeros(b, n_agents)}


def test_per_dimension_temperatures_each_follow_their_own_dimensions_entropy(data_dir):
    """An actor with a narrow hvac Gaussian (entropy about -5.6 nats) and a wide battery one (about
    0.68, the maximum): with each target -1, the hvac temperature must rise and the battery's fall,
    each by one Adam step (lr 3e-4), and the logged per-dimension entropies read the hand-worked
    values. One joint temperature sees only their sum (about -4.9 < -2) and rises."""
    env = _env("isac")
    logs = {}
    for per_dim in (True, False):
        torch.manual_seed(0)
        lean = registry.get("isac").make_config({"auto_alpha": True, "alpha_per_dim": per_dim}).build(env)
        a, o, u = lean.n_agents, lean.n_obs, lean.n_act
        gen = torch.Generator().manual_seed(2)
        lean.normalizer.fit(torch.randn(50, a, o, generator=gen))
        with torch.no_grad():
            w, b = lean.actor[-2], lean.actor[-1]  # output layer: (S, A, hidden, 2U), (S, A, 1, 2U)
            w.zero_()
            b[..., :u] = 0.0  # loc 0
            b[..., u] = -20.0  # hvac's raw scale: the floor 0.01
            b[..., u + 1] = 0.0  # battery's: scale 1
        logs[per_dim] = lean.update({k: v[None] for k, v in _batch(a, o, u, 1024, gen).items()})[0], lean
    got, lean = logs[True]
    # hvac: a Gaussian of std 0.5 * 0.01 in action units (tanh near-linear): 1.419 + ln(0.005)
    assert got["entropy_hvac"] == pytest.approx(0.5 * math.log(2 * math.pi * math.e) + math.log(0.005), abs=0.05)
    assert got["entropy_battery"] == pytest.approx(0.68, abs=0.05)  # tanh(N(0, 1)): 0.68 nats (near the 0.684 top)
    assert got["entropy"] == pytest.approx(got["entropy_hvac"] + got["entropy_battery"], abs=1e-5)
    step = 3e-4  # Adam's first step moves each log-temperature by lr against its gradient's sign
    assert math.log(got["alpha_hvac"] / 0.2) == pytest.approx(step, rel=1e-3)
    assert math.log(got["alpha_battery"] / 0.2) == pytest.approx(-step, rel=1e-3)
    assert "alpha" not in got
    joint, _ = logs[False]
    assert math.log(joint["alpha"] / 0.2) == pytest.approx(step, rel=1e-3) and "alpha_hvac" not in joint
    # The temperatures are saved with the policy and reload.
    fresh = registry.get("isac").make_config({"auto_alpha": True, "alpha_per_dim": True}).build(env)
    fresh.load_module_states(lean.seed_states(0))
    torch.testing.assert_close(fresh.log_alpha, lean.log_alpha.detach(), rtol=0, atol=0)


def test_equal_per_dimension_temperatures_update_as_the_joint_one(data_dir):
    """While every dimension's temperature is the same, the actor and critic losses and steps are the
    joint temperature's: sum_u alpha log pi_u = alpha log pi."""
    env = _env("isac")
    runs = []
    for per_dim in (False, True):
        torch.manual_seed(0)
        lean = registry.get("isac").make_config({"auto_alpha": True, "alpha_per_dim": per_dim}).build(env)
        gen = torch.Generator().manual_seed(1)
        lean.normalizer.fit(torch.randn(50, lean.n_agents, lean.n_obs, generator=gen) * 2 + 1)
        lean.generators = [torch.Generator().manual_seed(9)]
        out = lean.update({k: v[None] for k, v in _batch(lean.n_agents, lean.n_obs, lean.n_act, 256, gen).items()})[0]
        runs.append((out, [p.detach().clone() for p in lean.actor + lean.critic]))
    (joint, pj), (per, pp) = runs
    for key in ("loss_qvalue", "loss_actor", "entropy"):
        assert per[key] == pytest.approx(joint[key], rel=1e-5, abs=1e-6), key
    for p, q in zip(pj, pp):
        torch.testing.assert_close(p, q, rtol=0, atol=1e-6)


# -- a trained policy's actions moved ---------------------------------------------------------------

def _fixed_observations(env):
    """The local observations (T, A, O) of one uniform-random episode on the train period (seed 7)."""
    obs = []
    run_episode(env, random_policy(env, 7), on_step=lambda t: obs.append(t.obs))
    return torch.stack(obs)


def _trained_moves(name, options=None):
    """(the learner trained at the smoke budget on vermont3 seed 0, its mean |deterministic action
    change| on the fixed states from its own initial networks, the same between two initial
    networks), each per dimension (hvac, battery), under the trained normaliser."""
    cfg = registry.get(name).make_config(options)
    env = _env(name, options)
    trained = cfg.build(env)
    trained.fit(env, budget=get_budget("smoke"), seed=0)
    initial = []
    for seed in (0, 1):  # what `begin` draws for seed 0 (the trained one's start), and another start
        net = cfg.build(env)
        net._init_params([torch.Generator().manual_seed(seed)])
        net.normalizer.load_state_dict(trained.normalizer.state_dict())
        initial.append(net)
    obs = _fixed_observations(env)
    start = initial[0].actions(obs)
    return (trained, np.abs(trained.actions(obs) - start).mean((0, 1)),
            np.abs(initial[1].actions(obs) - start).mean((0, 1)))


# Measured (vermont3, smoke budget, seed 0, 2 cores): mean |trained - initial| deterministic action
# on the 48 x 3 fixed states, (hvac, battery); the spread is |initial(seed 0) - initial(seed 1)|,
# what a different random initialisation alone gives, (0.073, 0.133).
#   this test's options, from alpha 0.05:                          (0.153, 0.361)
#   the same, from the SPEC's alpha 0.2:                           (0.060, 0.235)
#   the SPEC's I-SAC (fixed alpha 0.2, hourly noise):              (0.058, 0.198)
# At 0.2 the entropy term keeps the setpoint's mode where a random initialisation put it (its move
# is below the spread); a tuned temperature moves at most lr * steps = 3e-4 * 912 = 0.27 in log
# alpha at this budget, so the starting temperature decides here and the target over a full training.
MOVED = (0.10, 0.20)  # about two thirds of the measured move, above the initial spread on both dimensions
OVER_SPREAD = 1.3  # and at least this many times the spread measured in the test (measured 2.1 and 2.7)


def test_a_trained_isac_with_per_dimension_exploration_moved_its_actions(data_dir):
    """I-SAC with the setpoint's draw held a day, the battery's hourly, and one temperature per
    dimension (from 0.05, targets [-2, -1] nats), trained at the smoke budget on vermont3: its
    deterministic actions on fixed states moved from the same seed's initial networks' (under the
    trained normaliser, so only learning differs) by more than a different initialisation gives."""
    options = {"noise_hold_h": [24, 1], "alpha": 0.05, "auto_alpha": True, "alpha_per_dim": True,
               "target_entropy": [-2.0, -1.0]}
    trained, change, spread = _trained_moves("isac", options)
    assert (change > np.array(MOVED)).all() and (change > OVER_SPREAD * spread).all(), (change, spread)
    last = trained.history[-1]  # each dimension's temperature tuned: its entropy above its target, it fell
    assert last["alpha_hvac"] < 0.05 and last["alpha_battery"] < 0.05
    assert last["entropy_hvac"] > -2.0 and last["entropy_battery"] > -1.0


def test_the_tuned_isac_preset_trained_at_the_smoke_budget_moved_its_actions(data_dir):
    """`isac_tuned` as registered (shared networks, per-dimension temperatures from the SPEC's 0.2,
    targets -1 nats each, difference credit), trained at the smoke budget on vermont3: its
    deterministic actions on fixed states moved from the same seed's initial networks'.
    Measured (2 cores): change (0.160, 0.389) against (0.173, 0.289) between two initialisations
    of the shared networks: from alpha 0.2 the setpoint moves less in 20 vermont3 episodes than a
    different start gives (the test above starts at 0.05), so only the absolute move is held here."""
    _, change, spread = _trained_moves("isac_tuned")
    assert (change > np.array(MOVED)).all(), (change, spread)
