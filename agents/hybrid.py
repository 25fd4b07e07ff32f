"""The hierarchical hybrid (SPEC): the battery MPC as `central` sets every battery to make the
district track r_k; per-building I-SAC agents set the heat pumps, trained with the MPC acting."""

from __future__ import annotations

from dataclasses import dataclass

from coordbench.groups import GroupedConfig
from coordbench.registry import register


@register("hybrid", learns=True, on_policy=False, needs_state=True, drives=("building", "central"), central_agent=True,
          seeds_together=True)
@dataclass(frozen=True, kw_only=True)
class HybridConfig(GroupedConfig):
    """Hybrid MPC-SAC: battery MPC as `central` (all batteries), I-SAC per building on heat pumps."""

    building: str = "isac"
    central: str = "battery_mpc"
