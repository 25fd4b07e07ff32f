"""The SPEC's shared district reward, the same for every agent.

R_k = -(w_track * Huber_delta(e_k / N) + w_comfort * C_k), with
- e_k = y_k - r_k the district tracking error (kWh); dividing by the number of buildings N
  puts it in kWh per house, so the two terms stay commensurate for districts of any size;
- delta = 1 kWh per house: quadratic below, linear above, so one bad hour cannot dominate;
- C_k = (1/N) sum_i [max(0, T_i - T_max) + max(0, T_min - T_i)], the mean comfort violation (K);
- w_track = 1/12, w_comfort = 1: the exchange rate of the SPEC's tuned MPC, at the scale of one
  K of mean violation. The MPC's stage cost 0.5 e^2 + 300 sum_i v_i, divided by 12 N^2 (N = 25),
  is (1/12) 0.5 (e/N)^2 + C: 1 K of mean violation weighs like 12 of the tracking loss. So every
  architecture is scored against the same exchange rate of kWh for K.
  With w_track = w_comfort = 1 (this project's first choice) the reward preferred cold houses: on
  vermont25's January, every heat pump held at 0.4 of the heating curve (49 % of house-hours out
  of band) scored better than 0.5 (5.7 % out of band): -1283 against -1348. At 1/12 it is
  -405 against -139 (tested).
  The scale matters to SAC (fixed alpha 0.2, smooth-L1 critic): the same exchange rate at
  w_track = 1, w_comfort = 12 left vermont3's smoke-trained I-SAC worse than random (59 % of
  house-hours out of band), at 1/12 and 1 it reached 17 % (at 1 and 1: 32 %).

Credit (variants, not the SPEC's): `comfort_credit="own"` gives each building agent its own
house's violation v_i instead of C_k; `tracking_credit="own"` gives it its own house's tracking
error e_ik = y_ik - s_i r_k instead of the district's e_k / N, where s_i is the house's share of
the period's mean baseline net load (sum_i s_i = 1, so sum_i e_ik = e_k; under the SPEC's constant
reference s_i r_k is the house's own mean baseline load). Own tracking is a stronger signal per
agent than its 1/N share of the district's, and a different objective: the houses' errors no
longer cancel within the reward (the district's score, the metrics and the central agent's
reward stay the district's).

`tracking_credit="difference"` gives each building agent its first-order marginal effect on the
district's tracking: -w_track Huber'(e_k / N) (y_ik - s_i r_k), the Huber loss's slope at the
district's error per house (in [-delta, delta]) times the house's own deviation from its share of
r_k. Summed over the N agents it is -w_track Huber'(e_k/N) e_k, the first-order change of the N
agents' shared tracking terms N (-w_track Huber(e_k/N)) (exact on the linear branch, up to the
constant -w_track delta^2 / 2 N). Unlike `own`, the houses' errors still cancel: a house above
its share helps in an hour the district is below r_k (slope < 0), as the shared reward says, but
its own change is no longer diluted by the other N - 1 houses' (benchmarks/study/vermont25_probes).

`comfort_margin_k` (a training option, not the SPEC's): the building agents' comfort term counts
the violation of the band narrowed by this margin on each side (one number for both edges, or
(low, high) one per edge), a safety margin like an MPC's constraint tightening. A policy
trained on the band itself learns to sit on its edge, where any small error is an hour out of
band (the exceedance counts every v > 0); the margin moves it inside. The metrics, the
protocol's return and the central agent's reward keep the band.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coordbench.metrics import band_bounds, huber  # one definition of the tracking loss, the metrics'
from coordbench.metrics import violation_k as comfort_violation  # one definition of v, the metrics'


TRACKING_CREDITS = ("shared", "own", "difference")
PER_HOUSE_TRACKING = ("own", "difference")  # credits that give each agent its own tracking term (N,)


def margins(margin_k) -> tuple[float, float]:
    """`comfort_margin_k` as (low edge, high edge) K: one number for both, or a pair; each a finite number >= 0."""
    pair = tuple(margin_k) if isinstance(margin_k, (list, tuple)) else (margin_k, margin_k)
    if len(pair) != 2 or not all(isinstance(m, (int, float)) and not isinstance(m, bool) and np.isfinite(m) and m >= 0
                                 for m in pair):
        raise ValueError(f"comfort_margin_k = {margin_k!r} must be a finite number >= 0 (K) or a pair [low, high] of them")
    return float(pair[0]), float(pair[1])


@dataclass(frozen=True, kw_only=True)
class RewardConfig:
    w_track: float = 1 / 12  # per unit of the Huber loss of kWh per house (the MPC's exchange rate, above)
    w_comfort: float = 1.0  # per K of mean violation
    delta_kwh_per_building: float = 1.0
    comfort_credit: str = "shared"  # "shared" (SPEC: the district mean violation) or "own" (the agent's house)
    # "shared" (SPEC: the district's e_k / N), "own" (the house's e_ik) or "difference" (its marginal effect)
    tracking_credit: str = "shared"
    # K inside the band's edges that the agents' comfort term counts from: both edges, or (low, high)
    comfort_margin_k: float | tuple[float, float] = 0.0

    def __post_init__(self):
        if self.comfort_credit not in ("shared", "own"):
            raise ValueError(f"comfort_credit {self.comfort_credit!r} is not 'shared' or 'own'")
        if self.tracking_credit not in TRACKING_CREDITS:
            raise ValueError(f"tracking_credit {self.tracking_credit!r} is not one of {', '.join(map(repr, TRACKING_CREDITS))}")
        for name in ("w_track", "w_comfort", "delta_kwh_per_building"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value >= 0):
                raise ValueError(f"reward weight {name} = {value!r} must be a finite number >= 0")
        margins(self.comfort_margin_k)


# The weights the protocol scores every controller with (the table's return, coordbench/metrics.py
# `protocol_return`; the yardsticks' choice): the defaults above, the district's shared reward.
PROTOCOL_REWARD = RewardConfig()


def narrowed_band(band, margin_k):
    """A comfort band (one (low, high) or (N, 2) one per house, degC) with `margin_k` K taken off
    each side (a pair: (low edge, high edge)); refused where that leaves no band."""
    low_m, high_m = margins(margin_k)
    if low_m == high_m == 0:
        return band
    lo, hi = band_bounds(band)
    width = np.min(np.asarray(hi, float) - np.asarray(lo, float))
    if not low_m + high_m < width:
        raise ValueError(f"comfort_margin_k {margin_k!r} K leaves no band: the narrowest band is {width:g} K wide")
    if isinstance(band, np.ndarray) and band.ndim == 2:
        return np.column_stack([lo + low_m, hi - high_m])
    return (lo + low_m, hi - high_m)


def huber_slope(x: np.ndarray | float, delta: float) -> np.ndarray | float:
    """d Huber_delta(x) / dx: x on the quadratic branch, +-delta on the linear one."""
    return np.clip(x, -delta, delta)


def shared_reward(district_load_kwh: float, reference_kwh: float, temps_c: np.ndarray,
                  band: tuple[float, float], cfg: RewardConfig) -> float:
    n = len(temps_c)
    track = float(huber((district_load_kwh - reference_kwh) / n, cfg.delta_kwh_per_building))
    comfort = float(comfort_violation(np.asarray(temps_c), band).mean())
    return -(cfg.w_track * track + cfg.w_comfort * comfort)


def house_shares(baseline_net_load_kwh: np.ndarray) -> np.ndarray:
    """Each house's share s_i of the district reference (N,): its mean baseline net load over the
    period's (K, N) baseline, over the district's. Refused where the district's mean is not positive."""
    m = np.asarray(baseline_net_load_kwh, dtype=float).mean(axis=0)
    if not m.sum() > 0:
        raise ValueError(f"per-house tracking credit needs a positive mean baseline district load, got {m.sum():.3g} kWh")
    return m / m.sum()


def reward_terms(district_load_kwh, reference_kwh: float, temps_c: np.ndarray,
                 band: tuple[float, float], cfg: RewardConfig, house_load_kwh: np.ndarray | None = None,
                 shares: np.ndarray | None = None) -> tuple[float | np.ndarray, np.ndarray]:
    """The two terms of each building agent's reward: the tracking term, -w_track L of the
    district for everyone or (N,) -w_track Huber(y_ik - s_i r_k) with `tracking_credit="own"`, or
    -w_track Huber'(e_k / N) (y_ik - s_i r_k) with `"difference"` (both need each house's net load `house_load_kwh` (N,) and its `shares` s_i, `house_shares`),
    and the comfort term (N,): -w_comfort C for everyone, or -w_comfort v_i with `comfort_credit="own"`,
    the violations counted from the band narrowed by `comfort_margin_k` (0: the band).
    For E district copies at once: loads (E,) (houses' (E, N)) and temperatures (E, N) give terms
    (E,) or (E, N), and (E, N)."""
    temps_c = np.asarray(temps_c, dtype=float)
    if cfg.tracking_credit in PER_HOUSE_TRACKING:
        if house_load_kwh is None or shares is None:
            raise ValueError(f"{cfg.tracking_credit} tracking credit needs each house's net load and its share of the reference")
        own_error = np.asarray(house_load_kwh, dtype=float) - np.asarray(shares) * np.asarray(reference_kwh)[..., None]
        if cfg.tracking_credit == "own":
            track = -cfg.w_track * huber(own_error, cfg.delta_kwh_per_building)
        else:
            district_error = (np.asarray(district_load_kwh, dtype=float) - reference_kwh) / temps_c.shape[-1]
            slope = huber_slope(district_error, cfg.delta_kwh_per_building)
            track = -cfg.w_track * np.asarray(slope)[..., None] * own_error
    else:
        load = np.asarray(district_load_kwh, dtype=float)
        track = -cfg.w_track * huber((load - reference_kwh) / temps_c.shape[-1], cfg.delta_kwh_per_building)
    viol = comfort_violation(temps_c, narrowed_band(band, cfg.comfort_margin_k))
    own = cfg.comfort_credit == "own"
    comfort = -cfg.w_comfort * (viol if own else np.repeat(viol.mean(axis=-1, keepdims=True), viol.shape[-1], axis=-1))
    return (float(track) if track.ndim == 0 else track), comfort


def agent_rewards(district_load_kwh: float, reference_kwh: float, temps_c: np.ndarray,
                  band: tuple[float, float], cfg: RewardConfig, house_load_kwh: np.ndarray | None = None,
                  shares: np.ndarray | None = None) -> np.ndarray:
    """Each building agent's reward (N,): the shared reward, or with own credit its tracking and
    comfort terms as `reward_terms` gives them."""
    track, comfort = reward_terms(district_load_kwh, reference_kwh, temps_c, band, cfg, house_load_kwh, shares)
    return track + comfort  # under shared credit, -(w_track L + w_comfort C) exactly: negation is exact
