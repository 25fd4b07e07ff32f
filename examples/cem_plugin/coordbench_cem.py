"""Independent cross-entropy method (CEM): a one-file coordbench plugin, numpy only.

Each building acts on its own observation through a linear policy on six features
z = [(T_in - 22 degC) / 2 K, T_out / 10 K, hour sin, hour cos, SOC - 0.5, 1]:
hvac = sigmoid(w_h . z) on the env's hvac range ([0, 1] heating, [-1, 0] cooling), battery = tanh(w_b . z). Each building keeps its own Gaussian over its
12 weights. Every training day, each building acts with one sample and the day's shared district
return scores them all; after `population` days the `elite` best days refit every building's
Gaussian. The score is shared, so all buildings pick the same elite days: this is CEM on the joint
policy with a per-building factorised distribution. Days differ in weather, so a score also
reflects the day it was drawn on. Frozen (test) actions use each distribution's mean.

It trains through coordbench's one training loop (`coordbench.agents.training.Learner`): the loop
runs the episodes, the progress lines, the per-episode history with the frozen policy's scores,
and the checkpoints; this file holds only how CEM acts and what it does with each step.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from coordbench.agents.training import Learner
from coordbench.envs import OBS_INDEX
from coordbench.registry import register

N_FEATURES = 6


@register("cem", learns=True, on_policy=True, drives=("building",))
@dataclass(frozen=True, kw_only=True)
class CEMConfig:
    """Independent cross-entropy method: linear per-building policies, one sample per building per day."""

    population: int = 8  # days per generation
    elite: int = 2  # best days kept per generation
    init_std: float = 1.0  # initial std of every weight
    min_std: float = 0.05  # floor on the std, so the search never collapses
    smoothing: float = 0.7  # weight of the elite statistics in each refit (1: no memory)

    def build(self, env) -> "CEM":
        return CEM(self, env)


def features(obs: np.ndarray) -> np.ndarray:
    """(N, O) raw local observations -> (N, 6) policy features."""
    col = lambda name: obs[:, OBS_INDEX[name]]  # noqa: E731
    return np.stack([(col("indoor_temp_c") - 22.0) / 2.0, col("outdoor_temp_c") / 10.0, col("hour_sin"),
                     col("hour_cos"), col("soc") - 0.5, np.ones(len(obs))], axis=1)


class CEM(Learner):
    name = "cem"

    def __init__(self, cfg: CEMConfig, env):
        super().__init__()
        if env.central_agent:
            raise ValueError("cem drives every heat pump and battery; run it without the central agent")
        self.cfg = cfg
        self.n = env.n_buildings
        self.per_day = env.district.steps_per_day
        self.mean = np.zeros((self.n, 2, N_FEATURES))  # (building, [hvac, battery], feature)
        self.std = np.full_like(self.mean, cfg.init_std)
        self.generations: list[dict] = []
        self.reset(env)

    def reset(self, env) -> None:
        if env.n_buildings != self.n:
            raise ValueError(f"policy trained for {self.n} buildings, env has {env.n_buildings}")
        self.agents = list(env.building_agents)
        self.hvac_range = env.district.hvac_bounds

    def _policy(self, weights: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """(N, 2, 6) weights, (N, O) raw observations -> (N, 2) actions."""
        u = np.einsum("nkf,nf->nk", weights, features(np.asarray(obs, dtype=float)))
        low, high = self.hvac_range
        hvac = low + (high - low) * 0.5 * (1.0 + np.tanh(0.5 * u[:, 0]))  # sigmoid, without overflow
        return np.stack([hvac, np.tanh(u[:, 1])], axis=1).astype(np.float32)

    def _actions(self, weights: np.ndarray, observations) -> dict:
        actions = self._policy(weights, np.stack([observations[a] for a in self.agents]))
        return {a: actions[i] for i, a in enumerate(self.agents)}

    # -- the training loop's hooks: one weight sample per day, a refit every `population` days --

    def begin(self, envs, seeds, total_steps) -> None:
        self.rng = np.random.default_rng(seeds[0])
        self.samples, self.scores = [], []

    def behaviour(self, episode: int):
        self.k, self.day_return = 0, 0.0

        def policy(obs):  # (1, N, O) -> (1, N, 2)
            if self.k % self.per_day == 0:
                self.weights = self.mean + self.std * self.rng.standard_normal(self.mean.shape)
            return self._policy(self.weights, obs[0].numpy())[None]

        return policy

    def observe(self, tr, episode: int) -> list[dict] | None:
        self.k += 1
        self.day_return += float(tr.reward[0, 0])  # shared: the same for every agent
        if self.k % self.per_day and not tr.done:
            return None
        self.samples.append(self.weights)  # a day (or the period) is over
        self.scores.append(self.day_return)
        self.day_return = 0.0
        if len(self.samples) < self.cfg.population:
            return None
        self._refit(np.stack(self.samples), np.asarray(self.scores))
        self.samples, self.scores = [], []
        return [self.generations[-1]]

    def seed_actions(self, i: int, obs: torch.Tensor) -> np.ndarray:
        return self._policy(self.mean, obs.numpy())

    def training_state(self) -> dict:  # tensors and plain values: checkpoints load with weights_only
        t = torch.from_numpy
        return {"mean": t(self.mean), "std": t(self.std), "rng": self.rng.bit_generator.state,
                "samples": [t(w) for w in self.samples], "scores": list(self.scores),
                "generations": self.generations}

    def load_training_state(self, state: dict) -> None:
        self.mean, self.std = state["mean"].numpy(), state["std"].numpy()
        self.rng.bit_generator.state = state["rng"]
        self.samples, self.scores = [w.numpy() for w in state["samples"]], list(state["scores"])
        self.generations = state["generations"]

    def _refit(self, samples: np.ndarray, scores: np.ndarray) -> None:
        elite = samples[np.argsort(scores)[-self.cfg.elite:]]
        a = self.cfg.smoothing
        self.mean = a * elite.mean(axis=0) + (1 - a) * self.mean
        self.std = np.maximum(a * elite.std(axis=0) + (1 - a) * self.std, self.cfg.min_std)
        self.generations.append({"generation": len(self.generations), "best_day_return": float(scores.max()),
                                 "mean_day_return": float(scores.mean())})

    def act(self, observations, infos=None) -> dict:
        return self._actions(self.mean, observations)

    def save(self, folder: Path) -> None:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        np.savez(folder / "cem.npz", mean=self.mean, std=self.std)
        (folder / "config.json").write_text(json.dumps(asdict(self.cfg), indent=2))
        (folder / "training.json").write_text(json.dumps(self.history, indent=2))  # one record per episode
        (folder / "generations.json").write_text(json.dumps(self.generations, indent=2))

    def load(self, folder: Path) -> None:
        saved = np.load(Path(folder) / "cem.npz")
        self.mean, self.std = saved["mean"], saved["std"]
