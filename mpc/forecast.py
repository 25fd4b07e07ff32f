"""Forecasts over the MPC horizon, behind one small interface so that a noisy or learned
forecaster can replace the perfect one.

The MPC needs, for hours k .. k+H-1 of the period: the outdoor temperature, the reference, and
the district's *non-heat-pump* baseline load (net load minus heat-pump electricity of the
uncontrolled run: plug loads, hot water and PV, which no controller here changes). The heat
pumps are the MPC's own decision, so counting the baseline's heating as well would count it twice.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True, kw_only=True)
class Forecast:
    """Hour-by-hour values for hours k .. k+H-1."""

    t_out_c: np.ndarray  # (H,) degC
    other_load_kwh: np.ndarray  # (H,) district non-heat-pump net load, kWh
    reference_kwh: np.ndarray  # (H,) kWh


class Forecaster(Protocol):
    def forecast(self, k: int, horizon: int) -> Forecast: ...


def _pad(x: np.ndarray, start: int, horizon: int) -> np.ndarray:
    """x[start:start+horizon], holding the last value past the end of the series."""
    idx = np.minimum(np.arange(start, start + horizon), len(x) - 1)
    return np.asarray(x, dtype=float)[idx]


class PerfectForecaster:
    """The SPEC's perfect forecasts, read from the env's own series (an upper-bound benchmark).
    Past the end of the period the last hour is held.

    The reference is the one in force this episode, `env.episode_reference_kwh`, read at each
    forecast: the period's r_k, or in a training episode whose reset options scale it
    (`reference_scale`, a building learner's `reference_spread` in the hybrid) the scaled r_k the
    reward scores, so the battery MPC tracks what the learners beside it are rewarded for. An env
    without episodes of its own (no `episode_reference_kwh`) gives its period's `reference_kwh`."""

    def __init__(self, env):
        base = env.baseline.traces
        self._other = (base["net_load_kwh"] - base["hvac_kwh"]).sum(axis=1)
        self._t_out = env.period_t_out_c
        self._env = env

    @property
    def reference_kwh(self) -> np.ndarray:
        """This episode's r_k (K,), kWh: what the forecasts read."""
        env = self._env
        return np.asarray(getattr(env, "episode_reference_kwh", env.reference_kwh), dtype=float)

    def forecast(self, k: int, horizon: int) -> Forecast:
        return Forecast(t_out_c=_pad(self._t_out, k, horizon), other_load_kwh=_pad(self._other, k, horizon),
                        reference_kwh=_pad(self.reference_kwh, k, horizon))
