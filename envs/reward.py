"""The SPEC's shared district reward, the same for every agent.

R_k = -(w_track * Huber_delta(e_k / N) + w_comfort * C_k), with
- e_k = y_k - r_k the district tracking error (kWh); dividing by the number of buildings N
  puts it in kWh per house, so the two terms stay commensurate for districts of any size;
- delta = 1 kWh per house: quadratic below, linear above, so one bad hour cannot dominate;
- C_k = (1/N) sum_i [max(0, T_i - T_max) + max(0, T_min - T_i)], the mean comfort violation (K).
With w_track = w_comfort = 1, a 1 kWh/house error (loss 0.5) weighs like 0.5 K of violation.

`comfort_credit="own"` is a registered variant, not the SPEC's protocol: agent i's comfort term
is its own house's violation v_i instead of the district mean (the tracking term stays shared).
With 25 houses the shared reward credits 1 K in one house with 0.04; the own term with 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coordbench.metrics import violation_k as comfort_violation  # one definition of v, the metrics'


@dataclass(frozen=True, kw_only=True)
class RewardConfig:
    w_track: float = 1.0
    w_comfort: float = 1.0
    delta_kwh_per_building: float = 1.0
    comfort_credit: str = "shared"  # "shared" (SPEC: the district mean violation) or "own" (the agent's house)

    def __post_init__(self):
        if self.comfort_credit not in ("shared", "own"):
            raise ValueError(f"comfort_credit {self.comfort_credit!r} is not 'shared' or 'own'")


def huber(x: np.ndarray | float, delta: float) -> np.ndarray | float:
    ax = np.abs(x)
    return np.where(ax <= delta, 0.5 * ax * ax, delta * (ax - 0.5 * delta))


def shared_reward(district_load_kwh: float, reference_kwh: float, temps_c: np.ndarray,
                  band: tuple[float, float], cfg: RewardConfig) -> float:
    n = len(temps_c)
    track = float(huber((district_load_kwh - reference_kwh) / n, cfg.delta_kwh_per_building))
    comfort = float(comfort_violation(np.asarray(temps_c), band).mean())
    return -(cfg.w_track * track + cfg.w_comfort * comfort)


def reward_terms(district_load_kwh: float, reference_kwh: float, temps_c: np.ndarray,
                 band: tuple[float, float], cfg: RewardConfig) -> tuple[float, np.ndarray]:
    """The two terms of each building agent's reward: the shared tracking term -w_track L, and
    the comfort term (N,): -w_comfort C for everyone, or -w_comfort v_i with `comfort_credit="own"`."""
    temps_c = np.asarray(temps_c, dtype=float)
    track = -cfg.w_track * float(huber((district_load_kwh - reference_kwh) / len(temps_c), cfg.delta_kwh_per_building))
    viol = comfort_violation(temps_c, band)
    own = cfg.comfort_credit == "own"
    return track, -cfg.w_comfort * (viol if own else np.full(viol.shape, viol.mean()))


def agent_rewards(district_load_kwh: float, reference_kwh: float, temps_c: np.ndarray,
                  band: tuple[float, float], cfg: RewardConfig) -> np.ndarray:
    """Each building agent's reward (N,): the shared reward, or with `comfort_credit="own"` the
    shared tracking term plus the agent's own comfort term."""
    track, comfort = reward_terms(district_load_kwh, reference_kwh, temps_c, band, cfg)
    return track + comfort  # under shared credit, -(w_track L + w_comfort C) exactly: negation is exact
