"""The learners' starting point as a leaderboard row: every house held at the midpoint of the
learners' default hvac action, batteries idle.

In that meaning (envs/hvac.py, `setpoint`), x = 0.5 is the comfort band's middle (22 degC in
heating) held by each house's setpoint loop, and a freshly initialised policy acts close to it. A
learner's row is worth reading against this one: what it learned, against what the action's
meaning gave it for free. `midpoint_heating_curve` is the same row in the `heating_curve` meaning
(each house's calibrated load line, no feedback on the indoor temperature), the yardstick of the
`*_heating_curve` variants.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coordbench.controller import Controller
from coordbench.envs.hvac import DEFAULT_HVAC_ACTION
from coordbench.envs.parallel_env import CENTRAL
from coordbench.registry import register


@register("midpoint", learns=False, drives=("building", "central"))
@dataclass(frozen=True, kw_only=True)
class MidpointConfig:
    """Every house's setpoint at the comfort band's middle, held by its setpoint loop, batteries idle."""

    hvac_action: str = DEFAULT_HVAC_ACTION  # the meaning whose midpoint it holds: the learners' default
    # the action's point as a fraction of the district's hvac range, towards more heat (more cooling
    # in a cooling district; `DistrictConfig.hvac_action_at`): 0.5 is its middle, the band's middle
    x: float = 0.5

    def build(self, env) -> "Midpoint":
        return Midpoint(self, env)


class Midpoint(Controller):
    def __init__(self, cfg: MidpointConfig, env):
        self.cfg = cfg
        self.reset(env)

    def reset(self, env) -> None:
        self.agents, self.central = list(env.building_agents), env.central_agent
        self.action = np.float32(env.district.hvac_action_at(self.cfg.x))  # heating x, cooling -x, both 2x - 1

    def act(self, observations, infos=None) -> dict:
        hvac = self.action
        if self.central:
            out = {a: np.array([hvac], np.float32) for a in self.agents}
            out[CENTRAL] = np.zeros(len(self.agents), np.float32)
            return out
        return {a: np.array([hvac, 0.0], np.float32) for a in self.agents}
