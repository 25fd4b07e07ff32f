"""The learners' starting point as a leaderboard row: every heat pump held at the midpoint of the
heating curve, batteries idle.

In the learners' default meaning of the hvac action (envs/hvac.py, `heating_curve`), x = 0.5 is
each house's load line calibrated on the train period, and a freshly initialised policy acts
close to it. A learner's row is worth reading against this one: what it learned, against what
the action's meaning gave it for free. It has no feedback on the indoor temperature.
`midpoint_setpoint` is the same row in the `setpoint` meaning (the band's middle, 22 degC in
heating, held by the loop), the yardstick of the learners that act in it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coordbench.controller import Controller
from coordbench.envs.parallel_env import CENTRAL
from coordbench.registry import register


@register("midpoint", learns=False, drives=("building", "central"))
@dataclass(frozen=True, kw_only=True)
class MidpointConfig:
    """Every heat pump at the heating curve's midpoint (each house's calibrated load line), batteries idle."""

    hvac_action = "heating_curve"  # not an option: the row is defined by this meaning of the action
    x: float = 0.5  # the point of the curve (0.5: the load line), as a magnitude of the district's hvac range

    def build(self, env) -> "Midpoint":
        return Midpoint(self, env)


@register("midpoint_setpoint", learns=False, drives=("building", "central"), in_leaderboard=False)
@dataclass(frozen=True, kw_only=True)
class MidpointSetpointConfig(MidpointConfig):
    """Every house's setpoint at the comfort band's middle, held by the setpoint loop, batteries idle:
    what the `setpoint` meaning of the action gives a learner (`mappo_setpoint`) for free."""

    hvac_action = "setpoint"


class Midpoint(Controller):
    def __init__(self, cfg: MidpointConfig, env):
        self.cfg = cfg
        self.reset(env)

    def reset(self, env) -> None:
        self.agents, self.central, self.sign = list(env.building_agents), env.central_agent, env.hvac_sign

    def act(self, observations, infos=None) -> dict:
        hvac = np.float32(self.sign * self.cfg.x)  # heating [0, 1], cooling [-1, 0]
        if self.central:
            out = {a: np.array([hvac], np.float32) for a in self.agents}
            out[CENTRAL] = np.zeros(len(self.agents), np.float32)
            return out
        return {a: np.array([hvac, 0.0], np.float32) for a in self.agents}
