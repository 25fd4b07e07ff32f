"""The district QP, built once with cvxpy Parameters (DPP) and re-solved every hour.

Over hours j = 0 .. H-1 from now, for N buildings (all constraints are whole matrices, never a
scalar constraint per building and hour: that makes cvxpy's canonicalisation 100x slower):

    y_j   = other_j + sum_i p_ij + sum_i P_i |u_ij|                      district load, kWh
    T_ij+1 = a_i T_ij + b_i Tout_j + c_i P_i u_ij + d_i + e_i             first-order thermal model
    SOC_ij+1 = SOC_ij + p_ij / E_i,  0 <= SOC <= 1,  |p_ij| <= Pb_i        battery, kWh
    Tmin - s <= T <= Tmax + s,  s >= 0,  0 <= u <= 1 (heating) or -1 <= u <= 0 (cooling)

In a district's one season u keeps one sign, so |u| = sign u is linear and the problem stays a QP.
In a district that does both, u = u_h + u_c with 0 <= u_h <= 1 on the heating device (P_h, c_h)
and -1 <= u_c <= 0 on the cooling device (P_c, c_c): the model's input is c_h P_h u_h + c_c P_c u_c
and the energy drawn P_h u_h - P_c u_c. CityLearn takes one signed action per house and hour, so
a plan that heats and cools at once (which a reference above the load would pay for) cannot be
applied: each hour is solved twice, the second time with each house-hour held to the side of the
first solution's net thermal input (a side cut to zero through `allow_*` parameters).

    min  w_track sum_j (y_j - r_j)^2 + w_comfort sum s + w_slack sum s^2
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
import scipy.sparse as sp

from coordbench.metrics import band_bounds

from .identify import ThermalModel

OK_STATUSES = ("optimal",)
# Measured on vermont25 (benchmarks/mpc_solvers.py): without iterative refinement Clarabel is
# 1.4x faster at the same objective (to 1e-9 relative); 1e-6 tolerances are still 100x tighter
# than the original study's OSQP eps of 1e-4. User options override these.
SOLVER_DEFAULTS = {"CLARABEL": {"iterative_refinement_enable": False, "tol_gap_abs": 1e-6, "tol_gap_rel": 1e-6,
                                "tol_feas": 1e-6}}


@dataclass(frozen=True, kw_only=True)
class Weights:
    w_track: float = 0.5  # per kWh^2 of district tracking error
    w_comfort: float = 300.0  # per K of comfort-band violation, per building and hour
    w_slack: float = 50.0  # per K^2 of the same slack (makes large violations dearer still)
    w_ctrl: float = 0.1  # per squared action (heat-pump fraction, battery fraction of nominal power)
    w_rate: float = 100.0  # per squared hour-to-hour change of a heat-pump fraction


@dataclass(frozen=True, kw_only=True)
class Solution:
    status: str
    objective: float
    solve_time_ms: float  # wall clock around the whole solve (Clarabel's own timer is stale with parameters)
    hvac: np.ndarray | None  # (N,) first-hour heat-pump fraction (signed: < 0 cools), or None when not ok
    battery_kwh: np.ndarray | None  # (N,) first-hour battery energy, kWh (> 0 charges)

    @property
    def ok(self) -> bool:
        return self.status in OK_STATUSES


def _difference_gram(n: int, h: int) -> sp.csc_matrix:
    """Q with vec(u)' Q vec(u) = sum_i sum_j>=1 (u_ij - u_ij-1)^2, vec column-major (N x H); the
    first hour's step from the applied action is a variable of its own (`DistrictQP`)."""
    eye = sp.identity(n * h, format="csr")
    shift = sp.eye(n * h, k=-n, format="csr")  # row (i, j) picks (i, j-1)
    d = (eye - shift)[n:]  # rows j >= 1
    return (d.T @ d).tocsc()


class DistrictQP:
    """The MPC problem for one district; `solve()` takes the current state and forecasts."""

    def __init__(self, *, hvac_kw: np.ndarray, battery_kwh: np.ndarray, battery_kw: np.ndarray, band: tuple[float, float],
                 horizon: int, weights: Weights, model: ThermalModel | None = None, hvac: bool = True,
                 hvac_bounds: tuple[float, float] = (0.0, 1.0), solver: str = "CLARABEL",
                 solver_options: dict | None = None, equity_weight: float = 0.0, cool_kw: np.ndarray | None = None):
        n, h = len(battery_kwh), horizon
        if horizon < 1:
            raise ValueError(f"MPC horizon must be >= 1, got {horizon}")
        if hvac and model is None:
            raise ValueError("the heat-pump MPC needs a thermal model")
        if tuple(hvac_bounds) not in ((0.0, 1.0), (-1.0, 0.0), (-1.0, 1.0)):
            raise ValueError(f"hvac_bounds must be (0, 1) (heating), (-1, 0) (cooling) or (-1, 1) (both), "
                             f"got {hvac_bounds!r}")
        self.n, self.horizon, self.hvac = n, h, hvac
        self.bounds = tuple(float(v) for v in hvac_bounds)
        self.both = self.bounds == (-1.0, 1.0)
        if hvac and self.both and cool_kw is None:
            raise ValueError("a heat-pump MPC that heats and cools needs the cooling devices' power (cool_kw)")
        hvac_sign = 1 if self.bounds[1] > 0 else -1
        self.solver = solver
        self.solver_options = {**SOLVER_DEFAULTS.get(solver.upper(), {}), **(solver_options or {})}
        self.battery_kw = np.asarray(battery_kw, dtype=float)
        self.soc0 = cp.Parameter(n, name="soc0")
        self.other = cp.Parameter(h, name="other_load_kwh")
        self.reference = cp.Parameter(h, name="reference_kwh")
        col = lambda v: np.asarray(v, dtype=float)[:, None]  # noqa: E731
        low, high = band_bounds(band)  # one band's numbers, or a column per house
        if np.ndim(low):
            low, high = col(low), col(high)
        # Decisions are the actions themselves (battery as a fraction of nominal power), bounded
        # as variables, and every state is a variable tied by a sparse recursion: this keeps the
        # KKT system sparse and lets the squared-action terms go straight into the Hessian.
        self.b = cp.Variable((n, h), name="battery_frac", bounds=[-1, 1])
        energy_b = cp.multiply(col(self.battery_kw), self.b)  # kWh into (> 0) the battery
        soc = cp.Variable((n, h), name="soc", bounds=[0, 1])  # after hours 0 .. H-1
        cons = [soc == cp.hstack([self.soc0[:, None], soc[:, :-1]]) + cp.multiply(col(1.0 / battery_kwh), energy_b)]
        load = self.other + cp.sum(energy_b, axis=0)
        cost = weights.w_ctrl * cp.sum_squares(self.b)
        if hvac:
            self.temp0 = cp.Parameter(n, name="temp0_c")
            self.t_out = cp.Parameter(h, name="t_out_c")
            self.offset = cp.Parameter(n, name="offset_k")
            self.u_prev = cp.Parameter(n, name="hvac_prev")
            # the first hour's step from the applied action, u_i0 - u_prev_i: a variable tied by an equality
            # whose right-hand side holds the parameter. As a linear cost term (-2 w_rate u_prev'u_0) the
            # parameter would sit in the objective, whose DPP tensor cvxpy builds in memory quadratic in N
            # (97 MB at N = 1,000 for this term alone, against 2 MB as a constraint).
            step0 = cp.Variable(n, name="hvac_step0")
            if not self.both:
                u_flat = cp.Variable(n * h, name="hvac", bounds=list(self.bounds))  # 1-D: quad_form needs no auxiliary copy
                self.u = cp.reshape(u_flat, (n, h), order="F")
            else:
                uh_flat = cp.Variable(n * h, name="hvac_heat", bounds=[0.0, 1.0])
                uc_flat = cp.Variable(n * h, name="hvac_cool", bounds=[-1.0, 0.0])
                self.u_heat = cp.reshape(uh_flat, (n, h), order="F")
                self.u_cool = cp.reshape(uc_flat, (n, h), order="F")
                self.u = self.u_heat + self.u_cool  # the applied (net) action
            temp = cp.Variable((n, h), name="temp_c")  # after hours 0 .. H-1
            # One slack per building and hour serves both sides: T cannot be below Tmin and above Tmax at once.
            slack = cp.Variable((n, h), name="slack", nonneg=True)
            if not self.both:
                energy = cp.multiply(col(hvac_kw), self.u)  # signed: < 0 removes heat
                heat_in = cp.multiply(col(model.c), energy)
                drawn = cp.sum(energy, axis=0)
                drawn = drawn if hvac_sign > 0 else -drawn  # the electric energy drawn, >= 0
                # w_ctrl sum u^2 + w_rate sum_j>=1 (u_j - u_j-1)^2 as one quadratic form in vec(u)
                control = cp.quad_form(u_flat, weights.w_rate * _difference_gram(n, h) + weights.w_ctrl * sp.identity(n * h),
                                       assume_PSD=True)
                cons.append(step0 == u_flat[:n] - self.u_prev)
            else:
                # 1 where a side may run, 0 where the second solve holds the house-hour to the other side
                self.allow_heat = cp.Parameter(n * h, name="allow_heat", nonneg=True)
                self.allow_cool = cp.Parameter(n * h, name="allow_cool", nonneg=True)
                energy_h, energy_c = cp.multiply(col(hvac_kw), self.u_heat), cp.multiply(col(cool_kw), self.u_cool)
                # each side's thermal input per unit of its action, K (N,)
                self._gains = (np.asarray(model.c) * hvac_kw, np.asarray(model.cool_gain) * cool_kw)
                heat_in = cp.multiply(col(model.c), energy_h) + cp.multiply(col(model.cool_gain), energy_c)
                drawn = cp.sum(energy_h, axis=0) - cp.sum(energy_c, axis=0)
                # the rate term on the net action, the control term on each device's
                control = (cp.quad_form(uh_flat + uc_flat, weights.w_rate * _difference_gram(n, h), assume_PSD=True)
                           + weights.w_ctrl * (cp.sum_squares(uh_flat) + cp.sum_squares(uc_flat)))
                cons.append(step0 == uh_flat[:n] + uc_flat[:n] - self.u_prev)
                cons += [uh_flat <= self.allow_heat, uc_flat >= -self.allow_cool]
            cons += [temp == cp.multiply(col(model.a), cp.hstack([self.temp0[:, None], temp[:, :-1]]))
                     + col(model.b) @ self.t_out[None, :] + heat_in
                     + (col(model.d) + self.offset[:, None]) @ np.ones((1, h)),
                     temp >= low - slack, temp <= high + slack]
            load = load + drawn
            # the rate term's first hour, w_rate sum_i (u_i0 - u_prev_i)^2
            cost += (weights.w_comfort * cp.sum(slack) + weights.w_slack * cp.sum_squares(slack) + control
                     + weights.w_rate * cp.sum_squares(step0))
            if equity_weight > 0:
                # min-max comfort (an equity constraint in the objective): the worst house's slack
                # summed over the horizon, K.h, bounds every house's from above
                worst = cp.Variable(name="worst_slack_kh", nonneg=True)
                cons.append(cp.sum(slack, axis=1) <= worst)
                cost += equity_weight * worst
        # The district load as its own variable keeps the KKT system sparse: squaring the sum over
        # buildings directly would couple every pair of decisions in an hour (a dense Hessian).
        y = cp.Variable(h, name="district_load_kwh")
        cons.append(y == load)
        cost += weights.w_track * cp.sum_squares(y - self.reference)
        self.problem = cp.Problem(cp.Minimize(cost), cons)
        self._clarabel = None
        if not self.problem.is_dpp():
            raise AssertionError("the district QP must be DPP so that re-solves skip canonicalisation")

    def _solve_clarabel(self) -> None:
        """Re-solve with one persistent Clarabel solver. Every parameter here enters only the
        linear cost and the constraints' right-hand side, so after cvxpy's DPP update only q and b
        are handed over (cvxpy's own path re-sends P and A as well: 9 ms of 45 at 100 houses)."""
        import clarabel

        data, chain, inverse = self.problem.get_problem_data(cp.CLARABEL)
        a, p = data["A"], data.get("P")
        same = (self._clarabel is not None and self._clarabel.is_data_update_allowed()
                and np.array_equal(a.data, self._a_data) and (p is None or np.array_equal(p.data, self._p_data)))
        if same:
            self._clarabel.update(q=data["c"], b=data["b"])
        else:
            dims = data["dims"]
            if dims.soc or dims.psd or dims.exp or dims.p3d:
                raise AssertionError("the district QP has only zero and non-negative cones")
            settings = clarabel.DefaultSettings()
            settings.verbose = False
            for key, value in self.solver_options.items():
                setattr(settings, key, value)
            n = data["c"].size
            p_up = sp.triu(p).tocsc() if p is not None else sp.csc_matrix((n, n))
            self._clarabel = clarabel.DefaultSolver(p_up, data["c"], a.tocsc(), data["b"],
                                                    [clarabel.ZeroConeT(dims.zero), clarabel.NonnegativeConeT(dims.nonneg)],
                                                    settings)
            self._a_data, self._p_data = a.data.copy(), None if p is None else p.data.copy()
        self.problem.unpack_results(self._clarabel.solve(), chain, inverse)

    def _solve_once(self, warm_start: bool) -> str:
        """One solve with the parameters as set; its status."""
        try:
            if self.solver.upper() == "CLARABEL":
                self._solve_clarabel()
            else:
                self.problem.solve(solver=self.solver, warm_start=warm_start, **self.solver_options)
            return self.problem.status
        except cp.error.SolverError as err:
            return f"solver_error: {str(err).splitlines()[0][:120]}"

    def max_violation(self) -> float:
        """Largest constraint or bound violation of the last solution (for solver comparisons)."""
        worst = max((float(np.max(c.violation())) for c in self.problem.constraints), default=0.0)
        for v in self.problem.variables():
            lo, hi = v.attributes["bounds"] or (None, None)
            if lo is not None:
                worst = max(worst, float(np.max(lo - v.value)), float(np.max(v.value - hi)))
            if v.attributes["nonneg"]:
                worst = max(worst, float(np.max(-v.value)))
        return worst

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
        if self.hvac and self.both:
            self.allow_heat.value = self.allow_cool.value = np.ones(self.n * self.horizon)
        status = self._solve_once(warm_start)
        if self.hvac and self.both and status in OK_STATUSES:
            # the second solve: each house-hour on the side of the first plan's net thermal input
            net = self._gains[0][:, None] * self.u_heat.value + self._gains[1][:, None] * self.u_cool.value
            heat = (net >= 0).ravel(order="F").astype(float)
            self.allow_heat.value, self.allow_cool.value = heat, 1.0 - heat
            status = self._solve_once(warm_start)
        elapsed = (time.perf_counter() - start) * 1e3
        if status not in OK_STATUSES:
            return Solution(status=status, objective=float("nan"), solve_time_ms=elapsed, hvac=None, battery_kwh=None)
        objective = float(self.problem.value)
        return Solution(status=status, objective=objective, solve_time_ms=elapsed,
                        hvac=np.clip(self.u.value[:, 0], *self.bounds) if self.hvac else None,
                        battery_kwh=self.battery_kw * np.clip(self.b.value[:, 0], -1.0, 1.0))
