"""TorchRL's own SAC update over the same networks as `agents.isac`: the reference the lean update
is held to (tests/test_lean_updates.py: same losses and parameters after one update, to 1e-5)
and timed against (benchmarks/learner_throughput.py). Not used in training.

`TorchRLSAC.from_lean(learner)` copies a one-seed I-SAC's actor, critics and target critics into
TorchRL modules (`MultiAgentMLP` per agent, `TanhNormal` policy, `SACLoss` v2 with
`SoftUpdate` and two Adam optimisers): the update coordbench ran before the lean one.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.data import Bounded
from torchrl.objectives import SACLoss, SoftUpdate

from .networks import GROUP, agent_mlp, tanh_actor


def _copy_mlp(dst_params, stack: list[torch.Tensor]) -> None:
    """Lean layers [W (A, in, out), b (A, 1, out), ...] into a MultiAgentMLP's params (A, out, in), (A, out)."""
    linear = sorted({k.split(".")[0] for k in dst_params.flatten_keys().keys()}, key=int)
    with torch.no_grad():
        for j, name in enumerate(linear):
            dst_params[name]["weight"].copy_(stack[2 * j].transpose(-1, -2))
            dst_params[name]["bias"].copy_(stack[2 * j + 1].squeeze(-2))


def reference_batch(raw: dict[str, torch.Tensor], normalizer) -> TensorDict:
    """A lean update's batch of one seed (B, A, ...: raw obs, action, reward, next_obs, terminated)
    as the TensorDict TorchRL's SACLoss reads, observations normalised by `normalizer`."""
    done = raw["terminated"][..., None].bool()
    with torch.no_grad():
        return TensorDict({(GROUP, "observation"): normalizer(raw["obs"]), (GROUP, "action"): raw["action"],
                           ("next", GROUP, "observation"): normalizer(raw["next_obs"]),
                           ("next", GROUP, "reward"): raw["reward"][..., None],
                           ("next", GROUP, "done"): done, ("next", GROUP, "terminated"): done.clone()},
                          batch_size=[raw["obs"].shape[0]])


class TorchRLSAC:
    def __init__(self, cfg, n_agents: int, n_obs: int, n_act: int, low: torch.Tensor, high: torch.Tensor):
        self.cfg = cfg
        self.actor = tanh_actor(n_obs, n_act, n_agents, cfg.hidden, low, high)
        cat = TensorDictModule(lambda o, a: torch.cat([o, a], -1), in_keys=[(GROUP, "observation"), (GROUP, "action")],
                               out_keys=[(GROUP, "obs_action")])
        q_net = agent_mlp(n_obs + n_act, 1, n_agents, cfg.hidden)
        qvalue = TensorDictSequential(cat, TensorDictModule(q_net, in_keys=[(GROUP, "obs_action")],
                                                            out_keys=[(GROUP, "state_action_value")]))
        self.loss = SACLoss(self.actor, qvalue, num_qvalue_nets=2, alpha_init=cfg.alpha, fixed_alpha=not cfg.auto_alpha,
                            target_entropy=-float(n_act), action_spec=Bounded(low=low, high=high, shape=low.shape),
                            delay_qvalue=True)
        self.loss.set_keys(state_action_value=(GROUP, "state_action_value"), action=(GROUP, "action"),
                           reward=(GROUP, "reward"), done=(GROUP, "done"), terminated=(GROUP, "terminated"),
                           log_prob=(GROUP, "action_log_prob"))
        self.loss.make_value_estimator(gamma=cfg.gamma)
        self.target_update = SoftUpdate(self.loss, tau=cfg.tau)
        # the leaf parameters by flat key (the optimisers' own tensors: their .grad is the update's)
        self.leaves = {which: dict(getattr(self.loss, which).flatten_keys().items())
                       for which in ("actor_network_params", "qvalue_network_params")}
        self.actor_opt = torch.optim.Adam(self.leaves["actor_network_params"].values(), lr=cfg.actor_lr)
        self.critic_opt = torch.optim.Adam(self.leaves["qvalue_network_params"].values(), lr=cfg.critic_lr)
        self.alpha_opt = torch.optim.Adam([self.loss.log_alpha], lr=cfg.actor_lr) if cfg.auto_alpha else None

    @classmethod
    def from_lean(cls, learner) -> "TorchRLSAC":
        """The same networks as a one-seed `agents.isac.ISAC` (its seed 0)."""
        ref = cls(learner.cfg, learner.n_agents, learner.n_obs, learner.n_act,
                  learner.dist.mid - learner.dist.half + torch.zeros(learner.n_agents, learner.n_act),
                  learner.dist.mid + learner.dist.half + torch.zeros(learner.n_agents, learner.n_act))
        _copy_mlp(ref.loss.actor_network_params["module"]["0"]["module"]["0"]["params"], [p[0] for p in learner.actor])
        for which, stack in (("qvalue_network_params", learner.critic), ("target_qvalue_network_params",
                                                                           learner.target_critic)):
            params = getattr(ref.loss, which)["module"]["1"]["module"]["params"]
            for c in range(2):
                _copy_mlp(params[c], [p[c, 0] for p in stack])
        with torch.no_grad():
            ref.loss.log_alpha.copy_(learner.log_alpha[0])
        return ref

    def update(self, batch: TensorDict) -> dict:
        """One gradient step on `batch` (B, A, ...) of normalised observations: TorchRL's losses."""
        out = self.loss(batch.clone(False))
        opts = [self.critic_opt, self.actor_opt] + ([self.alpha_opt] if self.alpha_opt else [])
        for opt in opts:
            opt.zero_grad()
        total = out["loss_qvalue"] + out["loss_actor"] + (out["loss_alpha"] if self.alpha_opt else 0.0)
        total.backward()
        for opt in opts:
            opt.step()
        self.target_update.step()
        return {k: float(out[k].detach()) for k in ("loss_qvalue", "loss_actor", "loss_alpha")}

    def stacks(self, grad: bool = False) -> dict[str, list[torch.Tensor]]:
        """The parameters (or, with `grad`, their last gradients) in the lean layout: actor
        [(A, in, out), (A, 1, out), ...], critics (2, A, ...)."""
        def lean(which: str, prefix: str) -> list[torch.Tensor]:
            flat = self.leaves[which] if grad else dict(getattr(self.loss, which).flatten_keys().items())
            names = sorted({k[len(prefix):].split(".")[0] for k in flat if k.startswith(prefix)}, key=int)
            out = []
            for name in names:
                w, b = flat[f"{prefix}{name}.weight"], flat[f"{prefix}{name}.bias"]
                w, b = (w.grad, b.grad) if grad else (w.detach(), b.detach())
                out += [w.transpose(-1, -2), b.unsqueeze(-2)]
            return out

        out = {"actor": lean("actor_network_params", "module.0.module.0.params."),
               "critic": lean("qvalue_network_params", "module.1.module.params.")}
        if not grad:
            out["target_critic"] = lean("target_qvalue_network_params", "module.1.module.params.")
        return out
