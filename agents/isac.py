"""I-SAC: one soft actor-critic learner per building, on its local observation and the shared
district reward (SPEC: gamma 0.99, entropy alpha 0.2 fixed, learning rates 3e-4, batch 256,
replay buffer 1e6).

The update is TorchRL's `SACLoss` (v2: two critics, target critics, no value network, smooth-L1
critic loss, TD(0) targets) written out over stacked parameters (`agents.batched`): the actors of
every agent, and of every seed trained together, are one batched matmul per layer, the 2 x N
critics another, with one fused Adam step and one foreach soft update. That is the same
arithmetic as TorchRL's vmapped loss without its per-call TensorDict and module overhead
(tests/test_lean_updates.py holds it to `SACLoss` at 1e-5; benchmarks/learner_throughput.py
times both). Each seed draws its initial weights, actions, replay batches and noise from its own
generator, so a seed trained beside others learns what it would learn alone.

Exploration per action dimension (variants; the defaults are the SPEC's I-SAC bit for bit). A
building agent's action is (hvac, battery), and the two want different exploration:

- `noise_hold_h` may be one hold per dimension, `[hvac_hours, battery_hours]` (agents/noise.py):
  a setpoint's effect shows over hours, a battery's within the hour.
- `alpha_per_dim` (with `auto_alpha`): one temperature per action dimension, each tuned to that
  dimension's own `target_entropy` (nats, per dimension; default -1 each, SAC's -|A| split
  evenly). The squashed Gaussian's log-probability factorises over dimensions, the tanh and affine
  corrections included (a_u depends on u_u alone), so log pi = sum_u log pi_u and the entropy
  term becomes sum_u alpha_u log pi_u: the actor and the soft target weigh each dimension by its
  own temperature, and temperature u's loss reads dimension u's log-probability only.

Why per dimension, and a target rather than a lower fixed alpha. A tanh-Gaussian's entropy peaks
at a pre-squash std of about 0.87 (ln(half-width) + 0.684 nats at loc 0), which is where I-SAC's
policies sit: when the Q values over one house's action range span about 0.1 (a house's effect
under the shared reward), alpha = 0.2 on entropy differences of order a nat outweighs the return,
and the mode stays within 0.1 of the middle (issue 47). A fixed alpha trades entropy against
return at one exchange rate, and the right rate depends on each dimension's Q scale, which
differs between the setpoint and the battery and changes as the critic learns. SAC's tuned
temperature (Haarnoja et al. 2018) fixes the entropy instead: alpha falls until the policy's
entropy reaches the target, whatever the Q scale, so a target below the maximum lets a policy
commit. One temperature on the joint entropy holds only the sum: the battery, whose Q is steep
within the hour, can narrow far below its share while the setpoint stays at its maximum entropy
and the joint target is still met. One temperature per dimension holds each dimension's entropy
to its own target (as hybrid-action SAC gives its discrete and continuous parts a temperature
each, Delalleau et al. 2019), so the setpoint commits at its target whatever the battery does. A
target in nats is of the action itself (the log-probability includes the affine Jacobian), so it
reads the same on every dimension: -1 nats is an action std of about 0.09 (a Gaussian's
1.419 + ln std; 0.36 K of setpoint in the `setpoint` meaning), -2 about 0.033. A target above a
dimension's maximum (ln(half-width) + 0.684: -0.01 for hvac on [0, 1], 0.68 for the battery on
[-1, 1]) is unreachable, its temperature would grow without bound, and is refused.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from coordbench.registry import register
from coordbench.text import shown

from coordbench.envs.core import check_observe_loop
from coordbench.envs.hvac import DEFAULT_HVAC_ACTION
from coordbench.envs.reward import RewardConfig, margins
from coordbench.envs.threads import torch_threads

from .networks import Normalizer, keep_freed_memory, scale_floor
from .noise import ACTION_DIMS, HeldNoise, check_hold, dim_names
from .policy import FrozenPolicy, agent_spaces, house_features
from .replay import Replay, house_transitions
from .rollout import random_policy
from .batched import TanhGaussian, init_mlp, mlp
from .training import Learner, check_keep_best, check_spread, cloned, randomised_reference_options


MAX_WIDTH, MAX_LAYERS = 4096, 8  # a layer's width and the layers of a learner's MLPs (memory, not taste)
MAX_BATCH = 65536  # transitions per agent per update
MAX_THREADS = 256  # torch threads for the updates
# The most entropy a squashed Gaussian mid + half tanh(N(loc, std)) has, less ln(half): 0.6836 nats,
# at loc 0 and std 0.874 (by quadrature; tests/test_exploration.py). A target above it is unreachable.
TANH_MAX_ENTROPY = 0.6836


def check_count(owner: str, name: str, value, low: int = 1, high: int | None = None) -> None:
    """A one-line error unless `value` is a whole number in [low, high]."""
    if not isinstance(value, int) or isinstance(value, bool) or value < low or (high is not None and value > high):
        bound = f"at least {low}" if high is None else f"in [{low}, {high}]"
        raise ValueError(f"{owner}: {name} must be a whole number {bound}, got {shown(value)}")


def check_number(owner: str, name: str, value, low: float, high: float = math.inf, *, low_open: bool = False) -> None:
    """A one-line error unless `value` is a finite number in [low, high] ((low, high] with `low_open`)."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and \
        (value > low if low_open else value >= low) and value <= high
    if not ok:
        bound = ("above " if low_open else "at least ") + f"{low:g}" + ("" if high == math.inf else f" and at most {high:g}")
        raise ValueError(f"{owner}: {name} must be a finite number {bound}, got {shown(value)}")


def check_widths(owner: str, hidden) -> None:
    """A one-line error unless `hidden` is a list of at most MAX_LAYERS widths, whole numbers in [1, MAX_WIDTH]."""
    if not (isinstance(hidden, (list, tuple)) and len(hidden) <= MAX_LAYERS and
            all(isinstance(w, int) and not isinstance(w, bool) and 1 <= w <= MAX_WIDTH for w in hidden)):
        raise ValueError(f"{owner}: hidden must be a list of at most {MAX_LAYERS} layer widths, each a whole number "
                         f"in [1, {MAX_WIDTH}], got {shown(hidden)}")


def check_target_entropy(value, n_dims: int | None = None, half: torch.Tensor | None = None) -> None:
    """A one-line error unless `value` is None, a finite number of nats or a list of them, one per
    action dimension (`n_dims` when given, else 1 to len(ACTION_DIMS)); with the dimensions'
    half-widths `half`, each target must be reachable (at most ln(half) + TANH_MAX_ENTROPY)."""
    if value is None:
        return

    def finite(v) -> bool:
        try:
            return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        except OverflowError:  # an int beyond any float
            return False
    listed = isinstance(value, (list, tuple))
    if not (finite(value) or (listed and value and all(map(finite, value)))):
        raise ValueError(f"isac: target_entropy must be null, a finite number (nats per action dimension) or a list "
                         f"of them, one per action dimension {list(ACTION_DIMS)}, got {shown(value)}")
    if listed and len(value) not in ((n_dims,) if n_dims is not None else range(1, len(ACTION_DIMS) + 1)):
        names = list(dim_names(n_dims) if n_dims is not None else ACTION_DIMS)
        raise ValueError(f"isac: target_entropy {shown(value)} has {len(value)} "
                         f"{'entry' if len(value) == 1 else 'entries'}; give one per action dimension "
                         f"of a building agent here, {names}")
    if half is not None:
        targets = list(value) if listed else [value] * len(half)
        for name, t, h in zip(dim_names(len(half)), targets, half.tolist()):
            top = math.log(h) + TANH_MAX_ENTROPY
            if t > top:
                raise ValueError(f"isac: target_entropy {t:g} for {name} is above the most entropy a squashed Gaussian "
                                 f"on its range (half-width {h:g}) has, {top:.3f} nats: its temperature would grow "
                                 "without bound")


@register("isac", learns=True, on_policy=False, drives=("building",), seeds_together=True)
@dataclass(frozen=True, kw_only=True)
class ISACConfig:
    """Independent SAC: one learner per building on local observations, shared reward (batched over agents)."""

    gamma: float = 0.99
    alpha: float = 0.2  # entropy temperature (SPEC: fixed); the initial value when auto_alpha
    auto_alpha: bool = False  # tune alpha to a target entropy of -|A| per agent (a variant, not the SPEC's)
    # With auto_alpha: the target entropy per action dimension [hvac, battery], nats of the action (a
    # number: the same for each); None: SAC's -1 per dimension. One temperature tunes their sum.
    target_entropy: float | tuple[float, ...] | None = None
    # With auto_alpha: one temperature per action dimension, each tuned to its dimension's target
    # on its own log-probability term (module docstring); False: one on the joint log-probability.
    alpha_per_dim: bool = False
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    batch_size: int = 256  # transitions per agent per update
    buffer_size: int = 1_000_000  # transitions; storage is allocated only for what the budget can fill
    hidden: tuple[int, ...] = (128, 128)  # per-agent MLP widths (the SPEC gives none)
    tau: float = 0.005  # target-critic soft-update rate
    updates_per_step: int = 1
    warmup_episodes: int = 1  # uniform random actions; also the observation-normaliser statistics
    update_threads: int = 2  # torch threads for gradient steps (the simulation between them runs on 1)
    hvac_action: str = DEFAULT_HVAC_ACTION  # what the hvac action means (envs/hvac.py); "power" is CityLearn's
    comfort_credit: str = "shared"  # the reward's comfort term (envs/reward.py): "shared" (SPEC) or "own"
    tracking_credit: str = "shared"  # the reward's tracking term (envs/reward.py): "shared" (SPEC), "own" or "difference"
    w_track: float = RewardConfig.w_track  # the reward's tracking weight (envs/reward.py; comfort weighs 1)
    # K inside the comfort band's edges that the reward's comfort term counts from (envs/reward.py):
    # one number for both edges or [low, high]; 0 is the band (the SPEC's)
    comfort_margin_k: float | tuple[float, float] = 0.0
    eval_every: int = 10  # episodes between scores of the frozen policy on the training period (0: never)
    # Each seed keeps its scored policy (every eval_every episodes) of the best protocol return on
    # the training period, not its last (agents/training.py); False: the last, the SPEC's.
    keep_best: bool = False
    # Hours one exploration draw is held (agents/noise.py); 1: a fresh draw every hour (the SPEC's).
    # Or one per action dimension, [hvac, battery] ([hvac] in the central mode), e.g. [24, 1].
    noise_hold_h: int | tuple[int, ...] = 1
    # Training-only: each training day, the warm-up's included, scales r_k by a factor log-uniform
    # in [1/reference_spread, reference_spread] (agents/training.py `randomised_reference_options`),
    # so the reference input varies; 1 is off (the protocol). In the hybrid its battery MPC
    # forecasts the episode's scaled r_k (mpc/forecast.py).
    reference_spread: float = 1.0
    # The env option `observe_loop` (envs/observations.py): each agent's observation ends with its
    # house's setpoint-loop state (the load curve's x); `setpoint` hvac meaning only. Off: the SPEC's.
    observe_loop: bool = False
    # One actor and one pair of critics for every house (parameter sharing) instead of one per
    # house: each house acts on its own observation and its static features (`house_features`);
    # an update samples `batch_size` house-transitions in all, so its cost does not grow with N.
    share_networks: bool = False

    def __post_init__(self):
        if not isinstance(self.share_networks, bool):
            raise ValueError(f"isac: share_networks must be true or false, got {shown(self.share_networks)}")
        check_hold(self.noise_hold_h)
        check_target_entropy(self.target_entropy)
        if not isinstance(self.alpha_per_dim, bool):
            raise ValueError(f"isac: alpha_per_dim must be true or false, got {shown(self.alpha_per_dim)}")
        for name, on in (("target_entropy", self.target_entropy is not None), ("alpha_per_dim", self.alpha_per_dim)):
            if on and not self.auto_alpha:
                raise ValueError(f"isac: {name} needs auto_alpha (with a fixed alpha it changes nothing; a lower "
                                 "fixed temperature is the option alpha)")
        check_spread("isac", "reference_spread", self.reference_spread)
        check_observe_loop(self.observe_loop, self.hvac_action, "isac")
        margins(self.comfort_margin_k)  # refused here, not when the env is built
        check_number("isac", "gamma", self.gamma, 0.0, 1.0, low_open=True)
        check_number("isac", "tau", self.tau, 0.0, 1.0, low_open=True)
        for name in ("alpha", "actor_lr", "critic_lr"):
            check_number("isac", name, getattr(self, name), 0.0, low_open=True)
        check_count("isac", "buffer_size", self.buffer_size)
        check_count("isac", "batch_size", self.batch_size, 1, min(MAX_BATCH, self.buffer_size))
        check_count("isac", "updates_per_step", self.updates_per_step)
        check_count("isac", "warmup_episodes", self.warmup_episodes, 0)
        check_count("isac", "update_threads", self.update_threads, 1, MAX_THREADS)
        check_count("isac", "eval_every", self.eval_every, 0)
        check_keep_best("isac", self.keep_best, self.eval_every)
        check_widths("isac", self.hidden)

    def build(self, env) -> "ISAC":
        return ISAC(self, env)

    def build_seeds(self, envs: list) -> "ISAC":
        """One learner for the seeds trained together, one district copy (env) each."""
        return ISAC(self, envs[0], n_seeds=len(envs))


class ISAC(FrozenPolicy, Learner):
    """`n_seeds` independent I-SAC learners (one per seed trained together) of `n_agents` agents each.

    Parameters are stacked: actor layers (S, A, in, out), critic layers (2, S, A, in, out), with
    A = 1 where the networks are shared (`share_networks`); the normaliser's rows are seed-major
    (S * A), one per house either way."""

    name = "isac"

    def __init__(self, cfg: ISACConfig, env, n_seeds: int = 1):
        keep_freed_memory()
        self.cfg = cfg
        self.eval_every, self.keep_best = cfg.eval_every, cfg.keep_best
        sp = agent_spaces(env)
        self.n_seeds, self.n_agents, self.n_obs, self.n_act = n_seeds, sp.n_agents, sp.n_obs, sp.n_act
        Learner.__init__(self)
        self.dist = TanhGaussian(sp.low[0], sp.high[0])
        self.normalizer = Normalizer(n_seeds * self.n_agents, self.n_obs)
        self._floor = scale_floor(env.observation_names, env.comfort_band)
        check_hold(cfg.noise_hold_h, self.n_act)
        half = self.dist.half.expand(self.n_act)
        check_target_entropy(cfg.target_entropy, self.n_act, half)
        given = cfg.target_entropy
        per_dim = [-1.0] * self.n_act if given is None else (
            list(given) if isinstance(given, (list, tuple)) else [given] * self.n_act)
        # SAC's -|A| (TorchRL's default) on the joint log-probability; per dimension, each one's (U,)
        self.target_entropy = (torch.tensor(per_dim, dtype=torch.float32) if cfg.alpha_per_dim else
                               -float(self.n_act) if cfg.target_entropy is None else float(sum(per_dim)))
        self.dims = dim_names(self.n_act)
        # (A, 1, F) each house's static features, the shared networks' extra input (None: per-house networks)
        self.features = house_features(env)[:, None] if cfg.share_networks else None
        self._init_params([torch.Generator().manual_seed(int(torch.randint(2**62, ())) + i) for i in range(n_seeds)])

    def _init_params(self, generators: list[torch.Generator]) -> None:
        """Fresh networks and optimisers; seed i's weights drawn from generators[i] (actor, then critics)."""
        self.generators = generators
        a = 1 if self.cfg.share_networks else self.n_agents
        n_in = self.n_obs + (0 if self.features is None else self.features.shape[-1])
        actor_w = (n_in, *self.cfg.hidden, 2 * self.n_act)
        critic_w = (n_in + self.n_act, *self.cfg.hidden, 1)
        per_seed = [(init_mlp(actor_w, (a,), g), init_mlp(critic_w, (2, a), g)) for g in generators]
        self.actor = [torch.stack([p[0][j].detach() for p in per_seed]).requires_grad_()
                      for j in range(len(per_seed[0][0]))]
        self.critic = [torch.stack([p[1][j].detach() for p in per_seed], dim=1).requires_grad_()
                       for j in range(len(per_seed[0][1]))]
        self.target_critic = [p.detach().clone() for p in self.critic]
        # one temperature per seed, or per seed and action dimension (alpha_per_dim)
        shape = (self.n_seeds, self.n_act) if self.cfg.alpha_per_dim else (self.n_seeds,)
        self.log_alpha = torch.full(shape, math.log(self.cfg.alpha), requires_grad=self.cfg.auto_alpha)
        fused = {"fused": True} if _fused_adam() else {"foreach": True}
        self.opt = torch.optim.Adam([{"params": self.actor, "lr": self.cfg.actor_lr},
                                     {"params": self.critic, "lr": self.cfg.critic_lr}], **fused)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=self.cfg.actor_lr) if self.cfg.auto_alpha else None

    # -- the update ----------------------------------------------------------------------------

    def _noise(self, shape: tuple[int, ...], agents: int | None = None) -> torch.Tensor:
        """Standard normal noise (S * A, *shape), each seed's from its generator, drawn as (B, A, U)
        like TorchRL's distributions over a (batch, agent) TensorDict (A: `agents`, default every house)."""
        b, u = shape
        a = self.n_agents if agents is None else agents
        z = torch.stack([torch.randn((b, a, u), generator=g) for g in self.generators])
        return z.transpose(1, 2).reshape(-1, b, u)

    def _norm(self, x: torch.Tensor) -> torch.Tensor:
        """Raw observations (S, B, A, O) -> normalised (S * A, B, O)."""
        s, b, a, o = x.shape
        return self.normalizer(x.transpose(0, 1).reshape(b, s * a, o)).transpose(0, 1).contiguous()

    def _with_features(self, x: torch.Tensor) -> torch.Tensor:
        """Normalised observations (S * A, B, O) -> with each house's static features appended where
        the networks are shared (S * A, B, O + F); as they are otherwise."""
        if self.features is None:
            return x
        f = self.features.repeat(x.shape[0] // self.n_agents, 1, 1)  # (S * A, 1, F), seed-major rows
        return torch.cat([x, f.expand(-1, x.shape[1], -1)], -1)

    @staticmethod
    def _net(params: list[torch.Tensor], x: torch.Tensor) -> torch.Tensor:
        """`mlp` with inputs of G groups (G, B, n_in) on P parameter groups, G a multiple of P (one
        shared network serving G / P houses): (G, B, n_out); `mlp` itself where G = P."""
        g, b, _ = x.shape
        p = params[0].numel() // (params[0].shape[-2] * params[0].shape[-1])
        if g == p:
            return mlp(params, x)
        return mlp(params, x.reshape(p, (g // p) * b, -1)).reshape(g, b, -1)

    def _q(self, params: list[torch.Tensor], obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """Both critics of every group: (G, B, O), (G, B, U) -> (2, G, B)."""
        x = torch.cat([obs, act], -1)
        return self._net(params, torch.cat([x, x])).view(2, *obs.shape[:2])

    def losses(self, obs, action, reward, next_obs, terminated) -> dict[str, torch.Tensor]:
        """Per-seed (S,) SAC losses (`loss_*`) and policy entropy on normalised obs (G, B, O),
        actions (G, B, U), reward and terminated (G, B); each is a mean over that seed's agents and
        samples, as SACLoss's over a (batch, agent) TensorDict. Draws the next-state action noise,
        then the actor's. With `alpha_per_dim` the log-probabilities are per action dim (G, B, U),
        each weighed by its dimension's temperature (module docstring)."""
        s, b = self.n_seeds, obs.shape[1]
        agents = obs.shape[0] // s  # 1 where shared networks take a batch of house-transitions
        noise_next = self._noise((b, self.n_act), agents)
        noise = self._noise((b, self.n_act), agents)
        if self.cfg.alpha_per_dim:
            sample = self.dist.rsample_dims
            alpha = self.log_alpha.detach().exp().repeat_interleave(agents, dim=0)[:, None]  # (G, 1, U)
            weighed = lambda lp: (alpha * lp).sum(-1)  # noqa: E731 - sum_u alpha_u log pi_u: (G, B)
        else:
            sample = self.dist.rsample
            alpha = self.log_alpha.detach().exp().repeat_interleave(agents)[:, None]  # (G, 1)
            weighed = lambda lp: alpha * lp  # noqa: E731
        with torch.no_grad():
            a2, logp2 = sample(self._net(self.actor, next_obs), noise_next)
            v2 = (self._q(self.target_critic, next_obs, a2) - weighed(logp2)).min(0).values
            target = reward + self.cfg.gamma * (1.0 - terminated) * v2
        q = self._q(self.critic, obs, action)
        loss_q = F.smooth_l1_loss(q, target.expand_as(q), reduction="none").sum(0).view(s, -1).mean(1)
        a_pi, logp = sample(self._net(self.actor, obs), noise)
        q_pi = self._q([p.detach() for p in self.critic], obs, a_pi).min(0).values
        out = {"loss_qvalue": loss_q, "loss_actor": (weighed(logp) - q_pi).view(s, -1).mean(1)}
        if self.cfg.alpha_per_dim:  # (always tuned) temperature u on dimension u's log-probability alone
            per = logp.detach().reshape(s, -1, self.n_act)  # (S, A * B, U)
            out["loss_alpha"] = (-self.log_alpha[:, None] * (per + self.target_entropy)).mean(1).sum(-1)
            entropy = -per.mean(1)  # (S, U)
            out.update({f"entropy_{name}": entropy[:, u] for u, name in enumerate(self.dims)})
            out["entropy"] = entropy.sum(-1)
            return out
        if self.alpha_opt is not None:
            out["loss_alpha"] = (-self.log_alpha[:, None] * (logp.detach().view(s, -1) + self.target_entropy)).mean(1)
        # Not a loss: the policy's entropy per agent (nats, summed over its action dims) on the
        # batch's states, -E[log pi(a|s)] from the actor's own samples; SAC holds it near
        # -|A| when alpha is tuned, and a fixed alpha lets it drift.
        out["entropy"] = -logp.detach().view(s, -1).mean(1)
        return out

    def update(self, batch: dict[str, torch.Tensor]) -> list[dict]:
        """One gradient step of every seed's actors and critics on `batch` (S, B, A, ...) of raw
        observations (or, for shared networks, B house-transitions (S, B, ...) with their "house"
        (S, B): `Replay.sample_houses`); returns each seed's losses."""
        if self.features is not None and "house" not in batch:
            batch = self._house_batch(batch)
        with torch_threads(self.cfg.update_threads):
            if self.features is not None:  # shared networks: each transition normalised by its house's row
                s, b = batch["house"].shape
                rows = (torch.arange(s)[:, None] * self.n_agents + batch["house"]).reshape(-1)
                feats = self.features[:, 0][batch["house"]]  # (S, B, F)
                norm = lambda x: torch.cat([self.normalizer(x.reshape(s * b, -1), rows).reshape(s, b, -1), feats], -1)  # noqa: E731
                out = self.losses(norm(batch["obs"]), batch["action"], batch["reward"], norm(batch["next_obs"]),
                                  batch["terminated"])
            else:
                s, b, a = batch["obs"].shape[:3]
                per_agent = {k: batch[k].transpose(1, 2).reshape(s * a, b) for k in ("reward", "terminated")}
                act = batch["action"].transpose(1, 2).reshape(s * a, b, -1)
                out = self.losses(self._norm(batch["obs"]), act, per_agent["reward"], self._norm(batch["next_obs"]),
                                  per_agent["terminated"])
            total = sum(v.sum() for k, v in out.items() if k.startswith("loss_"))
            self.opt.zero_grad(set_to_none=True)
            if self.alpha_opt is not None:
                self.alpha_opt.zero_grad(set_to_none=True)
            total.backward()
            self.opt.step()
            if self.alpha_opt is not None:
                self.alpha_opt.step()
            with torch.no_grad():
                torch._foreach_lerp_(self.target_critic, [p.detach() for p in self.critic], self.cfg.tau)
        values = {k: v.detach().tolist() for k, v in out.items() if k != "loss_alpha"}
        alpha = self.log_alpha.detach().exp()  # after the step (fixed: 0.2 throughout)
        if self.cfg.alpha_per_dim:
            values.update({f"alpha_{name}": alpha[:, u].tolist() for u, name in enumerate(self.dims)})
        else:
            values["alpha"] = alpha.tolist()
        return [{k: v[i] for k, v in values.items()} for i in range(s)]

    def _house_batch(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """A batch of every house (S, B, A, ...) -> B of its house-transitions per seed, each seed's
        own draw: the shared networks' batch (`Replay.sample_houses` draws it from the memory)."""
        b = batch["obs"].shape[1]
        return house_transitions(batch, b, b, self.generators)

    # -- acting --------------------------------------------------------------------------------

    def _actor_out(self, obs: torch.Tensor) -> torch.Tensor:
        """Raw local observations (S, A, O) -> actor outputs (S * A, 1, 2U)."""
        s, a, o = obs.shape
        return self._net(self.actor, self._with_features(self.normalizer(obs.reshape(s * a, o))[:, None]))

    def seed_actions(self, i: int, obs: torch.Tensor) -> np.ndarray:
        """Seed i's deterministic (mode) actions from raw local observations: (A, O) -> (A, U),
        or (B, A, O) -> (B, A, U)."""
        with torch.no_grad():
            a = self.n_agents
            flat = obs.reshape(-1, a, self.n_obs)
            z = self.normalizer(flat, rows=slice(i * a, (i + 1) * a)).transpose(0, 1)  # (A, B, O)
            out = self._net([p[i] for p in self.actor], self._with_features(z))
            return self.dist.mode(out).transpose(0, 1).reshape(*obs.shape[:-1], self.n_act).numpy()

    def input_normalizer(self):
        """Seed 0's observation normaliser, (loc, scale, gain, seen_lo, seen_hi) each (A, O)."""
        return self.normalizer.arrays(slice(0, self.n_agents))

    def actions(self, obs: torch.Tensor) -> np.ndarray:
        """Seed 0's deterministic actions (the policy of a learner of one seed)."""
        return self.seed_actions(0, obs)

    def _sample(self, obs: torch.Tensor, noise: torch.Tensor) -> np.ndarray:
        """Exploration actions of every seed: (S, A, O) and noise (S * A, 1, U) -> (S, A, U)."""
        with torch.no_grad():
            act, _ = self.dist.rsample(self._actor_out(obs), noise)
            return act.reshape(self.n_seeds, self.n_agents, self.n_act).numpy()

    # -- training (the hooks of agents.training.train) -----------------------------------------

    def begin(self, envs: list, seeds: list[int], total_steps: int) -> None:
        """Seed-drawn networks and optimisers, an empty replay memory sized for the budget."""
        self._init_params([torch.Generator().manual_seed(s) for s in seeds])
        self.seeds, self.envs = list(seeds), envs
        a, o, u = self.n_agents, self.n_obs, self.n_act
        self.buffer = Replay(min(self.cfg.buffer_size, total_steps + envs[0].window.steps), self.n_seeds,
                             {"obs": (a, o), "action": (a, u), "reward": (a,), "next_obs": (a, o), "terminated": (a,)})
        self.warm: list[torch.Tensor] = []  # the warm-up's observations: the normaliser's statistics

    def behaviour(self, episode: int):
        """Uniform random actions for the warm-up episodes, then the squashed Gaussians' samples (their
        noise redrawn every `noise_hold_h` hours)."""
        if episode >= self.cfg.warmup_episodes:
            noise = HeldNoise(self.cfg.noise_hold_h, lambda: self._noise((1, self.n_act)))  # one hour's draw
            return lambda obs: self._sample(obs, noise())
        rand = [random_policy(env, s + episode) for env, s in zip(self.envs, self.seeds)]
        return lambda obs: np.stack([r(ob) for r, ob in zip(rand, obs)])

    def reset_options(self, episode: int) -> list[dict] | None:
        return randomised_reference_options(self.seeds, episode, 1, self.envs[0].window.steps,
                                            self.cfg.reference_spread)

    def observe(self, tr, episode: int) -> list[dict] | None:
        self.buffer.add(obs=tr.obs, action=tr.action, reward=tr.reward, next_obs=tr.next_obs,
                        terminated=torch.full((self.n_seeds, self.n_agents), float(tr.done)))
        self.normalizer.see(tr.obs)  # (S, A, O): rows seed-major, as the normaliser's
        if episode < self.cfg.warmup_episodes:
            self.warm.append(tr.obs)
            return None
        out = None
        for _ in range(self.cfg.updates_per_step):
            sample = self.buffer.sample(self.cfg.batch_size, self.generators) if self.features is None else \
                self.buffer.sample_houses(self.cfg.batch_size, self.generators)
            out = self.update(sample)
        return out

    def end_episode(self, episode: int, done_steps: int, total_steps: int) -> None:
        if episode == self.cfg.warmup_episodes - 1:
            w = torch.stack(self.warm)  # (T, S, A, O)
            self.normalizer.fit(w.reshape(w.shape[0], -1, self.n_obs), self._floor)

    def training_state(self) -> dict:
        return {"modules": self.module_states(), "opt": self.opt.state_dict(),
                "alpha_opt": self.alpha_opt.state_dict() if self.alpha_opt else None,
                "buffer": self.buffer.state_dict(), "generators": [g.get_state() for g in self.generators],
                "warm": self.warm}

    def load_training_state(self, state: dict) -> None:
        self.load_module_states(state["modules"])
        self.opt.load_state_dict(state["opt"])
        if self.alpha_opt:
            self.alpha_opt.load_state_dict(state["alpha_opt"])
        self.buffer.load_state_dict(state["buffer"])
        for g, saved in zip(self.generators, state["generators"]):
            g.set_state(saved)
        self.warm = state["warm"]

    # -- saved state ---------------------------------------------------------------------------

    def module_states(self) -> dict:
        """Networks (every seed's), target critics, temperature and normaliser: the saved policy."""
        return {"actor": [p.detach().clone() for p in self.actor], "critic": [p.detach().clone() for p in self.critic],
                "target_critic": [p.clone() for p in self.target_critic], "log_alpha": self.log_alpha.detach().clone(),
                "normalizer": self.normalizer.state_dict()}

    def load_module_states(self, states: dict) -> None:
        with torch.no_grad():
            for key in ("actor", "critic", "target_critic"):
                for p, v in zip(getattr(self, key), states[key]):
                    p.copy_(v)
            self.log_alpha.copy_(states["log_alpha"])
        self.normalizer.load_state_dict(states["normalizer"])

    def seed_states(self, i: int) -> dict:
        """Seed i's part of `module_states`, in the format of a learner trained alone."""
        a = self.n_agents
        full = self.module_states()
        return {"actor": [p[i:i + 1] for p in full["actor"]], "critic": [p[:, i:i + 1] for p in full["critic"]],
                "target_critic": [p[:, i:i + 1] for p in full["target_critic"]],
                "log_alpha": full["log_alpha"][i:i + 1],
                "normalizer": {k: v[i * a:(i + 1) * a] for k, v in full["normalizer"].items()}}

    def seed_snapshot(self, i: int) -> dict:
        return cloned(self.seed_states(i))

    def load_seed_snapshot(self, i: int, snapshot: dict) -> None:
        """Put `seed_states(i)`'s format back into seed i's slice of the stacked parameters."""
        a = self.n_agents
        with torch.no_grad():
            for p, v in zip(self.actor, snapshot["actor"]):
                p[i:i + 1].copy_(v)
            for key in ("critic", "target_critic"):
                for p, v in zip(getattr(self, key), snapshot[key]):
                    p[:, i:i + 1].copy_(v)
            self.log_alpha[i:i + 1].copy_(snapshot["log_alpha"])
            for k, v in snapshot["normalizer"].items():
                getattr(self.normalizer, k)[i * a:(i + 1) * a] = v

    def seed_view(self, i: int, env) -> "ISAC":
        """Seed i as a learner of one seed (what the run folder saves and the frozen episodes use)."""
        one = ISAC(self.cfg, env)
        one.load_module_states(self.seed_states(i))
        one.history = self.histories[i]
        return one


@functools.cache
def _fused_adam() -> bool:
    """Whether this torch has the fused CPU Adam (torch >= 2.4)."""
    try:
        torch.optim.Adam([torch.zeros(1, requires_grad=True)], fused=True)
        return True
    except (RuntimeError, TypeError, ValueError):
        return False
