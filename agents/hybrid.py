"""The hierarchical hybrid (SPEC): the battery MPC as `central` sets every battery to make the
district track r_k; per-building I-SAC agents set the heat pumps, trained with the MPC acting."""

from __future__ import annotations

from dataclasses import dataclass, field

from coordbench.groups import GroupedConfig
from coordbench.registry import register


@register("hybrid", learns=True, on_policy=False, needs_state=True, drives=("building", "central"), central_agent=True,
          seeds_together=True)
@dataclass(frozen=True, kw_only=True)
class HybridConfig(GroupedConfig):
    """Hybrid MPC-SAC: battery MPC as `central` (all batteries), I-SAC per building on heat pumps."""

    building: str = "isac"
    central: str = "battery_mpc"


# Variants of the hybrid's I-SAC, one change each (see agents/isac.py); not in the default leaderboard.
@register("hybrid_auto_alpha", learns=True, on_policy=False, needs_state=True, drives=("building", "central"),
          central_agent=True, in_leaderboard=False, seeds_together=True)
@dataclass(frozen=True, kw_only=True)
class HybridAutoAlphaConfig(HybridConfig):
    """Hybrid variant: its I-SAC's entropy temperature auto-tuned (target entropy -|A| per agent)."""

    building_options: dict = field(default_factory=lambda: {"auto_alpha": True})


@register("hybrid_own_comfort", learns=True, on_policy=False, needs_state=True, drives=("building", "central"),
          central_agent=True, in_leaderboard=False, seeds_together=True)
@dataclass(frozen=True, kw_only=True)
class HybridOwnComfortConfig(HybridConfig):
    """Hybrid variant: its I-SAC agents get a per-agent reward (shared tracking plus own comfort)."""

    building_options: dict = field(default_factory=lambda: {"comfort_credit": "own"})


@register("hybrid_local_reward", learns=True, on_policy=False, needs_state=True, drives=("building", "central"),
          central_agent=True, in_leaderboard=False, seeds_together=True)
@dataclass(frozen=True, kw_only=True)
class HybridLocalRewardConfig(HybridConfig):
    """Hybrid variant: its I-SAC agents get a local reward, own comfort plus their house tracking
    its share of r_k (own tracking credit); one change from `hybrid_own_comfort`. The battery MPC
    still tracks the district."""

    building_options: dict = field(default_factory=lambda: {"comfort_credit": "own", "tracking_credit": "own"})


@register("hybrid_day_noise", learns=True, on_policy=False, needs_state=True, drives=("building", "central"),
          central_agent=True, in_leaderboard=False, seeds_together=True)
@dataclass(frozen=True, kw_only=True)
class HybridDayNoiseConfig(HybridConfig):
    """Hybrid variant: its I-SAC agents' exploration noise held for a day instead of redrawn every hour."""

    building_options: dict = field(default_factory=lambda: {"noise_hold_h": 24})


@register("hybrid_heating_curve", learns=True, on_policy=False, needs_state=True, drives=("building", "central"),
          central_agent=True, in_leaderboard=False, seeds_together=True)
@dataclass(frozen=True, kw_only=True)
class HybridHeatingCurveConfig(HybridConfig):
    """Hybrid variant: its I-SAC's hvac action is a multiple of each house's load curve
    (envs/hvac.py, `heating_curve`, the default until 2026-12-18) instead of a setpoint."""

    building_options: dict = field(default_factory=lambda: {"hvac_action": "heating_curve"})
