"""Batched networks: many independent MLPs (every agent of every seed trained together) held as
parameter tensors with leading group dimensions, evaluated with one batched matmul per layer,
and the squashed-Gaussian policy head the SAC actors share.

A stack of shape (*groups, n_in, n_out) holds one `nn.Linear`-initialised layer per group;
groups never mix, so each agent's network sees only its own data and gradients, exactly as N
separate networks would, at the cost of one kernel call per layer instead of N.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

# TorchRL's NormalParamExtractor default ("biased_softplus_1.0", lower bound 1e-4): scale =
# softplus(x + bias) + 0.01 with softplus(bias) + 0.01 = 1, so a zero output means unit scale.
SCALE_MIN_VAL, SCALE_LB = 0.01, 1e-4
SCALE_BIAS = math.log(math.expm1(1.0 - SCALE_MIN_VAL))
TANH_LIM = 1.0 - torch.finfo(torch.float32).resolution  # TorchRL's safe tanh keeps actions off the bounds
LOG_SQRT_2PI = 0.5 * math.log(2 * math.pi)


def init_mlp(widths: tuple[int, ...], groups: tuple[int, ...], generator: torch.Generator) -> list[torch.Tensor]:
    """[W0, b0, W1, b1, ...]: W (*groups, n_in, n_out), b (*groups, 1, n_out), drawn like
    `nn.Linear` (uniform in +-1/sqrt(n_in)) from `generator`, leaf tensors that require grad."""
    params = []
    for n_in, n_out in zip(widths[:-1], widths[1:]):
        bound = 1.0 / math.sqrt(n_in)
        for shape in ((*groups, n_in, n_out), (*groups, 1, n_out)):
            p = torch.empty(shape).uniform_(-bound, bound, generator=generator)
            params.append(p.requires_grad_())
    return params


NARROW = 4  # output widths up to this go through `_NarrowLinear` (the critics' 1, the actors' 2|A|)


class _NarrowLinear(torch.autograd.Function):
    """x (G, B, K) @ w (G, K, N) + b (G, 1, N) for a narrow output (N <= NARROW), the same
    products in the operand order CPU BLAS does fast. With N = 1 or 4 and B = 256, K = 128,
    torch's bmm runs at 1-2 GFLOP/s here (2 ms per call for 50 critics), and so does the
    weight gradient x^T g it calls in the backward; as w^T x^T and g^T x they take 0.2-0.5 ms,
    and the input gradient g w^T of a single output is an outer product (an element-wise
    multiply). In all, 8-15 % of an I-SAC update on vermont25 (benchmarks/learner_throughput.py)."""

    @staticmethod
    def forward(x, w, b):
        return torch.bmm(w.transpose(1, 2), x.transpose(1, 2)).transpose(1, 2).contiguous().add_(b)

    @staticmethod
    def setup_context(ctx, inputs, output):
        x, w, _ = inputs
        ctx.save_for_backward(x, w)

    @staticmethod
    def backward(ctx, g):
        x, w = ctx.saved_tensors
        gx = gw = gb = None
        if ctx.needs_input_grad[0]:
            gx = g * w.transpose(1, 2) if w.shape[-1] == 1 else torch.bmm(g, w.transpose(1, 2))
        if ctx.needs_input_grad[1]:
            gw = torch.bmm(g.transpose(1, 2), x).transpose(1, 2)
        if ctx.needs_input_grad[2]:
            gb = g.sum(1, keepdim=True)
        return gx, gw, gb


def mlp(params: list[torch.Tensor], x: torch.Tensor) -> torch.Tensor:
    """x (G, B, n_in) -> (G, B, n_out) through the stack (its group dims flattened to G), ReLU between layers."""
    n = len(params) // 2
    for i in range(n):
        w, b = params[2 * i], params[2 * i + 1]
        w, b = w.reshape(-1, *w.shape[-2:]), b.reshape(-1, 1, b.shape[-1])
        if i == n - 1 and w.shape[-1] <= NARROW:
            return _NarrowLinear.apply(x, w, b)
        # In place on the fresh matmul output: CPU time here is memory traffic and allocation, not
        # arithmetic (baddbmm first copies the broadcast bias into its output; relu allocates again).
        x = torch.bmm(x, w).add_(b)
        if i < n - 1:
            x = x.relu_()
    return x


class TanhGaussian:
    """TorchRL's `TanhNormal` on `NormalParamExtractor` outputs, written out: a = mid + half *
    tanh(u), u ~ N(loc, scale), with the log-density of a (the tanh and affine Jacobians)."""

    def __init__(self, low: torch.Tensor, high: torch.Tensor):
        self.mid, self.half = (high + low) / 2, (high - low) / 2
        self.log_half = torch.log(self.half)

    @staticmethod
    def params(out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc, raw = out.chunk(2, -1)
        return loc, (F.softplus(raw + SCALE_BIAS) + SCALE_MIN_VAL).clamp_min(SCALE_LB)

    def squash(self, u: torch.Tensor) -> torch.Tensor:
        t = torch.tanh(u)
        t = t + (t.clamp(-TANH_LIM, TANH_LIM) - t).detach()  # clamped value, tanh's gradient
        return self.mid + self.half * t

    def mode(self, out: torch.Tensor) -> torch.Tensor:
        """TorchRL's deterministic sample: the squashed mean."""
        return self.squash(self.params(out)[0])

    def rsample_dims(self, out: torch.Tensor, noise: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(action, log-probability of each action dim) for standard-normal `noise` of the action's
        shape; differentiable in `out` (reparametrised). The density factorises over the dims (each
        a_u is mid_u + half_u tanh(u_u) of its own Gaussian), Jacobians included: the joint
        log-probability is the sum over the last axis."""
        loc, scale = self.params(out)
        u = loc + scale * noise
        log_normal = -0.5 * noise.pow(2) - torch.log(scale) - LOG_SQRT_2PI
        log_det = 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u)) + self.log_half
        return self.squash(u), log_normal - log_det

    def rsample(self, out: torch.Tensor, noise: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(action, log-probability summed over the action dims): `rsample_dims`, summed."""
        action, log_prob = self.rsample_dims(out, noise)
        return action, log_prob.sum(-1)
