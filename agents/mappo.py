"""MAPPO (centralized training, decentralized execution): one actor per building on its local
observation, one centralized critic V(s) on the district `state()`, the shared reward, GAE and
TorchRL's clipped PPO loss (SPEC: gamma 0.99, lambda 0.95, clip 0.2, learning rate 3e-4,
batch 1024, 10 epochs per update). The actors are batched over the agent dimension; at test
time only the actors run, each on its own observation. Where the SPEC is silent (docs/controllers.md): the
critic learns standardised returns (ValueNorm) and the actors start with a narrow Gaussian.
For large districts, `share_networks` (preset `mappo_shared`) replaces both with one actor and one
per-house critic shared by every house, trained on a sample of the houses (not the SPEC's).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value.functional import generalized_advantage_estimate

from coordbench.registry import register

from coordbench.envs.core import check_observe_loop
from coordbench.envs.hvac import DEFAULT_HVAC_ACTION, LOAD_CURVE_ACTIONS
from coordbench.envs.reward import PER_HOUSE_TRACKING, RewardConfig, margins
from coordbench.envs.threads import torch_threads

from .isac import MAX_THREADS, check_count, check_number, check_widths
from .networks import GROUP, Normalizer, ValueNorm, house_mlp, scale_floor, tanh_actor
from .noise import HeldNoise, check_hold, uniform_hold
from .policy import FrozenPolicy, agent_spaces, house_features
from .rollout import Transition, random_policy, run_episode
from .training import Learner, check_keep_best, check_spread, merged_options, randomised_load_options, randomised_reference_options


@register("mappo", learns=True, on_policy=True, needs_state=True, drives=("building",))
@dataclass(frozen=True, kw_only=True)
class MAPPOConfig:
    """MAPPO: decentralized actors on local observations, centralized critic on the district state."""

    gamma: float = 0.99
    lmbda: float = 0.95  # GAE lambda
    clip: float = 0.2
    lr: float = 3e-4
    batch_steps: int = 1024  # env steps per update (whole episodes, at least this many)
    epochs: int = 10  # passes over each batch
    minibatch_steps: int = 256
    entropy_coeff: float = 0.0
    max_grad_norm: float = 1.0
    hidden: tuple[int, ...] = (128, 128)  # actor and critic MLP widths (the SPEC gives none)
    init_scale: float = 0.1  # the actors' Gaussian std before the tanh at initialisation (TorchRL: 1; docs/controllers.md)
    update_threads: int = 2  # torch threads for gradient steps (the simulation between them runs on 1)
    hvac_action: str = DEFAULT_HVAC_ACTION  # what the hvac action means (envs/hvac.py); "power" is CityLearn's
    comfort_credit: str = "shared"  # the reward's comfort term (envs/reward.py): "shared" (SPEC) or "own"
    tracking_credit: str = "shared"  # the reward's tracking term (envs/reward.py): "shared" (SPEC), "own" or "difference"
    # One actor network for every building (parameter sharing), each on its own observation. The
    # SPEC's MAPPO has decentralized actors; one per building (False) is the protocol here.
    share_actor: bool = False
    # Training-only: each episode scales each house's design load by a factor log-uniform in
    # [1/load_spread, load_spread] (agents/training.py `randomised_load_options`); 1 is off (the
    # protocol). Frozen evaluations, on either period, always see the calibrated loads.
    load_spread: float = 1.0
    # Training-only: each training day (and the normalisers' random warm-up episode) scales r_k
    # by a factor log-uniform in [1/reference_spread, reference_spread] (agents/training.py
    # `randomised_reference_options`), so the reference input varies; 1 is off (the protocol).
    reference_spread: float = 1.0
    # The env option `observe_loop` (envs/observations.py): each actor's observation ends with its
    # house's setpoint-loop state (the load curve's x), and the critic's state with every house's;
    # `setpoint` hvac meaning only. Off: the SPEC's observation.
    observe_loop: bool = False
    w_track: float = RewardConfig.w_track  # the reward's tracking weight (envs/reward.py; comfort weighs 1)
    # K inside the comfort band's edges that the reward's comfort term counts from (envs/reward.py):
    # one number for both edges or [low, high]; 0 is the band (the SPEC's)
    comfort_margin_k: float | tuple[float, float] = 0.0
    eval_every: int = 10  # episodes between scores of the frozen policy on the training period (0: never)
    keep_best: bool = False  # as isac's: keep the scored policy of the best protocol return on the training period
    # District copies collected from together (envs/vector.py, fast backend): one pass gives
    # `copies` episodes in one vector step per hour. 2 keeps the update schedule of 1 (an update
    # every two vermont25 episodes at batch_steps 1024) with episodes side by side, not in turn.
    copies: int = 1
    # The critic learns standardised returns (MAPPO's "ValueNorm", Yu et al. 2022): vermont25's
    # returns are hundreds, and with Adam at lr 3e-4 an unscaled critic's output layer moves about
    # 3e-4 per step, so in 3000 steps it never reaches them (smooth-L1 loss about 50 all run long).
    value_norm: bool = True
    # One actor and one critic for every house (parameter sharing, for large districts; issue 49):
    # a house's actor reads its observation and its static sizes (`house_features`), the critic the
    # same and the district's mean observation in place of the district state, so neither network
    # grows with N; each update (GAE and epochs) reads `houses_per_update` houses drawn at random
    # (all of them where the district has fewer), so its cost does not grow with N either.
    # Not the SPEC's MAPPO (an actor per house, V(s) on the district state).
    share_networks: bool = False
    houses_per_update: int = 25
    # Hours one exploration draw is held (agents/noise.py); 1: each action sampled afresh every
    # hour (the SPEC's). Held, an action is the actor's Gaussian at the held standard-normal draw,
    # scored by its log-probability as any other sample. Or one per action dimension, [hvac, battery]
    # ([hvac] in the central mode), e.g. [24, 1]: the setpoint's draw held a day, the battery's hourly.
    noise_hold_h: int | tuple[int, ...] = 1

    def __post_init__(self):
        check_hold(self.noise_hold_h)
        if not isinstance(self.share_networks, bool):
            raise ValueError(f"mappo: share_networks must be true or false, got {self.share_networks!r}")
        if self.share_networks and self.share_actor:
            raise ValueError("mappo: share_networks already shares the actor (with the house's sizes as input); "
                             "leave share_actor false")
        check_count("mappo", "houses_per_update", self.houses_per_update)
        if not isinstance(self.copies, int) or self.copies < 1:
            raise ValueError(f"mappo: copies must be a positive integer, got {self.copies!r}")
        check_spread("mappo", "load_spread", self.load_spread)
        check_spread("mappo", "reference_spread", self.reference_spread)
        check_observe_loop(self.observe_loop, self.hvac_action, "mappo")
        margins(self.comfort_margin_k)  # refused here, not when the env is built
        check_number("mappo", "gamma", self.gamma, 0.0, 1.0, low_open=True)
        check_number("mappo", "lmbda", self.lmbda, 0.0, 1.0)
        for name in ("clip", "lr", "max_grad_norm", "init_scale"):
            check_number("mappo", name, getattr(self, name), 0.0, low_open=True)
        check_number("mappo", "entropy_coeff", self.entropy_coeff, 0.0)
        for name in ("batch_steps", "epochs", "minibatch_steps"):
            check_count("mappo", name, getattr(self, name))
        check_count("mappo", "update_threads", self.update_threads, 1, MAX_THREADS)
        check_count("mappo", "eval_every", self.eval_every, 0)
        check_keep_best("mappo", self.keep_best, self.eval_every)
        check_widths("mappo", self.hidden)
        if self.load_spread != 1.0 and self.hvac_action not in LOAD_CURVE_ACTIONS:
            raise ValueError("mappo: load_spread scales the load curve's design load; it needs a load-curve "
                             f"hvac_action {list(LOAD_CURVE_ACTIONS)}, not {self.hvac_action!r}")

    def build(self, env) -> "MAPPO":
        return MAPPO(self, env)


class MAPPO(FrozenPolicy, Learner):
    name = "mappo"

    def __init__(self, cfg: MAPPOConfig, env):
        Learner.__init__(self)
        self.cfg = cfg
        self.eval_every, self.keep_best = cfg.eval_every, cfg.keep_best
        self.copies = cfg.copies
        self._steps = env.window.steps  # hours of the training period (the reference's randomisation)
        sp = agent_spaces(env)
        self.n_agents, self.n_obs, self.n_act = sp.n_agents, sp.n_obs, sp.n_act
        check_hold(cfg.noise_hold_h, self.n_act)
        low, high = sp.low, sp.high
        self.obs_norm = Normalizer(self.n_agents, self.n_obs)
        self.state_norm = Normalizer(1, env.state_space.shape[0])
        self._floors = (scale_floor(env.observation_names, env.comfort_band),
                        scale_floor(env.state_names, env.comfort_band))
        # (A, F) each house's static sizes, the shared networks' extra input (None: the SPEC's networks)
        self.features = house_features(env) if cfg.share_networks else None
        if cfg.share_networks:
            self._shared_networks(low, high)
        else:
            self._district_networks(low, high, env.state_space.shape[0])
        self._loss()

    def _district_networks(self, low: torch.Tensor, high: torch.Tensor, n_state: int) -> None:
        """The SPEC's: an actor per house (or one shared, `share_actor`) and V(s) on the district state."""
        cfg, a = self.cfg, self.n_agents
        self.actor = tanh_actor(self.n_obs, self.n_act, self.n_agents, cfg.hidden, low, high, cfg.init_scale,
                                share=cfg.share_actor)
        layers, width = [], n_state
        for h in cfg.hidden:
            layers += [nn.Linear(width, h), nn.Tanh()]
            width = h
        # One value for the team under the shared reward, seen by every agent's advantage; with
        # per-agent comfort or tracking credit, one value per agent (still from the district state).
        self.n_values = a if cfg.comfort_credit == "own" or cfg.tracking_credit in PER_HOUSE_TRACKING else 1
        self.value_norm = ValueNorm(self.n_values, enabled=cfg.value_norm)
        self.critic = TensorDictSequential(
            TensorDictModule(nn.Sequential(*layers, nn.Linear(width, self.n_values)), in_keys=["state"],
                             out_keys=["team_value"]),
            TensorDictModule(lambda v: v.unsqueeze(-1).expand(*v.shape[:-1], a, 1), in_keys=["team_value"],
                             out_keys=[(GROUP, "state_value")]))

    def _shared_networks(self, low: torch.Tensor, high: torch.Tensor) -> None:
        """`share_networks`: one actor on (observation, sizes) and one critic on (observation, sizes,
        district mean observation), each applied to any number of houses; a value per house."""
        cfg, f = self.cfg, self.features.shape[-1]
        self.actor = tanh_actor(self.n_obs + f, self.n_act, None, cfg.hidden, low[0], high[0], cfg.init_scale)
        self.n_values = self.n_agents
        self.value_norm = ValueNorm(1, enabled=cfg.value_norm)  # one scale for the one network's outputs
        self.critic = TensorDictModule(house_mlp(2 * self.n_obs + f, 1, cfg.hidden, nn.Tanh),
                                       in_keys=[(GROUP, "critic_input")], out_keys=[(GROUP, "state_value")])

    def _loss(self) -> None:
        cfg = self.cfg
        self.loss = ClipPPOLoss(self.actor, self.critic, clip_epsilon=cfg.clip, entropy_bonus=cfg.entropy_coeff > 0,
                                entropy_coeff=cfg.entropy_coeff or None,
                                normalize_advantage=True, normalize_advantage_exclude_dims=(-2,))
        self.loss.set_keys(action=(GROUP, "action"), sample_log_prob=(GROUP, "action_log_prob"),
                           advantage=(GROUP, "advantage"), value_target=(GROUP, "value_target"),
                           value=(GROUP, "state_value"))
        self.opt = torch.optim.Adam(self.loss.parameters(), lr=cfg.lr)

    def _actor_input(self, obs: torch.Tensor) -> torch.Tensor:
        """(..., A, O) raw observations -> the actor's input: normalised, with the house's sizes if shared."""
        x = self.obs_norm(obs)
        return x if self.features is None else torch.cat([x, self.features.expand(*x.shape[:-1], -1)], -1)

    def _house_inputs(self, obs: torch.Tensor, pick: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """`share_networks`: (..., A, O) raw observations -> the actor's input (..., K, O + F) and
        the critic's (..., K, 2 O + F) of the houses `pick`: each one's normalised observation and
        sizes, the critic's also the district's mean normalised observation (every house's)."""
        z = self.obs_norm(obs)
        own = torch.cat([z[..., pick, :], self.features[pick].expand(*z.shape[:-2], len(pick), -1)], -1)
        return own, torch.cat([own, z.mean(-2, keepdim=True).expand(*own.shape[:-1], -1)], -1)

    def _policy_td(self, obs: torch.Tensor) -> TensorDict:
        return TensorDict({(GROUP, "observation"): self._actor_input(obs)}, batch_size=obs.shape[:-2])

    def _team_value(self, states: torch.Tensor) -> torch.Tensor:
        """V(s) in reward units (T, V): the critic's standardised output mapped back."""
        with torch.no_grad():
            v = self.critic[0](TensorDict({"state": self.state_norm(states[:, None])[:, 0]},
                                          batch_size=[states.shape[0]]))["team_value"]
            return self.value_norm.denormalize(v)

    def update(self, rollout: list, log_probs: list) -> dict:
        """GAE on the team value, then `epochs` passes of clipped PPO over minibatches of hours.
        `rollout` holds `Transition`s of the C copies (C, A, ...), `log_probs` the behaviour
        policy's (C, A) log-probability of each action; the batch is every (hour, copy)."""
        if self.features is not None:
            return self._shared_update(rollout, log_probs)
        flat = lambda x: x.reshape(-1, *x.shape[2:])  # (T, C, ...) -> (T * C, ...)  # noqa: E731
        obs = flat(torch.stack([t.obs for t in rollout]))
        states = torch.stack([t.state for t in rollout])  # (T, C, S)
        next_states = torch.stack([t.next_state for t in rollout])
        reward = torch.stack([t.reward for t in rollout])[..., :self.n_values]  # (T, C, V): shared reward in column 0
        done = torch.tensor([t.done for t in rollout])[:, None, None].expand(reward.shape)
        # GAE over time (dim -2) for each copy and value head: (C, V, T, 1)
        team = lambda s: self._team_value(flat(s)).reshape(*s.shape[:2], -1)  # noqa: E731
        adv, target = generalized_advantage_estimate(
            self.cfg.gamma, self.cfg.lmbda, *(x.permute(1, 2, 0).unsqueeze(-1) for x in (team(states),
                                                                                         team(next_states), reward,
                                                                                         done, done)))
        adv, target = flat(adv.squeeze(-1).permute(2, 0, 1)), flat(target.squeeze(-1).permute(2, 0, 1))  # (T * C, V)
        self.value_norm.update(target)
        target = self.value_norm.normalize(target)  # what the critic learns (its loss is on this scale)
        a = self.n_agents
        data = TensorDict({(GROUP, "observation"): self.obs_norm(obs),
                           (GROUP, "action"): flat(torch.stack([t.action for t in rollout])),
                           (GROUP, "action_log_prob"): flat(torch.stack(log_probs)),
                           (GROUP, "advantage"): adv.unsqueeze(-1).expand(-1, a, 1),
                           (GROUP, "value_target"): target.unsqueeze(-1).expand(-1, a, 1),
                           "state": self.state_norm(flat(states)[:, None])[:, 0]}, batch_size=[obs.shape[0]])
        with torch_threads(self.cfg.update_threads):
            return self._epochs(data)

    def _shared_update(self, rollout: list, log_probs: list) -> dict:
        """`share_networks`: `update` on `houses_per_update` houses drawn at random (every house where
        the district has fewer): GAE on each drawn house's value from the shared critic, then the
        epochs over (hour, copy) with the drawn houses as the agent dimension."""
        a = self.n_agents
        k = min(a, self.cfg.houses_per_update)
        pick = torch.randperm(a)[:k].sort().values if k < a else torch.arange(a)
        stack = lambda key: torch.stack([getattr(t, key) for t in rollout])  # (T, C, A, ...)  # noqa: E731
        flat = lambda x: x.reshape(-1, *x.shape[2:])  # (T, C, ...) -> (T * C, ...)  # noqa: E731
        obs = stack("obs")
        reward = stack("reward")[..., pick]  # (T, C, K)
        done = torch.tensor([t.done for t in rollout])[:, None, None].expand(reward.shape)
        actor_inputs, inputs = self._house_inputs(obs, pick)  # (T, C, K, O + F), (T, C, K, 2 O + F)
        with torch.no_grad():
            value = lambda x: self.value_norm.denormalize(self.critic.module(x)[..., 0])  # noqa: E731
            adv, target = generalized_advantage_estimate(
                self.cfg.gamma, self.cfg.lmbda,
                *(x.permute(1, 2, 0).unsqueeze(-1) for x in (value(inputs),
                                                             value(self._house_inputs(stack("next_obs"), pick)[1]),
                                                             reward, done, done)))
        adv, target = flat(adv.squeeze(-1).permute(2, 0, 1)), flat(target.squeeze(-1).permute(2, 0, 1))  # (T * C, K)
        self.value_norm.update(target.reshape(-1, 1))
        target = self.value_norm.normalize(target)
        data = TensorDict({(GROUP, "observation"): flat(actor_inputs),
                           (GROUP, "action"): flat(stack("action")[..., pick, :]),
                           (GROUP, "action_log_prob"): flat(torch.stack(log_probs)[..., pick]),
                           (GROUP, "advantage"): adv.unsqueeze(-1), (GROUP, "value_target"): target.unsqueeze(-1),
                           (GROUP, "critic_input"): flat(inputs)}, batch_size=[adv.shape[0]])
        with torch_threads(self.cfg.update_threads):
            return self._epochs(data)

    def _epochs(self, data: TensorDict) -> dict:
        out = {}
        for _ in range(self.cfg.epochs):
            for idx in torch.randperm(data.shape[0]).split(self.cfg.minibatch_steps):
                losses = self.loss(data[idx])
                total = losses["loss_objective"] + losses["loss_critic"] + losses.get("loss_entropy", 0.0)
                self.opt.zero_grad()
                total.backward()
                nn.utils.clip_grad_norm_(self.loss.parameters(), self.cfg.max_grad_norm)
                self.opt.step()
                out = {"loss_objective": losses["loss_objective"].item(), "loss_critic": losses["loss_critic"].item()}
        return out

    # -- training (the hooks of agents.training.train; one seed) ----------------------------------

    def begin(self, envs: list, seeds: list[int], total_steps: int) -> None:
        torch.manual_seed(seeds[0])  # MAPPO draws on torch's global generator (one seed per process)
        self._seed = seeds[0]
        self.rollout: list = []  # Transitions since the last update
        self.log_probs: list = []  # and the behaviour policy's log-probability of each action

    def prepare(self, envs: list, partners: list) -> None:
        """A random episode (not counted in the budget) fixes the normalisers."""
        obs, states = [], []
        # with reference_spread, the warm-up's r_k varies (episode 0's draw) so the normaliser reads it
        warm = randomised_reference_options([self._seed], 0, 1, self._steps, self.cfg.reference_spread)
        run_episode(envs[0], random_policy(envs[0], self._seed), partner=partners[0],
                    on_step=lambda t: (obs.append(t.obs), states.append(t.state)), options=warm and warm[0])
        self.obs_norm.fit(torch.stack(obs), self._floors[0])
        self.state_norm.fit(torch.stack(states)[:, None], self._floors[1])

    def behaviour(self, episode: int):
        if uniform_hold(self.cfg.noise_hold_h) != 1:  # held hours, or one hold per action dimension
            return self._held_behaviour()

        def policy(o):  # (C, A, O) -> (C, A, U)
            with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
                td = self.actor(self._policy_td(o))
            self._last_log_prob = td[(GROUP, "action_log_prob")]  # (C, A)
            return td[(GROUP, "action")].numpy()

        return policy

    def _held_behaviour(self):
        """One episode's exploration with the standard-normal draw held `noise_hold_h` hours (or
        each action dimension's its own hours): the action is the squashed Gaussian's transform of
        loc + scale * draw (torch's global generator), scored by its joint log-probability."""
        noise = HeldNoise(self.cfg.noise_hold_h, lambda shape: torch.randn(shape))

        def policy(o):
            with torch.no_grad():
                dist = self.actor.get_dist(self._policy_td(o))
                base = dist.base_dist
                action = dist.transforms[0](base.mean + base.stddev * noise(base.mean.shape))
                self._last_log_prob = dist.log_prob(action)  # (C, A): as the PPO loss scores it
            return action.numpy()

        return policy

    def observe(self, tr, episode: int) -> None:
        self.rollout.append(tr)  # (C, A, ...) of every copy
        self.obs_norm.see(tr.obs)
        self.log_probs.append(self._last_log_prob)

    def end_episode(self, episode: int, done_steps: int, total_steps: int) -> list[dict] | None:
        """An update once the rollout holds `batch_steps` steps (or the budget is spent)."""
        if len(self.rollout) * self.copies >= self.cfg.batch_steps or done_steps >= total_steps:
            out = self.update(self.rollout, self.log_probs)
            self.rollout, self.log_probs = [], []
            return [out]
        return None

    def seed_actions(self, i: int, obs: torch.Tensor):
        return self.actions(obs)

    def reset_options(self, episode: int) -> list[dict] | None:
        return merged_options(
            randomised_load_options([self._seed], episode, self.copies, self.n_agents, self.cfg.load_spread),
            randomised_reference_options([self._seed], episode, self.copies, self._steps, self.cfg.reference_spread))

    def training_state(self) -> dict:
        return {"modules": self.module_states(), "opt": self.opt.state_dict(),
                "rollout": [vars(t) for t in self.rollout], "log_probs": self.log_probs}

    def load_training_state(self, state: dict) -> None:
        self.load_module_states(state["modules"])
        self.opt.load_state_dict(state["opt"])
        self.rollout = [Transition(**t) for t in state["rollout"]]
        self.log_probs = state["log_probs"]

    def input_normalizer(self):
        """The actors' observation normaliser, (loc, scale, gain, seen_lo, seen_hi) each (A, O)."""
        return self.obs_norm.arrays()

    def _checkpointed(self) -> dict:
        return {"loss": self.loss, "obs_norm": self.obs_norm, "state_norm": self.state_norm,
                "value_norm": self.value_norm}
