"""Reference signals r_k that the district's aggregate net load should follow.

A reference is anything with `values(baseline) -> array (K,)` in kWh per step, computed from
the period's baseline run. New shapes (time-varying, event-based, ramps) are added by
registering a class here or passing an instance to the env: the env never changes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from .uncontrolled import BaselineRun


@runtime_checkable
class Reference(Protocol):
    def values(self, baseline: BaselineRun) -> np.ndarray:
        """r_k for every step of the period, kWh per step."""


@dataclass(frozen=True, kw_only=True)
class ConstantMeanReference:
    """The SPEC's default: r_k = (1/K) sum_j y_j^base, the mean baseline district load."""

    def values(self, baseline: BaselineRun) -> np.ndarray:
        y = baseline.district_load_kwh
        return np.full_like(y, y.mean())


@dataclass(frozen=True, kw_only=True)
class PeakShaveReference:
    """Time-varying example: the baseline load with every step above its `quantile` capped there."""

    quantile: float = 0.8

    def values(self, baseline: BaselineRun) -> np.ndarray:
        y = baseline.district_load_kwh
        return np.minimum(y, np.quantile(y, self.quantile))


REFERENCES = {"constant_mean": ConstantMeanReference, "peak_shave": PeakShaveReference}


def make_reference(spec: str | Reference) -> Reference:
    if isinstance(spec, Reference) and not isinstance(spec, str):
        return spec
    if spec not in REFERENCES:
        raise ValueError(f"unknown reference {spec!r} (known: {', '.join(REFERENCES)})")
    return REFERENCES[spec]()


def reference_scale(options: dict | None, steps: int) -> np.ndarray:
    """This episode's factor on each hour's r_k, (K,): the reset option `reference_scale` (a
    training randomisation, `agents/training.py` `randomised_reference_options`), else ones."""
    value = (options or {}).get("reference_scale")
    if value is None:
        return np.ones(steps)
    f = np.asarray(value, dtype=float)
    if f.shape != (steps,) or not np.all(np.isfinite(f)) or np.any(f <= 0):
        raise ValueError(f"reference_scale must be positive and finite of shape ({steps},), "
                         f"got shape {f.shape}")
    return f
