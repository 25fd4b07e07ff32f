"""The uncontrolled baseline as a leaderboard row (CityLearn's `BaselineAgent`, see envs/uncontrolled.py)."""

from __future__ import annotations

from dataclasses import dataclass

from coordbench.registry import register


@register("baseline", passive=True, drives=())
@dataclass(frozen=True, kw_only=True)
class BaselineConfig:
    """Uncontrolled district: heat pumps serve the dataset's own demand, batteries idle."""

    def build(self, env):
        raise TypeError("the baseline is not stepped: its traces are the cached uncontrolled run")
