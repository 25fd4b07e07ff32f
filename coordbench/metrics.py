"""The SPEC's metrics, district-level and per building, from recorded per-step traces.

Arrays are (K,) for district series and (K, N) for per-building series; loads in kWh per step.
- NMBE [%] = 100 / rbar * mean_k (y_k - r_k);  CVRMSE [%] = 100 / rbar * sqrt(mean_k (y_k - r_k)^2)
- exceedance P_i [%] = 100 / K * #{k : v_k^i > 0};  discomfort K_i = sum_k v_k^i * dt [K.h]
- SV_med = median_k sigma(k), sigma(k) = population std over buildings of y_ik - y_ik(RBC) [kWh]

Per building, tracking is measured against the building's share of the reference,
r_k^i = r_k * w_i with w_i its share of the baseline district energy over the period (for the
constant reference, r^i is the building's own mean baseline load), and its spatial term is
median_k |y_ik - y_ik(RBC)|, the size of its own deviation from the RBC.
"""

from __future__ import annotations

import numpy as np


# The SPEC measures spatial variability against the default rule-based controller's loads: the
# one registry name every yardstick lookup (runner, leaderboard, figures, report) goes through.
YARDSTICK = "rbc"


def nmbe_pct(y: np.ndarray, r: np.ndarray) -> float:
    y, r = np.asarray(y, float), np.asarray(r, float)
    return float(100.0 / r.mean() * np.mean(y - r))


def cvrmse_pct(y: np.ndarray, r: np.ndarray) -> float:
    y, r = np.asarray(y, float), np.asarray(r, float)
    return float(100.0 / r.mean() * np.sqrt(np.mean((y - r) ** 2)))


def violation_k(temp_c: np.ndarray, band: tuple[float, float]) -> np.ndarray:
    """v = max(0, T - T_max) + max(0, T_min - T), in K."""
    temp_c = np.asarray(temp_c, float)
    return np.maximum(0.0, temp_c - band[1]) + np.maximum(0.0, band[0] - temp_c)


def exceedance_pct(temp_c: np.ndarray, band: tuple[float, float]) -> np.ndarray:
    """Per building (axis 1): share of steps outside the band, %."""
    return 100.0 * np.mean(violation_k(temp_c, band) > 0, axis=0)


def discomfort_kh(temp_c: np.ndarray, band: tuple[float, float], dt_h: float = 1.0) -> np.ndarray:
    """Per building: sum of violations times the step length, K.h."""
    return violation_k(temp_c, band).sum(axis=0) * dt_h


def spatial_sigma_kwh(load: np.ndarray, rbc_load: np.ndarray) -> np.ndarray:
    """sigma(k): population std over buildings of the load change against the RBC, (K,)."""
    return np.std(np.asarray(load, float) - np.asarray(rbc_load, float), axis=1, ddof=0)


def period_metrics(*, load: np.ndarray, temp_c: np.ndarray, reference: np.ndarray, baseline_load: np.ndarray,
                   rbc_load: np.ndarray | None, band: tuple[float, float], dt_h: float = 1.0) -> dict:
    """All metrics of one period; `load`, `temp_c`, `baseline_load`, `rbc_load` are (K, N)."""
    load = np.asarray(load, float)
    y = load.sum(axis=1)
    share = baseline_load.sum(axis=0) / baseline_load.sum()
    r_i = np.outer(reference, share)
    exc = exceedance_pct(temp_c, band)
    kh = discomfort_kh(temp_c, band, dt_h)
    out = {
        "nmbe": nmbe_pct(y, reference),
        "cvrmse": cvrmse_pct(y, reference),
        "exceedance_pct": float(exc.mean()),
        "discomfort_kh": float(kh.mean()),
        "sv_med_kwh": float(np.median(spatial_sigma_kwh(load, rbc_load))) if rbc_load is not None else None,
        "steps": int(load.shape[0]),
    }
    n = load.shape[1]
    out["per_building"] = {
        "nmbe": [nmbe_pct(load[:, i], r_i[:, i]) for i in range(n)],
        "cvrmse": [cvrmse_pct(load[:, i], r_i[:, i]) for i in range(n)],
        "exceedance_pct": exc.tolist(),
        "discomfort_kh": kh.tolist(),
        "sv_med_kwh": (np.median(np.abs(load - rbc_load), axis=0).tolist() if rbc_load is not None else None),
        "mean_load_kwh": load.mean(axis=0).tolist(),
    }
    return out
