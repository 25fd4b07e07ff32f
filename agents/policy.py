"""What the TorchRL learners share once trained: the frozen decentralized policy (each building's
actor on its own observation, mode of its squashed Gaussian) and the checkpoint format."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from coordbench.controller import Controller

from .networks import GROUP


@dataclass(frozen=True)
class AgentSpaces:
    n_agents: int
    n_obs: int
    n_act: int
    low: torch.Tensor  # (A, U) action bounds
    high: torch.Tensor


# The district YAML's sizes of a house that networks shared by every house read (`house_features`).
HOUSE_FEATURES = ("floor_area_m2", "battery_kwh", "battery_kw", "pv_kw")


def house_features(env) -> torch.Tensor:
    """Each house's static features (A, F), the input that tells one network shared by every house
    which house it acts for: log(1 + size) of `HOUSE_FEATURES` (m2, kWh, kW, kW), standardised over
    the district's houses (0 where every house has the same)."""
    x = torch.tensor([[math.log1p(float(getattr(b, f))) for f in HOUSE_FEATURES] for b in env.district.buildings],
                     dtype=torch.float32)
    std = x.std(0, unbiased=False)
    return torch.where(std > 1e-6, (x - x.mean(0)) / torch.where(std > 1e-6, std, 1.0), torch.zeros_like(x))


def agent_spaces(env) -> AgentSpaces:
    """The building agents' dimensions (one action per building in central mode, two otherwise)."""
    space = env.action_space(env.building_agents[0])
    n, u = env.n_buildings, space.shape[0]
    return AgentSpaces(n_agents=n, n_obs=env.observation_space(env.building_agents[0]).shape[0], n_act=u,
                       low=torch.as_tensor(space.low).expand(n, u), high=torch.as_tensor(space.high).expand(n, u))


class FrozenPolicy(Controller):
    """Mixin for learners with `actor`, `n_agents`, `_policy_td(obs)`, `cfg`, `history` and
    `_checkpointed()` (the modules whose state makes up the checkpoint)."""

    def reset(self, env) -> None:
        if env.n_buildings != self.n_agents:
            raise ValueError(f"policy trained for {self.n_agents} buildings, env has {env.n_buildings}")
        self.agents = list(env.building_agents)

    def actions(self, obs: torch.Tensor) -> np.ndarray:
        """Deterministic (mode) actions of every agent from raw local observations (A, O) -> (A, U)."""
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            return self.actor(self._policy_td(obs))[(GROUP, "action")].numpy()

    def act(self, observations, infos=None) -> dict:
        act = self.actions(torch.as_tensor(np.stack([observations[a] for a in self.agents]), dtype=torch.float32))
        return {a: act[i] for i, a in enumerate(self.agents)}

    def module_states(self) -> dict:
        """The networks' and normalisers' state dicts (the saved policy; part of a training checkpoint)."""
        return {k: m.state_dict() for k, m in self._checkpointed().items()}

    def load_module_states(self, states: dict) -> None:
        for k, m in self._checkpointed().items():
            m.load_state_dict(states[k])

    def save(self, folder: Path) -> None:
        """checkpoint.pt (networks, optimiser-free), config.json, training.json (return and losses per episode)."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        torch.save(self.module_states(), folder / "checkpoint.pt")
        (folder / "config.json").write_text(json.dumps(asdict(self.cfg), indent=2))
        (folder / "training.json").write_text(json.dumps(self.history, indent=2))

    def load(self, folder: Path) -> None:
        self.load_module_states(torch.load(Path(folder) / "checkpoint.pt", weights_only=True))
