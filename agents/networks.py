"""Per-building networks for the TorchRL learners, batched over the agent dimension.

Every building has its own parameters (no sharing: independent learners), but the N networks
are one `MultiAgentMLP` evaluated with `vmap`, so one forward/backward pass serves all agents.
Observations are normalised before they reach a network, with statistics frozen after the
first (random) episode and saved in the checkpoint (inside the networks, the loss modules'
copies of the critics would keep stale statistics).
"""

from __future__ import annotations

import contextlib
import os

import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.modules import MultiAgentMLP, ProbabilisticActor, TanhNormal

GROUP = "agents"  # the TensorDict group of the building agents


@contextlib.contextmanager
def torch_threads(n: int):
    """Run the block on `n` torch threads: gradient steps use both cores, while the simulation
    is kept on one (two threads on two busy cores made CityLearn steps up to 10x slower).
    `COORDBENCH_MAX_THREADS` caps `n`: parallel leaderboard workers set it to share the cores."""
    cap = os.environ.get("COORDBENCH_MAX_THREADS")
    before = torch.get_num_threads()
    torch.set_num_threads(max(1, min(n, int(cap))) if cap else n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


class Normalizer(nn.Module):
    """x -> (x - loc) / scale with per-agent, per-feature statistics (buffers, saved with the model)."""

    def __init__(self, n_agents: int, n_features: int):
        super().__init__()
        self.register_buffer("loc", torch.zeros(n_agents, n_features))
        self.register_buffer("scale", torch.ones(n_agents, n_features))

    def fit(self, x: torch.Tensor) -> None:
        """x: (T, A, F) samples; features that never vary keep scale 1."""
        self.loc.copy_(x.mean(0))
        std = x.std(0)
        self.scale.copy_(torch.where(std > 1e-6, std, torch.ones_like(std)))

    def forward(self, x):
        return (x - self.loc) / self.scale


def agent_mlp(n_in: int, n_out: int, n_agents: int, hidden: tuple[int, ...]) -> MultiAgentMLP:
    return MultiAgentMLP(n_in, n_out, n_agents, centralized=False, share_params=False, depth=len(hidden),
                         num_cells=list(hidden), activation_class=nn.ReLU)


def tanh_actor(n_obs: int, n_act: int, n_agents: int, hidden: tuple[int, ...], low: torch.Tensor,
               high: torch.Tensor) -> ProbabilisticActor:
    """Squashed-Gaussian policy per agent on its (normalised) local observation; actions within [low, high]."""
    net = nn.Sequential(agent_mlp(n_obs, 2 * n_act, n_agents, hidden), NormalParamExtractor())
    module = TensorDictModule(net, in_keys=[(GROUP, "observation")], out_keys=[(GROUP, "loc"), (GROUP, "scale")])
    return ProbabilisticActor(module, in_keys=[(GROUP, "loc"), (GROUP, "scale")], out_keys=[(GROUP, "action")],
                              distribution_class=TanhNormal, distribution_kwargs={"low": low, "high": high},
                              return_log_prob=True, log_prob_key=(GROUP, "action_log_prob"))
