"""I-SAC: one soft actor-critic learner per building, on its local observation and the shared
district reward (SPEC: gamma 0.99, entropy alpha 0.2 fixed, learning rates 3e-4, batch 256,
replay buffer 1e6). The 25 actors and 2 x 25 critics are batched over the agent dimension
(`agents.networks`), and TorchRL's `SACLoss` trains them all in one backward pass: the agent
dimension is a batch dimension to the loss, so each agent's critic sees only its own data.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.data import Bounded, LazyTensorStorage, ReplayBuffer
from torchrl.data.replay_buffers.samplers import RandomSampler
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import SACLoss, SoftUpdate

from coordbench.checkpoints import rng_state, set_rng_state
from coordbench.registry import register

from .networks import GROUP, Normalizer, agent_mlp, tanh_actor, torch_threads
from .policy import FrozenPolicy, agent_spaces
from .rollout import TrainingProgress, episode_record, random_policy, run_episode


@register("isac", learns=True, on_policy=False, drives=("building",))
@dataclass(frozen=True, kw_only=True)
class ISACConfig:
    """Independent SAC: one learner per building on local observations, shared reward (batched over agents)."""

    gamma: float = 0.99
    alpha: float = 0.2  # entropy temperature (SPEC: fixed); the initial value when auto_alpha
    auto_alpha: bool = False  # tune alpha to a target entropy of -|A| per agent (a variant, not the SPEC's)
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    batch_size: int = 256  # transitions per agent per update
    buffer_size: int = 1_000_000  # transitions; storage is allocated only for what the budget can fill
    hidden: tuple[int, ...] = (128, 128)  # per-agent MLP widths (the SPEC gives none)
    tau: float = 0.005  # target-critic soft-update rate
    updates_per_step: int = 1
    warmup_episodes: int = 1  # uniform random actions; also the observation-normaliser statistics
    update_threads: int = 2  # torch threads for gradient steps (the simulation between them runs on 1)
    hvac_action: str = "heating_curve"  # what the hvac action means (envs/hvac.py); "power" is CityLearn's
    comfort_credit: str = "shared"  # the reward's comfort term (envs/reward.py): "shared" (SPEC) or "own"
    eval_every: int = 10  # episodes between scores of the frozen policy on the training period (0: never)

    def build(self, env) -> "ISAC":
        return ISAC(self, env)


# Variants: each changes one thing of the SPEC's protocol and says so. Not in the default
# leaderboard (name them with --controllers).
@register("isac_auto_alpha", learns=True, on_policy=False, drives=("building",), in_leaderboard=False)
@dataclass(frozen=True, kw_only=True)
class ISACAutoAlphaConfig(ISACConfig):
    """I-SAC variant: entropy temperature auto-tuned (target entropy -|A| per agent) instead of fixed at 0.2."""

    auto_alpha: bool = True


@register("isac_own_comfort", learns=True, on_policy=False, drives=("building",), in_leaderboard=False)
@dataclass(frozen=True, kw_only=True)
class ISACOwnComfortConfig(ISACConfig):
    """I-SAC variant: per-agent reward, the shared tracking term plus the agent's own house's comfort term."""

    comfort_credit: str = "own"


class ISAC(FrozenPolicy):
    def __init__(self, cfg: ISACConfig, env):
        self.cfg = cfg
        sp = agent_spaces(env)
        self.n_agents, self.n_obs, self.n_act = sp.n_agents, sp.n_obs, sp.n_act
        low, high = sp.low, sp.high
        self.spec = Bounded(low=low, high=high, shape=(self.n_agents, self.n_act))
        self.normalizer = Normalizer(self.n_agents, self.n_obs)
        self.actor = tanh_actor(self.n_obs, self.n_act, self.n_agents, cfg.hidden, low, high)
        cat = TensorDictModule(lambda o, a: torch.cat([o, a], -1), in_keys=[(GROUP, "observation"), (GROUP, "action")],
                               out_keys=[(GROUP, "obs_action")])
        q_net = agent_mlp(self.n_obs + self.n_act, 1, self.n_agents, cfg.hidden)
        self.qvalue = TensorDictSequential(cat, TensorDictModule(q_net, in_keys=[(GROUP, "obs_action")],
                                                                 out_keys=[(GROUP, "state_action_value")]))
        # One temperature for all agents: with auto_alpha it is tuned on the agents' mean entropy.
        self.loss = SACLoss(self.actor, self.qvalue, num_qvalue_nets=2, alpha_init=cfg.alpha,
                            fixed_alpha=not cfg.auto_alpha, target_entropy=-float(self.n_act),
                            action_spec=self.spec, delay_qvalue=True)
        self.loss.set_keys(state_action_value=(GROUP, "state_action_value"), action=(GROUP, "action"),
                           reward=(GROUP, "reward"), done=(GROUP, "done"), terminated=(GROUP, "terminated"),
                           log_prob=(GROUP, "action_log_prob"))
        self.loss.make_value_estimator(gamma=cfg.gamma)
        self.target_update = SoftUpdate(self.loss, tau=cfg.tau)
        self.actor_opt = torch.optim.Adam(self.loss.actor_network_params.flatten_keys().values(), lr=cfg.actor_lr)
        self.critic_opt = torch.optim.Adam(self.loss.qvalue_network_params.flatten_keys().values(), lr=cfg.critic_lr)
        self.alpha_opt = torch.optim.Adam([self.loss.log_alpha], lr=cfg.actor_lr) if cfg.auto_alpha else None
        self.history: list[dict] = []

    # -- training --------------------------------------------------------------------------

    def update(self, batch: TensorDict) -> dict:
        """One gradient step of every agent's actor and both critics on `batch` (B, A, ...) of raw observations."""
        batch = batch.clone(False)
        for key in ((GROUP, "observation"), ("next", GROUP, "observation")):
            batch[key] = self.normalizer(batch[key])
        with torch_threads(self.cfg.update_threads):
            out = self.loss(batch)
            opts = [self.critic_opt, self.actor_opt] + ([self.alpha_opt] if self.alpha_opt else [])
            for opt in opts:
                opt.zero_grad()
            total = out["loss_qvalue"] + out["loss_actor"]
            if self.alpha_opt:
                total = total + out["loss_alpha"]
            total.backward()
            for opt in opts:
                opt.step()
            self.target_update.step()
        losses = {"loss_qvalue": out["loss_qvalue"].item(), "loss_actor": out["loss_actor"].item()}
        if self.alpha_opt:
            losses["alpha"] = out["alpha"].item()
        return losses

    def _transition_td(self, tr) -> TensorDict:
        a = self.n_agents
        done = torch.full((a, 1), tr.done)
        return TensorDict({(GROUP, "observation"): tr.obs, (GROUP, "action"): tr.action,
                           ("next", GROUP, "observation"): tr.next_obs,
                           ("next", GROUP, "reward"): tr.reward.reshape(a, 1),
                           ("next", GROUP, "done"): done, ("next", GROUP, "terminated"): done.clone()}, batch_size=[])

    def fit(self, env, budget, seed: int = 0, partner=None, checkpoint=None) -> None:
        """Train on env (the train period) for `budget.train_steps` env steps, whole episodes.
        `checkpoint` (coordbench.checkpoints.TrainingCheckpoint): resume from it, save to it."""
        torch.manual_seed(seed)
        steps = max(budget.train_steps, env.window.steps)
        buffer = ReplayBuffer(storage=LazyTensorStorage(min(self.cfg.buffer_size, steps + env.window.steps)),
                              sampler=RandomSampler(), batch_size=self.cfg.batch_size)
        done_steps, episode, last = 0, 0, {}
        warm = []
        saved = checkpoint.load() if checkpoint is not None else None
        if saved is not None:
            self.load_module_states(saved["modules"])
            self.actor_opt.load_state_dict(saved["actor_opt"])
            self.critic_opt.load_state_dict(saved["critic_opt"])
            if self.alpha_opt:
                self.alpha_opt.load_state_dict(saved["alpha_opt"])
            buffer.load_state_dict(saved["buffer"])
            self.history, warm = saved["history"], saved["warm"]
            done_steps, episode, last = saved["done_steps"], saved["episode"], saved["last"]
            set_rng_state(saved["rng"])
        progress = TrainingProgress("isac", total=steps, done=done_steps, history=self.history)

        def on_step(tr):
            nonlocal done_steps, last
            buffer.add(self._transition_td(tr))
            done_steps += 1
            progress.step()
            if episode < self.cfg.warmup_episodes:
                warm.append(tr.obs)
                return
            for _ in range(self.cfg.updates_per_step):
                last = self.update(buffer.sample())

        while done_steps < steps:
            if episode < self.cfg.warmup_episodes:
                policy = random_policy(env, seed + episode)
            else:
                policy = self._sampling_policy()
            stats = {}
            ret = run_episode(env, policy, partner=partner, on_step=on_step, stats=stats)
            if episode == self.cfg.warmup_episodes - 1:
                self.normalizer.fit(torch.stack(warm))
            self.history.append(episode_record(episode, ret, stats, last, env=env, policy=self.actions, partner=partner,
                                               eval_every=self.cfg.eval_every))
            progress.episode(episode, ret, last)
            episode += 1
            if checkpoint is not None and done_steps < steps and checkpoint.due():
                checkpoint.save({"modules": self.module_states(),
                                 "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
                                 "alpha_opt": self.alpha_opt.state_dict() if self.alpha_opt else None,
                                 "buffer": buffer.state_dict(), "history": self.history, "warm": warm,
                                 "done_steps": done_steps, "episode": episode, "last": last, "rng": rng_state()})
        progress.close()

    def _sampling_policy(self):
        def policy(obs):
            with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
                return self.actor(self._policy_td(obs))[(GROUP, "action")].numpy()

        return policy

    def _policy_td(self, obs: torch.Tensor) -> TensorDict:
        return TensorDict({(GROUP, "observation"): self.normalizer(obs)}, batch_size=obs.shape[:-2])

    def _checkpointed(self) -> dict:
        return {"loss": self.loss, "normalizer": self.normalizer}
