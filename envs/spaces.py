"""The gymnasium spaces of the district's arrays (float32 boxes), which the adapters declare."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from .observations import LOOP_NAME, observation_names, state_names

# The bounds of the features that have them (the others are unbounded): the setpoint loop's
# load-curve x is clipped to [0, 1] (envs/hvac.py `setpoint_curve_action`); in a district that
# does both its signed power fraction to [-1, 1] (`BOTH_BOUNDS`).
BOUNDS = {LOOP_NAME: (0.0, 1.0)}
BOTH_BOUNDS = {LOOP_NAME: (-1.0, 1.0)}


def box(low, high, n: int) -> spaces.Box:
    """A float32 box of `n` values, each in [low, high]."""
    return spaces.Box(low=np.full(n, low, np.float32), high=np.full(n, high, np.float32), dtype=np.float32)


def named_box(names, both: bool = False) -> spaces.Box:
    """A float32 box over the features `names`, each in its `BOUNDS` (`BOTH_BOUNDS` first where the
    district does both sides; unbounded where it has none)."""
    bounds = {**BOUNDS, **BOTH_BOUNDS} if both else BOUNDS
    low, high = zip(*(bounds.get(name, (-np.inf, np.inf)) for name in names))
    return spaces.Box(low=np.array(low, np.float32), high=np.array(high, np.float32), dtype=np.float32)


def observation_space(observe_loop: bool = False, both: bool = False) -> spaces.Box:
    """A building agent's observation (`observation_names(observe_loop)`: `OBS_NAMES`, unbounded, then the loop's x)."""
    return named_box(observation_names(observe_loop), both)


def state_space(n_buildings: int, observe_loop: bool = False, both: bool = False) -> spaces.Box:
    """The district state (`state_names(N, observe_loop)`)."""
    return named_box(state_names(n_buildings, observe_loop), both)


def building_action_space(low, high) -> spaces.Box:
    """A building agent's `[hvac, battery]`: `low`, `high` are the two bounds of each, (2,)."""
    return spaces.Box(low=np.asarray(low, np.float32), high=np.asarray(high, np.float32), dtype=np.float32)
