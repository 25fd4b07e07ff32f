"""Rule-based controller: time-of-use battery schedule plus a weather-compensated hysteresis
thermostat on the comfort band (the SPEC's RBC baseline; no learning, no model).

The SPEC writes the heating law. In a cooling district (`hvac_mode: cooling`) the thermostat
runs its mirror image: the feed-forward grows with the outdoor temperature above a balance
point, the thermostat switches to the high level after the house rose above the band and to the
low level after it fell below it, and the action is negative (CityLearn's cooling sign). In a
district that does both (`hvac_mode: both`) it is a dual thermostat on a ladder of four levels,
heating high, heating low, cooling low, cooling high (each side's feed-forward and deadband as
above): every hour the house is below the band it climbs one rung towards heating high, every
hour above the band it steps one rung towards cooling high, and inside the band it holds. So it
heats below the band and cools above it, and passes through each side's low level first, as each
one-side law does when the house crosses the band."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coordbench.controller import Controller
from coordbench.metrics import band_bounds
from coordbench.envs.observations import OBS_INDEX
from coordbench.envs.parallel_env import CENTRAL
from coordbench.registry import register

_T, _TOUT = OBS_INDEX["indoor_temp_c"], OBS_INDEX["outdoor_temp_c"]
_HS, _HC = OBS_INDEX["hour_sin"], OBS_INDEX["hour_cos"]


def hour_label(obs: np.ndarray) -> int:
    """Recover the dataset's hour label h in 1..24 (hour ending at h) from its sin/cos features."""
    h = int(round(np.arctan2(obs[_HS], obs[_HC]) * 24 / (2 * np.pi))) % 24
    return 24 if h == 0 else h


@register("rbc", drives=("building", "central"))
@dataclass(frozen=True, kw_only=True)
class RBCConfig:
    """Time-of-use battery + weather-compensated hysteresis thermostat (SPEC baseline)."""

    # Hour labels h (hour ending at h): 22:00-08:00 charges, 14:00-21:00 discharges.
    charge_hours: tuple[int, ...] = (23, 24, 1, 2, 3, 4, 5, 6, 7, 8)
    discharge_hours: tuple[int, ...] = (15, 16, 17, 18, 19, 20, 21)
    gain: float = 0.7  # g: feed-forward heat-pump fraction at the design temperature
    deadband: float = 0.3  # d: ON runs at a_ff (1 + d), OFF at a_ff (1 - d)
    # outdoor design temperature, degC; None: the district's `heating_design_c` (the SPEC's -20)
    heat_design_c: float | None = None
    t_set_c: float = 20.0  # feed-forward zero point, degC
    # The cooling law's own parameters, chosen on July (train) runs of vermont25_summer only. Its
    # zero point is below the band: solar and internal gains keep the Vermont houses needing
    # cooling down to 12-15 degC outdoors (their July-August cooling demand, daily means). Its
    # levels lie further apart than heating's: the autosized cooling devices differ more in how
    # much of their power the band needs, and with d_c = 0.3 some houses sat below the band on the
    # low level while others sat above it on the high one (July exceedance 26 %; 11 % at 0.7).
    cooling_gain: float = 0.4  # g_c: feed-forward cooling fraction at the cooling design temperature
    cool_design_c: float | None = None  # for cooling, degC; None: the district's `cooling_design_c` (32)
    t_cool_zero_c: float = 12.0  # cooling feed-forward zero point, degC
    cooling_deadband: float = 0.7  # d_c: high level a_ff (1 + d_c), low level a_ff (1 - d_c)
    hvac_action = "power"  # not an option: the law is written in heat-pump power fractions (envs/hvac.py)

    def build(self, env) -> "RBC":
        return RBC(self, env)

    def feed_forward(self, t_out_c: np.ndarray, mode: str = "heating", design_c: float | None = None) -> np.ndarray:
        """Heating: a_ff = clip(g (T_set - T_out) / (T_set - T_design), 0, 1); cooling:
        a_ff = clip(g_c (T_out - T_zero) / (T_cool_design - T_zero), 0, 1) (a magnitude). T_design
        is `design_c` (the district's) where this config leaves its own None."""
        if mode == "heating":
            t_design = self.heat_design_c if self.heat_design_c is not None else (-20.0 if design_c is None else design_c)
            return np.clip(self.gain * (self.t_set_c - t_out_c) / (self.t_set_c - t_design), 0.0, 1.0)
        t_design = self.cool_design_c if self.cool_design_c is not None else (32.0 if design_c is None else design_c)
        return np.clip(self.cooling_gain * (t_out_c - self.t_cool_zero_c) / (t_design - self.t_cool_zero_c), 0.0, 1.0)


class RBC(Controller):
    def __init__(self, cfg: RBCConfig, env):
        self.cfg = cfg
        self.reset(env)

    def reset(self, env) -> None:
        self.agents = list(env.building_agents)
        self.central = env.central_agent
        self.band = env.house_bands
        self.mode, self.sign = env.hvac_mode, env.hvac_sign
        self.design_c = {"heating": env.district.heating_design_c, "cooling": env.district.cooling_design_c}
        # Spread evenly: C/10 per off-peak hour, C/7 per peak hour, as a fraction of nominal power.
        self.charge = env.battery_capacity_kwh / len(self.cfg.charge_hours) / env.battery_nominal_kw
        self.discharge = env.battery_capacity_kwh / len(self.cfg.discharge_hours) / env.battery_nominal_kw
        self.on = None  # thermostat state per building (high level), set from the first observation

    def battery(self, hour: int) -> np.ndarray:
        if hour in self.cfg.charge_hours:
            return self.charge
        if hour in self.cfg.discharge_hours:
            return -self.discharge
        return np.zeros_like(self.charge)

    def hvac(self, temp_c: np.ndarray, t_out_c: np.ndarray) -> np.ndarray:
        """Heat-pump power fractions, signed as the district's mode."""
        lo, hi = band_bounds(self.band)  # one band, or one per house
        if self.mode == "both":
            return self._dual(temp_c, t_out_c, lo, hi)
        # Heating: high level after the house fell below the band, low after it rose above it;
        # cooling the other way round.
        switch_on, switch_off = (temp_c < lo, temp_c > hi) if self.sign > 0 else (temp_c > hi, temp_c < lo)
        if self.on is None:  # start on the high level on the band's half that the heat pump pushes away from
            self.on = self.sign * (temp_c - 0.5 * (lo + hi)) < 0
        self.on = np.where(switch_on, True, np.where(switch_off, False, self.on))
        a_ff = self.cfg.feed_forward(t_out_c, self.mode, self.design_c[self.mode])
        d = self.cfg.deadband if self.sign > 0 else self.cfg.cooling_deadband
        return self.sign * np.clip(np.where(self.on, a_ff * (1 + d), a_ff * (1 - d)), 0.0, 1.0)

    # The dual thermostat's rungs: +2 heating high, +1 heating low, -1 cooling low, -2 cooling high.
    _RUNG_UP = {-2: -1, -1: 1, 1: 2, 2: 2}

    def _dual(self, temp_c: np.ndarray, t_out_c: np.ndarray, lo, hi) -> np.ndarray:
        if self.on is None:  # start on the high level of the side that pushes away from the band's nearer half
            self.on = np.where(temp_c < 0.5 * (lo + hi), 2, -2)
        up = np.vectorize(self._RUNG_UP.get)(self.on)
        down = -np.vectorize(self._RUNG_UP.get)(-self.on)
        self.on = np.where(temp_c < lo, up, np.where(temp_c > hi, down, self.on))
        cfg = self.cfg
        heat = cfg.feed_forward(t_out_c, "heating", self.design_c["heating"])
        cool = cfg.feed_forward(t_out_c, "cooling", self.design_c["cooling"])
        level = {2: heat * (1 + cfg.deadband), 1: heat * (1 - cfg.deadband),
                 -1: -cool * (1 - cfg.cooling_deadband), -2: -cool * (1 + cfg.cooling_deadband)}
        return np.clip(np.select([self.on == r for r in level], list(level.values())), -1.0, 1.0)

    def act(self, observations, infos=None) -> dict:
        obs = np.stack([observations[a] for a in self.agents])
        hvac = self.hvac(obs[:, _T].astype(float), obs[:, _TOUT].astype(float))
        battery = self.battery(hour_label(obs[0]))
        if self.central:
            out = {a: np.array([hvac[i]], np.float32) for i, a in enumerate(self.agents)}
            out[CENTRAL] = battery.astype(np.float32)
            return out
        return {a: np.array([hvac[i], battery[i]], np.float32) for i, a in enumerate(self.agents)}
