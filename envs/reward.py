"""The SPEC's shared district reward, the same for every agent.

R_k = -(w_track * Huber_delta(e_k / N) + w_comfort * C_k), with
- e_k = y_k - r_k the district tracking error (kWh); dividing by the number of buildings N
  puts it in kWh per house, so the two terms stay commensurate for districts of any size;
- delta = 1 kWh per house: quadratic below, linear above, so one bad hour cannot dominate;
- C_k = (1/N) sum_i [max(0, T_i - T_max) + max(0, T_min - T_i)], the mean comfort violation (K).
With w_track = w_comfort = 1, a 1 kWh/house error (loss 0.5) weighs like 0.5 K of violation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, kw_only=True)
class RewardConfig:
    w_track: float = 1.0
    w_comfort: float = 1.0
    delta_kwh_per_building: float = 1.0


def huber(x: np.ndarray | float, delta: float) -> np.ndarray | float:
    ax = np.abs(x)
    return np.where(ax <= delta, 0.5 * ax * ax, delta * (ax - 0.5 * delta))


def comfort_violation(temp_c: np.ndarray, band: tuple[float, float]) -> np.ndarray:
    """v = max(0, T - T_max) + max(0, T_min - T), in K, elementwise."""
    return np.maximum(0.0, temp_c - band[1]) + np.maximum(0.0, band[0] - temp_c)


def shared_reward(district_load_kwh: float, reference_kwh: float, temps_c: np.ndarray,
                  band: tuple[float, float], cfg: RewardConfig) -> float:
    n = len(temps_c)
    track = float(huber((district_load_kwh - reference_kwh) / n, cfg.delta_kwh_per_building))
    comfort = float(comfort_violation(np.asarray(temps_c), band).mean())
    return -(cfg.w_track * track + cfg.w_comfort * comfort)
