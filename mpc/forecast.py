"""Forecasts over the MPC horizon, behind one small interface: the SPEC's perfect forecasts and
the same with seeded errors (`ForecastErrors`, the study's "real implementations would face
forecast errors").

The MPC needs, for hours k .. k+H-1 of the period: the outdoor temperature, the reference, and
the district's *non-heat-pump* baseline load (net load minus heat-pump electricity of the
uncontrolled run: plug loads, hot water and PV, which no controller here changes). The heat
pumps are the MPC's own decision, so counting the baseline's heating as well would count it twice.
"""

from __future__ import annotations

import math
import zlib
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


@dataclass(frozen=True, kw_only=True)
class ForecastErrors:
    """Seeded errors on the MPC's forecasts; every sigma 0 (the default) is the perfect forecast,
    bit for bit.

    Each forecast, issued at hour k for hours k .. k+H-1 (leads L = 1 .. H), draws for each
    quantity an AR(1) path over the leads, e_L = rho e_{L-1} + sqrt(1 - rho^2) sigma z_L with
    e_0 = 0 and z_L standard normal: its std sigma sqrt(1 - rho^(2L)) grows with the lead (at
    rho 0.9: 0.44 sigma one hour ahead, 0.96 sigma twelve hours ahead) towards sigma, and errors
    at neighbouring leads are correlated. Loads and PV take it as a relative error, forecast =
    truth (1 + e), floored at 0; the outdoor temperature as an absolute one, in K. The reference
    is the operator's announced signal: never in error. Each hour's paths come from its own
    stream, seeded by (seed, period, k): a run and its `evaluate` draw the same errors."""

    load_sigma: float = 0.0  # the district's non-heat-pump consumption (plug loads, hot water), fraction
    pv_sigma: float = 0.0  # PV generation, fraction
    t_out_sigma_k: float = 0.0  # outdoor temperature, K
    rho: float = 0.9  # lead-to-lead correlation of each path
    seed: int | None = None  # None: the run's seed (env.run_seed)

    def __post_init__(self):
        for name, high in (("load_sigma", 1.0), ("pv_sigma", 1.0), ("t_out_sigma_k", 20.0), ("rho", 0.999)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not 0 <= v <= high:
                raise ValueError(f"forecast_errors.{name} must be a number in [0, {high:g}], got {v!r}")
        if self.seed is not None and (isinstance(self.seed, bool) or not isinstance(self.seed, int)
                                      or not 0 <= self.seed <= 2**32 - 1):
            raise ValueError(f"forecast_errors.seed must be a whole number in [0, 2**32 - 1] or null, got {self.seed!r}")

    @property
    def perfect(self) -> bool:
        return self.load_sigma == 0 and self.pv_sigma == 0 and self.t_out_sigma_k == 0

    def paths(self, rng: np.random.Generator, horizon: int) -> np.ndarray:
        """(3, H) error paths over leads 1..H for load, PV and outdoor temperature, in their units."""
        sigma = np.array([self.load_sigma, self.pv_sigma, self.t_out_sigma_k])[:, None]
        z = rng.standard_normal((3, horizon)) * sigma * math.sqrt(1.0 - self.rho**2)
        e = np.empty_like(z)
        prev = np.zeros(3)
        for j in range(horizon):
            prev = self.rho * prev + z[:, j]
            e[:, j] = prev
        return e


class NoisyForecaster(PerfectForecaster):
    """The perfect forecasts with `ForecastErrors` drawn on them; keeps the realised errors of the
    district's non-heat-pump net load at lead 1 and lead H (kWh) for the run's diagnostics."""

    def __init__(self, env, errors: ForecastErrors):
        super().__init__(env)
        base = env.baseline.traces
        self._pv = base["pv_kwh"].sum(axis=1)
        self._load = self._other + self._pv  # consumption other than the heat pumps (>= 0)
        self.errors = errors
        seed = errors.seed if errors.seed is not None else int(getattr(env, "run_seed", 0))
        self._seed = (seed, zlib.crc32(str(env.period).encode()))
        self.realised: list[tuple[float, float]] = []

    def forecast(self, k: int, horizon: int) -> Forecast:
        perfect = super().forecast(k, horizon)
        e = self.errors.paths(np.random.default_rng([*self._seed, k]), horizon)
        if self.errors.load_sigma == 0 and self.errors.pv_sigma == 0:
            other = perfect.other_load_kwh  # exactly, not load - PV rounded again
        else:
            load = np.maximum(_pad(self._load, k, horizon) * (1.0 + e[0]), 0.0)
            pv = np.maximum(_pad(self._pv, k, horizon) * (1.0 + e[1]), 0.0)
            other = load - pv
        wrong = other - perfect.other_load_kwh
        self.realised.append((float(wrong[0]), float(wrong[-1])))
        return Forecast(t_out_c=perfect.t_out_c + e[2], other_load_kwh=other, reference_kwh=perfect.reference_kwh)

    def summary(self) -> dict:
        """RMSE (kWh) and RMSE relative to the mean non-heat-pump load (%) of the net-load forecast, lead 1 and H."""
        r = np.asarray(self.realised) if self.realised else np.zeros((1, 2))
        rmse = np.sqrt(np.mean(r**2, axis=0))
        mean = float(np.mean(self._load)) or 1.0
        return {"other_load_rmse_lead1_kwh": float(rmse[0]), "other_load_rmse_leadH_kwh": float(rmse[1]),
                "other_load_rmse_lead1_pct": float(100 * rmse[0] / mean),
                "other_load_rmse_leadH_pct": float(100 * rmse[1] / mean)}
