"""Independent cross-entropy method (CEM): a one-file coordbench plugin, numpy only.

Each building acts on its own observation through a linear policy on six features
z = [(T_in - 22 degC) / 2 K, T_out / 10 K, hour sin, hour cos, SOC - 0.5, 1]:
hvac = sigmoid(w_h . z), battery = tanh(w_b . z). Each building keeps its own Gaussian over its
12 weights. Every training day, each building acts with one sample and the day's shared district
return scores them all; after `population` days the `elite` best days refit every building's
Gaussian. The score is shared, so all buildings pick the same elite days: this is CEM on the joint
policy with a per-building factorised distribution. Days differ in weather, so a score also
reflects the day it was drawn on. Frozen (test) actions use each distribution's mean.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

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


class CEM:
    def __init__(self, cfg: CEMConfig, env):
        if env.central_agent:
            raise ValueError("cem drives every heat pump and battery; run it without the central agent")
        self.cfg = cfg
        self.n = env.n_buildings
        self.mean = np.zeros((self.n, 2, N_FEATURES))  # (building, [hvac, battery], feature)
        self.std = np.full_like(self.mean, cfg.init_std)
        self.history: list[dict] = []
        self.reset(env)

    def reset(self, env) -> None:
        if env.n_buildings != self.n:
            raise ValueError(f"policy trained for {self.n} buildings, env has {env.n_buildings}")
        self.agents = list(env.building_agents)

    def _actions(self, weights: np.ndarray, observations) -> dict:
        z = features(np.stack([observations[a] for a in self.agents]).astype(float))
        u = np.einsum("nkf,nf->nk", weights, z)
        hvac = 0.5 * (1.0 + np.tanh(0.5 * u[:, 0]))  # sigmoid, without overflow
        actions = np.stack([hvac, np.tanh(u[:, 1])], axis=1).astype(np.float32)
        return {a: actions[i] for i, a in enumerate(self.agents)}

    def fit(self, env, *, budget, seed: int) -> None:
        """Train on whole episodes of the train period until `budget.train_steps` steps are taken."""
        rng = np.random.default_rng(seed)
        per_day = env.district.steps_per_day
        steps, samples, scores = 0, [], []
        while steps < budget.train_steps:
            observations, _ = env.reset()
            k, day_return = 0, 0.0
            while env.agents:
                if k % per_day == 0:
                    weights = self.mean + self.std * rng.standard_normal(self.mean.shape)
                observations, rewards, _, _, _ = env.step(self._actions(weights, observations))
                steps, k = steps + 1, k + 1
                day_return += float(rewards[self.agents[0]])  # shared: the same for every agent
                if k % per_day == 0 or not env.agents:  # a day (or the period) is over
                    samples.append(weights)
                    scores.append(day_return)
                    day_return = 0.0
                    if len(samples) == self.cfg.population:
                        self._refit(np.stack(samples), np.asarray(scores))
                        samples, scores = [], []

    def _refit(self, samples: np.ndarray, scores: np.ndarray) -> None:
        elite = samples[np.argsort(scores)[-self.cfg.elite:]]
        a = self.cfg.smoothing
        self.mean = a * elite.mean(axis=0) + (1 - a) * self.mean
        self.std = np.maximum(a * elite.std(axis=0) + (1 - a) * self.std, self.cfg.min_std)
        self.history.append({"generation": len(self.history), "best_day_return": float(scores.max()),
                             "mean_day_return": float(scores.mean())})

    def act(self, observations, infos=None) -> dict:
        return self._actions(self.mean, observations)

    def save(self, folder: Path) -> None:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        np.savez(folder / "cem.npz", mean=self.mean, std=self.std)
        (folder / "config.json").write_text(json.dumps(asdict(self.cfg), indent=2))
        (folder / "training.json").write_text(json.dumps(self.history, indent=2))

    def load(self, folder: Path) -> None:
        saved = np.load(Path(folder) / "cem.npz")
        self.mean, self.std = saved["mean"], saved["std"]
