"""The lean I-SAC update (agents/isac.py, stacked parameters) against TorchRL's `SACLoss`
(agents/sac_reference.py) from the same state and batch: same losses, gradients and parameters."""

import math

import numpy as np
import pytest
import torch
from coordbench.agents.isac import ISACConfig
from coordbench.agents.sac_reference import TorchRLSAC, reference_batch
from coordbench.envs import parallel_env


def _batch(n_agents, n_obs, n_act, b, gen):
    obs = torch.randn(b, n_agents, n_obs, generator=gen) * 3 + 1
    done = torch.rand(b, generator=gen) < 0.1
    return {"obs": obs, "action": torch.rand(b, n_agents, n_act, generator=gen),
            "reward": -torch.rand(b, n_agents, generator=gen) * 10,
            "next_obs": obs + 0.1 * torch.randn(b, n_agents, n_obs, generator=gen),
            "terminated": done[:, None].expand(b, n_agents).float()}


@pytest.mark.parametrize("auto_alpha", [False, True])
def test_one_lean_update_equals_torchrl_sacloss(auto_alpha, data_dir):
    env = parallel_env(district="vermont3", period="train")
    torch.manual_seed(0)
    lean = ISACConfig(auto_alpha=auto_alpha).build(env)
    a, o, u = lean.n_agents, lean.n_obs, lean.n_act
    gen = torch.Generator().manual_seed(1)
    lean.normalizer.fit(torch.randn(50, a, o, generator=gen) * 2 + 1)
    ref = TorchRLSAC.from_lean(lean)
    before = {k: [p.clone() for p in v] for k, v in ref.stacks().items()}
    for k, v in before.items():  # the copy is faithful before any update
        for p, q in zip(v, getattr(lean, k)):
            torch.testing.assert_close(p, q.detach()[:, 0] if k != "actor" else q.detach()[0], rtol=0, atol=0)
    for step in range(3):
        raw = _batch(a, o, u, 256, gen)
        td = reference_batch(raw, lean.normalizer)
        torch.manual_seed(100 + step)  # the reference draws its noise from torch's global generator,
        lean.generators = [torch.Generator().manual_seed(100 + step)]  # the lean one from the seed's
        want = ref.update(td)
        got = lean.update({k: v[None] for k, v in raw.items()})[0]
        for key in ("loss_qvalue", "loss_actor"):
            assert got[key] == pytest.approx(want[key], rel=1e-5, abs=1e-6), (step, key)
        grads = ref.stacks(grad=True)
        for key in ("actor", "critic"):
            for g_ref, p in zip(grads[key], getattr(lean, key)):
                g = p.grad[0] if key == "actor" else p.grad[:, 0]
                torch.testing.assert_close(g, g_ref, rtol=1e-4, atol=1e-6)
        params = ref.stacks()
        for key in ("actor", "critic", "target_critic"):
            for p_ref, p in zip(params[key], getattr(lean, key)):
                torch.testing.assert_close(p.detach()[0] if key == "actor" else p.detach()[:, 0], p_ref,
                                           rtol=0, atol=1e-5)
        torch.testing.assert_close(lean.log_alpha.detach()[0], ref.loss.log_alpha.detach(), rtol=0, atol=1e-6)
    # teeth: three updates moved every parameter, and the temperature moved only when tuned
    for key, moved in (("actor", 5e-4), ("critic", 5e-4), ("target_critic", 1e-6)):  # 3 Adam steps of lr 3e-4; tau
        assert all((p - q).abs().max() > moved for p, q in zip(ref.stacks()[key], before[key])), key
    assert (abs(float(lean.log_alpha.detach()[0].exp()) - 0.2) > 1e-5) == auto_alpha


def test_seeds_trained_together_update_like_seeds_alone(data_dir):
    """Two seeds stacked: each seed's update equals a one-seed learner's from the same state."""
    env = parallel_env(district="vermont3", period="train")
    cfg = ISACConfig()
    together = cfg.build_seeds([env, env])
    together._init_params([torch.Generator().manual_seed(s) for s in (3, 4)])
    alone = []
    for i, s in enumerate((3, 4)):
        one = cfg.build(env)
        one._init_params([torch.Generator().manual_seed(s)])
        one.load_module_states(together.seed_states(i))
        alone.append(one)
    gen = torch.Generator().manual_seed(0)
    batches = [_batch(3, together.n_obs, together.n_act, 64, gen) for _ in range(2)]
    got = together.update({k: torch.stack([b[k] for b in batches]) for k in batches[0]})
    for i, one in enumerate(alone):
        want = one.update({k: v[None] for k, v in batches[i].items()})[0]
        assert got[i] == pytest.approx(want, rel=1e-6)
        for key, v in one.seed_states(0).items():
            if key == "normalizer":
                continue
            for p, q in zip(v, together.seed_states(i)[key]):
                torch.testing.assert_close(p, q, rtol=0, atol=1e-7)
    assert got[0]["loss_qvalue"] != got[1]["loss_qvalue"]
    np.testing.assert_array_equal(together.seed_actions(1, batches[1]["obs"][:5]),
                                  together.seed_view(1, env).actions(batches[1]["obs"][:5]))


def test_update_reports_the_policy_entropy_of_a_hand_worked_narrow_gaussian(data_dir):
    """An actor that ignores its input and outputs loc 0 and a small scale s: its squashed policy
    a = mid + half * tanh(u), u ~ N(0, s^2), is nearly Gaussian with std half * s, so its entropy
    per agent is sum over the action dims of 0.5 * ln(2 pi e) + ln(half * s) nats (tanh's
    curvature adds O(s^2)). The update's `entropy` (-mean log pi over the batch) must match it,
    and `alpha` must read the fixed 0.2."""
    env = parallel_env(district="vermont3", period="train")
    torch.manual_seed(0)
    lean = ISACConfig().build(env)
    a, o, u = lean.n_agents, lean.n_obs, lean.n_act
    gen = torch.Generator().manual_seed(2)
    lean.normalizer.fit(torch.randn(50, a, o, generator=gen))
    with torch.no_grad():
        w, b = lean.actor[-2], lean.actor[-1]  # the output layer: (S, A, hidden, 2U), (S, A, 1, 2U)
        w.zero_()
        b[..., :u] = 0.0
        b[..., u:] = -20.0  # the scale's raw output: softplus(-20 + bias) ~ 0, so scale ~ its floor
    _, scale = lean.dist.params(b.detach()[0, 0, 0])
    half = lean.dist.half.expand(u)
    want = float(sum(0.5 * math.log(2 * math.pi * math.e) + math.log(h * s) for h, s in zip(half, scale)))
    got = lean.update({k: v[None] for k, v in _batch(a, o, u, 1024, gen).items()})[0]
    assert got["entropy"] == pytest.approx(want, abs=0.1)  # 1024 x 3 samples: sampling error ~ 0.02
    assert want < -5  # teeth: a sign or Jacobian slip moves it by ln(2) or more, far outside the tolerance
    assert got["alpha"] == pytest.approx(0.2)


@pytest.mark.parametrize("n_out", [1, 2, 4])
def test_narrow_output_layer_has_the_gradients_of_a_plain_matmul(n_out):
    """The narrow output layers' own forward and backward (agents/batched.py) are x @ w + b:
    float64 gradcheck, and the same values as torch's bmm in float32."""
    from coordbench.agents import batched

    gen = torch.Generator().manual_seed(n_out)
    x, w, b = (torch.randn(shape, generator=gen, dtype=torch.float64, requires_grad=True)
               for shape in ((3, 7, 5), (3, 5, n_out), (3, 1, n_out)))
    assert torch.autograd.gradcheck(batched._NarrowLinear.apply, (x, w, b))
    x32, w32, b32 = (t.detach().float().requires_grad_() for t in (x, w, b))
    got = batched.mlp([w32, b32], x32)
    g = torch.randn(got.shape, generator=gen)
    got_grads = torch.autograd.grad(got, (x32, w32, b32), g)
    want = torch.bmm(x32, w32) + b32
    want_grads = torch.autograd.grad(want, (x32, w32, b32), g)
    assert got.is_contiguous() and got.grad_fn.name().startswith("_NarrowLinear")
    torch.testing.assert_close(got, want)
    for a, e in zip(got_grads, want_grads):
        torch.testing.assert_close(a, e)
