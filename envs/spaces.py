"""The gymnasium spaces of the district's arrays (float32 boxes), which the adapters declare."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from .observations import OBS_NAMES, state_size


def box(low, high, n: int) -> spaces.Box:
    """A float32 box of `n` values, each in [low, high]."""
    return spaces.Box(low=np.full(n, low, np.float32), high=np.full(n, high, np.float32), dtype=np.float32)


def observation_space() -> spaces.Box:
    """A building agent's observation (`OBS_NAMES`)."""
    return box(-np.inf, np.inf, len(OBS_NAMES))


def state_space(n_buildings: int) -> spaces.Box:
    """The district state (`state_names(N)`)."""
    return box(-np.inf, np.inf, state_size(n_buildings))


def building_action_space(low, high) -> spaces.Box:
    """A building agent's `[hvac, battery]`: `low`, `high` are the two bounds of each, (2,)."""
    return spaces.Box(low=np.asarray(low, np.float32), high=np.asarray(high, np.float32), dtype=np.float32)
