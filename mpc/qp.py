"""The district QP, built once with cvxpy Parameters (DPP) and re-solved every hour.

Over hours j = 0 .. H-1 from now, for N buildings (all constraints are whole matrices, never a
scalar constraint per building and hour: that makes cvxpy's canonicalisation 100x slower):

    y_j   = other_j + sum_i p_ij + sum_i P_i u_ij                        district load, kWh
    T_ij+1 = a_i T_ij + b_i Tout_j + c_i P_i u_ij + d_i + e_i             first-order thermal model
    SOC_ij+1 = SOC_ij + p_ij / E_i,  0 <= SOC <= 1,  |p_ij| <= Pb_i        battery, kWh
    Tmin - s_lo <= T <= Tmax + s_hi,  s >= 0,  0 <= u <= 1

    min  w_track sum_j (y_j - r_j)^2 + w_comfort sum (s_lo + s_hi) + w_slack sum (s_lo^2 + s_hi^2)
         + w_ctrl (sum u^2 + sum (p / Pb)^2) + w_rate sum_j (u_ij - u_ij-1)^2

The rate term (u_i,-1 = the action applied last hour) is ours, not the SPEC's: without it the
MPC exploits its first-order model with on/off pulses, under which CityLearn's LSTM swings by
10 K and more (the brief's bang-bang warning), far outside the regime the model was fitted in.

With `hvac=False` (the battery MPC) the heat pumps are not decisions: `other_j` then carries the
forecast of everything but the batteries, and only the battery terms remain.

`e_i` is the offset-free correction (K per hour): the controller's running estimate of the
model's one-step error, held constant over the horizon, so that a biased model does not leave
a steady offset from the comfort band.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from .identify import ThermalModel

OK_STATUSES = ("optimal",)


@dataclass(frozen=True, kw_only=True)
class Weights:
    w_track: float = 0.5  # per kWh^2 of district tracking error
    w_comfort: float = 300.0  # per K of comfort-band violation, per building and hour
    w_slack: float = 50.0  # per K^2 of the same slack (makes large violations dearer still)
    w_ctrl: float = 0.1  # per squared action (heat-pump fraction, battery fraction of nominal power)
    w_rate: float = 10.0  # per squared hour-to-hour change of a heat-pump fraction


@dataclass(frozen=True, kw_only=True)
class Solution:
    status: str
    objective: float
    solve_time_ms: float  # wall clock around the whole solve (Clarabel's own timer is stale with parameters)
    hvac: np.ndarray | None  # (N,) first-hour heat-pump fraction, or None when not ok
    battery_kwh: np.ndarray | None  # (N,) first-hour battery energy, kWh (> 0 charges)

    @property
    def ok(self) -> bool:
        return self.status in OK_STATUSES


class DistrictQP:
    """The MPC problem for one district; `solve()` takes the current state and forecasts."""

    def __init__(self, *, hvac_kw: np.ndarray, battery_kwh: np.ndarray, battery_kw: np.ndarray, band: tuple[float, float],
                 horizon: int, weights: Weights, model: ThermalModel | None = None, hvac: bool = True,
                 solver: str = "CLARABEL", solver_options: dict | None = None):
        n, h = len(battery_kwh), horizon
        if horizon < 1:
            raise ValueError(f"MPC horizon must be >= 1, got {horizon}")
        if hvac and model is None:
            raise ValueError("the heat-pump MPC needs a thermal model")
        self.n, self.horizon, self.hvac = n, h, hvac
        self.solver, self.solver_options = solver, dict(solver_options or {})
        self.battery_kw = np.asarray(battery_kw, dtype=float)
        self.soc0 = cp.Parameter(n, name="soc0")
        self.other = cp.Parameter(h, name="other_load_kwh")
        self.reference = cp.Parameter(h, name="reference_kwh")
        self.p = cp.Variable((n, h), name="battery_kwh")
        cum = np.triu(np.ones((h, h)))  # (p @ cum)[:, j] = sum of p over hours 0..j
        soc = self.soc0[:, None] @ np.ones((1, h)) + cp.multiply(1.0 / battery_kwh[:, None], self.p) @ cum
        frac = cp.multiply(1.0 / np.maximum(self.battery_kw, 1e-9)[:, None], self.p)
        load = self.other + cp.sum(self.p, axis=0)
        cons = [soc >= 0, soc <= 1, cp.abs(self.p) <= self.battery_kw[:, None]]
        cost = weights.w_ctrl * cp.sum_squares(frac)
        if hvac:
            self.temp0 = cp.Parameter(n, name="temp0_c")
            self.t_out = cp.Parameter(h, name="t_out_c")
            self.offset = cp.Parameter(n, name="offset_k")
            self.u_prev = cp.Parameter(n, name="hvac_prev")
            self.u = cp.Variable((n, h), name="hvac", bounds=[0, 1])
            temp = cp.Variable((n, h), name="temp_c")  # after hours 0 .. H-1
            s_lo = cp.Variable((n, h), name="slack_lo", nonneg=True)
            s_hi = cp.Variable((n, h), name="slack_hi", nonneg=True)
            col = lambda v: np.asarray(v, dtype=float)[:, None]  # noqa: E731
            before = cp.hstack([self.temp0[:, None], temp[:, :-1]])
            energy = cp.multiply(col(hvac_kw), self.u)
            cons += [temp == cp.multiply(col(model.a), before) + col(model.b) @ self.t_out[None, :]
                     + cp.multiply(col(model.c), energy) + (col(model.d) + self.offset[:, None]) @ np.ones((1, h)),
                     temp >= band[0] - s_lo, temp <= band[1] + s_hi]
            load = load + cp.sum(energy, axis=0)
            cost += (weights.w_comfort * cp.sum(s_lo + s_hi) + weights.w_slack * (cp.sum_squares(s_lo) + cp.sum_squares(s_hi))
                     + weights.w_ctrl * cp.sum_squares(self.u)
                     + weights.w_rate * cp.sum_squares(self.u - cp.hstack([self.u_prev[:, None], self.u[:, :-1]])))
        cost += weights.w_track * cp.sum_squares(load - self.reference)
        self.problem = cp.Problem(cp.Minimize(cost), cons)
        if not self.problem.is_dpp():
            raise AssertionError("the district QP must be DPP so that re-solves skip canonicalisation")

    def solve(self, *, soc0: np.ndarray, other_load_kwh: np.ndarray, reference_kwh: np.ndarray,
              temp0_c: np.ndarray | None = None, t_out_c: np.ndarray | None = None, offset_k: np.ndarray | None = None,
              hvac_prev: np.ndarray | None = None, warm_start: bool = True) -> Solution:
        self.soc0.value = np.clip(np.asarray(soc0, dtype=float), 0.0, 1.0)
        self.other.value = np.asarray(other_load_kwh, dtype=float)
        self.reference.value = np.asarray(reference_kwh, dtype=float)
        if self.hvac:
            self.temp0.value = np.asarray(temp0_c, dtype=float)
            self.t_out.value = np.asarray(t_out_c, dtype=float)
            self.offset.value = np.zeros(self.n) if offset_k is None else np.asarray(offset_k, dtype=float)
            self.u_prev.value = np.zeros(self.n) if hvac_prev is None else np.asarray(hvac_prev, dtype=float)
        start = time.perf_counter()
        try:
            self.problem.solve(solver=self.solver, warm_start=warm_start, **self.solver_options)
            status = self.problem.status
        except cp.error.SolverError as err:
            status = f"solver_error: {str(err).splitlines()[0][:120]}"
        elapsed = (time.perf_counter() - start) * 1e3
        if status not in OK_STATUSES:
            return Solution(status=status, objective=float("nan"), solve_time_ms=elapsed, hvac=None, battery_kwh=None)
        return Solution(status=status, objective=float(self.problem.value), solve_time_ms=elapsed,
                        hvac=np.clip(self.u.value[:, 0], 0.0, 1.0) if self.hvac else None,
                        battery_kwh=np.clip(self.p.value[:, 0], -self.battery_kw, self.battery_kw))
