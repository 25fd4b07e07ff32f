"""The SPEC's metrics, district-level and per building, from recorded per-step traces.

Arrays are (K,) for district series and (K, N) for per-building series; loads in kWh per step.
- NMBE [%] = 100 / rbar * mean_k (y_k - r_k);  CVRMSE [%] = 100 / rbar * sqrt(mean_k (y_k - r_k)^2)
- exceedance P_i [%] = 100 / K * #{k : v_k^i > 0};  discomfort K_i = sum_k v_k^i * dt [K.h]
- SV_med = median_k sigma(k), sigma(k) = population std over buildings of y_ik - y_ik(RBC) [kWh]
- the protocol's return: the SPEC's shared reward (envs/reward.py, RewardConfig's defaults) summed
  over the period's K hours, with its tracking and comfort parts (`protocol_return`)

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


def band_bounds(band):
    """(T_min, T_max) of a comfort band [degC]: the two numbers of one band `(low, high)` as they
    are, or (N,) arrays of a band per house given as an (N, 2) array (`DistrictConfig.house_bands`),
    which broadcast over the houses' last axis."""
    if isinstance(band, np.ndarray) and band.ndim == 2:
        return band[:, 0], band[:, 1]
    return band[0], band[1]


def violation_k(temp_c: np.ndarray, band) -> np.ndarray:
    """v = max(0, T - T_max) + max(0, T_min - T), in K; `band` one (low, high) or one per house (N, 2)."""
    temp_c = np.asarray(temp_c, float)
    lo, hi = band_bounds(band)
    return np.maximum(0.0, temp_c - hi) + np.maximum(0.0, lo - temp_c)


def exceedance_pct(temp_c: np.ndarray, band: tuple[float, float]) -> np.ndarray:
    """Per building (axis 1): share of steps outside the band, %."""
    return 100.0 * np.mean(violation_k(temp_c, band) > 0, axis=0)


def discomfort_kh(temp_c: np.ndarray, band: tuple[float, float], dt_h: float = 1.0) -> np.ndarray:
    """Per building: sum of violations times the step length, K.h."""
    return violation_k(temp_c, band).sum(axis=0) * dt_h


def spatial_sigma_kwh(load: np.ndarray, rbc_load: np.ndarray) -> np.ndarray:
    """sigma(k): population std over buildings of the load change against the RBC, (K,)."""
    return np.std(np.asarray(load, float) - np.asarray(rbc_load, float), axis=1, ddof=0)


def huber(x: np.ndarray | float, delta: float) -> np.ndarray | float:
    """Huber_delta(x): x^2 / 2 for |x| <= delta, delta (|x| - delta / 2) beyond (the shared reward's
    tracking loss, envs/reward.py, which uses this definition)."""
    ax = np.abs(x)
    return np.where(ax <= delta, 0.5 * ax * ax, delta * (ax - 0.5 * delta))


RETURN_METRICS = ("return", "return_tracking", "return_comfort")  # protocol_return's keys, in metrics.json


def protocol_return(*, district_load: np.ndarray, reference: np.ndarray, temp_c: np.ndarray,
                    band: tuple[float, float], reward) -> dict[str, float]:
    """The protocol's return of a period: the SPEC's shared reward summed over its K hours.

    `district_load` y_k and `reference` r_k (K,) [kWh per hour], `temp_c` (K, N) [degC], `band`
    (T_min, T_max) [degC]; `reward` the weights, a RewardConfig: the protocol's is
    `envs.reward.PROTOCOL_REWARD` (RewardConfig's defaults; only w_track, w_comfort and delta are
    read: the protocol's return is the district's, whatever an agent's credit). Returns `return`
    = `return_tracking` + `return_comfort`, with
    `return_tracking` = -w_track sum_k Huber_delta((y_k - r_k) / N) and
    `return_comfort` = -w_comfort sum_k C_k, C_k the mean violation over the N houses [K]."""
    y, r = np.asarray(district_load, float), np.asarray(reference, float)
    temp_c = np.asarray(temp_c, float)
    if temp_c.ndim != 2 or y.shape != (temp_c.shape[0],) or r.shape != y.shape:
        raise ValueError(f"protocol_return needs district_load and reference (K,) and temp_c (K, N), got "
                         f"{y.shape}, {r.shape} and {temp_c.shape}")
    n = temp_c.shape[1]
    tracking = -reward.w_track * float(np.sum(huber((y - r) / n, reward.delta_kwh_per_building)))
    comfort = -reward.w_comfort * float(np.sum(violation_k(temp_c, band).mean(axis=1)))
    return {"return": tracking + comfort, "return_tracking": tracking, "return_comfort": comfort}


EQUITY_METRICS = ("gini_kh", "worst_kh", "worst20_share")  # `equity`'s keys
WORST_SHARE = 0.2  # the worst fifth of the houses


def equity(kh_per_house) -> dict[str, float]:
    """Who bears the discomfort, from each house's K.h (N,) of a period (issue 50; the SPEC names
    equity without a measure beyond SV_med):
    `gini_kh`, the Gini coefficient sum_ij |x_i - x_j| / (2 N^2 mean): 0 when every house bears the
    same, (N - 1) / N when one bears it all (0 when no house has any);
    `worst_kh`, the worst house's K.h;
    `worst20_share`, the share of all discomfort borne by the ceil(N / 5) worst houses (NaN when no
    house has any: a share of nothing)."""
    x = np.asarray(kh_per_house, dtype=float)
    if x.ndim != 1 or not len(x) or not np.all(np.isfinite(x)) or np.any(x < 0):
        raise ValueError(f"equity needs each house's K.h, finite and >= 0, got {x!r}")
    total, n = float(x.sum()), len(x)
    gini = float(np.abs(x[:, None] - x[None, :]).sum() / (2 * n * total)) if total > 0 else 0.0
    worst = np.sort(x)[::-1][:int(np.ceil(WORST_SHARE * n))]
    return {"gini_kh": gini, "worst_kh": float(x.max()),
            "worst20_share": float(worst.sum() / total) if total > 0 else float("nan")}


def period_metrics(*, load: np.ndarray, temp_c: np.ndarray, reference: np.ndarray, baseline_load: np.ndarray,
                   rbc_load: np.ndarray | None, band: tuple[float, float], dt_h: float = 1.0, reward=None) -> dict:
    """All metrics of one period; `load`, `temp_c`, `baseline_load`, `rbc_load` are (K, N). With
    `reward` (the protocol's: `envs.reward.PROTOCOL_REWARD`), also its return (`protocol_return`)."""
    load = np.asarray(load, float)
    y = load.sum(axis=1)
    ret = {} if reward is None else protocol_return(district_load=y, reference=reference, temp_c=temp_c, band=band,
                                                    reward=reward)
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
        **ret,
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
