"""The model-based controllers: identification, the QP against an independent solver, bounds,
comfort, the solver-failure fallback, and the battery MPC as the central agent."""

import json

import numpy as np
import pandas as pd
import pytest

from coordbench.mpc import identify
from coordbench.mpc.qp import DistrictQP, Weights
from coordbench.results import read_run
from coordbench.runner import RunConfig, run

pytestmark = pytest.mark.xdist_group("test_mpc")  # its module-scoped fixtures are built once


def _synthetic(model: identify.ThermalModel, k: int, noise_k: float, seed: int) -> identify.ThermalData:
    rng = np.random.default_rng(seed)
    n = model.a.size
    t_out = -5 + 8 * np.sin(np.arange(k) * 2 * np.pi / 24) + rng.normal(0, 2, k)
    hvac = rng.uniform(0, 3, (k, n))  # kWh per hour
    temp = np.empty((k + 1, n))
    temp[0] = 21.0
    for j in range(k):
        temp[j + 1] = model.step(temp[j], t_out[j], hvac[j]) + rng.normal(0, noise_k, n)
    return identify.ThermalData(temp_c=temp, t_out_c=t_out, hvac_kwh=hvac)


def test_identification_recovers_known_parameters():
    true = identify.ThermalModel(a=np.array([0.9, 0.6, 0.3]), b=np.array([0.05, 0.2, 0.3]),
                                 c=np.array([0.5, 0.8, 1.2]), d=np.array([1.5, 6.0, 12.0]))
    data = _synthetic(true, k=720, noise_k=0.05, seed=1)
    fit = identify.fit(data)
    # Tolerance: 0.02 on a and b, 0.03 K/kWh on c, 0.5 K on d (720 h, 0.05 K process noise).
    np.testing.assert_allclose(fit.a, true.a, atol=0.02)
    np.testing.assert_allclose(fit.b, true.b, atol=0.02)
    np.testing.assert_allclose(fit.c, true.c, atol=0.03)
    np.testing.assert_allclose(fit.d, true.d, atol=0.5)
    # With the true model the 1-step error is the noise itself.
    np.testing.assert_allclose(identify.rmse_ahead(true, data, 1), 0.05, rtol=0.15)
    clean = _synthetic(true, k=100, noise_k=0.0, seed=2)
    assert identify.rmse_ahead(true, clean, 12).max() < 1e-9


def _qp(solver, options=None, hvac=True, weights=Weights()):
    """A 5-house, 12-hour instance whose houses sit in the band at about 30 % heat-pump power at -5 C."""
    rng = np.random.default_rng(0)
    n = 5
    a, b, c, kw = rng.uniform(0.3, 0.9, n), rng.uniform(0.05, 0.3, n), rng.uniform(0.2, 1.0, n), rng.uniform(2, 6, n)
    model = identify.ThermalModel(a=a, b=b, c=c, d=21.0 * (1 - a) + 5.0 * b - c * kw * 0.3)
    cap = rng.uniform(8, 20, n)
    return DistrictQP(hvac_kw=kw, battery_kwh=cap, battery_kw=cap, band=(20.0, 24.0), horizon=12,
                      weights=weights, model=model, hvac=hvac, solver=solver, solver_options=options), rng


def test_qp_optimum_matches_an_independent_solver():
    state = None
    results = {}
    for solver, options in (("CLARABEL", {}), ("OSQP", {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 400000,
                                                        "polishing": True})):
        qp, rng = _qp(solver, options)
        if state is None:
            state = dict(soc0=rng.uniform(0, 1, 5), other_load_kwh=rng.uniform(5, 15, 12), reference_kwh=np.full(12, 16.0),
                         temp0_c=rng.uniform(19, 23, 5), t_out_c=rng.uniform(-8, -2, 12))
        results[solver] = qp.solve(**state)
    c, o = results["CLARABEL"], results["OSQP"]
    assert c.ok and o.ok
    # Stated tolerance: objectives agree to 1e-5 relative, first-hour decisions to 1e-3.
    assert c.objective == pytest.approx(o.objective, rel=1e-5)
    np.testing.assert_allclose(c.hvac, o.hvac, atol=1e-3)
    np.testing.assert_allclose(c.battery_kwh, o.battery_kwh, atol=1e-3)
    assert c.objective > 0 and np.all((c.hvac >= 0) & (c.hvac <= 1))


def test_the_rate_term_ties_the_first_hour_to_the_applied_action():
    # w_rate (u_0 - u_prev)^2: a dear rate holds the first hour at the action applied last hour, a
    # free one lets the plan leave it; the reported objective is the whole cost, that term included
    def first_hour(w_rate, prev):
        qp, _ = _qp("CLARABEL", weights=Weights(w_rate=w_rate))
        return qp.solve(soc0=np.full(5, 0.5), other_load_kwh=np.full(12, 10.0), reference_kwh=np.full(12, 16.0),
                        temp0_c=np.full(5, 21.0), t_out_c=np.full(12, -5.0), hvac_prev=np.full(5, prev))

    for prev in (0.1, 0.7):
        held = first_hour(1e7, prev)
        assert held.ok and np.allclose(held.hvac, prev, atol=0.01)
    free = [first_hour(0.0, prev) for prev in (0.1, 0.7)]
    np.testing.assert_allclose(free[0].hvac, free[1].hvac, atol=1e-6)  # no rate: the past action is irrelevant
    assert free[0].objective == pytest.approx(free[1].objective, rel=1e-7)
    # at a dear rate the objective holds the term: leaving prev costs more than staying
    assert first_hour(1e5, 0.1).objective != pytest.approx(first_hour(1e5, 0.7).objective, rel=1e-3)


def _actions(run_dir, period="test"):
    tr = read_run(run_dir).traces
    return tr[tr.period == period]


@pytest.fixture(scope="module")
def mpc3(tmp_path_factory, data_dir):
    out = tmp_path_factory.mktemp("mpc") / "mpc"
    return out, run(RunConfig(controller="mpc", district="vermont3"), out)


@pytest.fixture(scope="module")
def rbc3(tmp_path_factory, data_dir):
    out = tmp_path_factory.mktemp("rbc") / "rbc"
    return out, run(RunConfig(controller="rbc", district="vermont3"), out)


def test_mpc_respects_every_bound_and_tracks_better_than_rbc(mpc3, rbc3):
    out, m = mpc3
    r = read_run(out)
    tr = r.traces
    nominal = np.array([b["battery_kw"] for b in r.config["district"]["buildings"]])
    assert tr.hvac_action.between(0, 1).all() and tr.battery_action.between(-1, 1).all()
    assert tr.soc.between(0, 1).all()
    assert (tr.battery_kwh.abs() <= nominal[tr.building] + 1e-6).all()
    for period in ("train", "test"):
        diag = m[period]["controller"]
        assert diag["fallbacks"] == 0 and diag["statuses"] == {"optimal": 48}
    assert m["test"]["cvrmse"] < 0.5 * rbc3[1]["test"]["cvrmse"]  # it tracks the reference
    # Per-hour record and the saved model, reloadable.
    log = pd.read_csv(out / "controller_log.csv")
    assert len(log) == 96 and log.solve_time_ms.gt(0).all() and not log.fallback.any()
    fit = json.loads((out / "controller" / "identification_fit.json").read_text())
    assert len(fit) == 3 and all(0 < row["rmse_1_train_k"] < 2 for row in fit)
    assert m["train"]["controller"]["identification_fit"] == fit


def test_model_is_identified_on_train_only_and_reloads(mpc3, data_dir):
    from coordbench.envs import parallel_env
    from coordbench.mpc.controllers import MPCConfig

    out, _ = mpc3
    test_env = parallel_env(district="vermont3", period="test", hvac_action="power")
    fresh = MPCConfig().build(test_env)
    with pytest.raises(ValueError, match="train period only"):
        fresh.fit(test_env)
    fresh.load(out / "controller")
    saved = identify.ThermalModel.load(out / "controller" / "thermal_model.json")
    np.testing.assert_array_equal(fresh.model.a, saved.a)
    # Reloaded, it reproduces the run's test actions exactly.
    from coordbench.runner import simulate

    traces = simulate(fresh, test_env)
    test = _actions(out)
    np.testing.assert_allclose(traces["hvac_action"].ravel(), test.hvac_action.to_numpy(), atol=1e-5)


def test_comfort_only_mpc_is_in_band_whenever_the_rbc_is(tmp_path, rbc3, data_dir):
    # Tracking off, comfort dear; a 1 K margin absorbs most of the first-order model's error.
    opts = {"weights": {"w_track": 0.0, "w_comfort": 3000.0, "w_slack": 500.0, "w_ctrl": 0.1}, "comfort_margin_k": 1.0}
    m = run(RunConfig(controller="mpc", district="vermont3", options=opts), tmp_path / "comfort")
    for period in ("train", "test"):
        mpc = _actions(tmp_path / "comfort", period).indoor_temp_c.to_numpy()
        rbc = _actions(rbc3[0], period).indoor_temp_c.to_numpy()
        rbc_in = (rbc >= 20) & (rbc <= 24)
        mpc_in = (mpc >= 20) & (mpc <= 24)
        # Stated tolerance: in band at >= 99 % of the hours the RBC is (the LSTM has hour-specific
        # dips that a first-order model cannot foresee), and never more discomfort than the RBC.
        assert mpc_in[rbc_in].mean() >= 0.99, f"{period}: out of band at {np.flatnonzero(rbc_in & ~mpc_in)}"
        assert m[period]["discomfort_kh"] <= rbc3[1][period]["discomfort_kh"]
        assert m[period]["exceedance_pct"] <= rbc3[1][period]["exceedance_pct"]


def test_forced_solver_failure_takes_the_rbc_fallback(tmp_path, rbc3, data_dir):
    # One interior-point iteration cannot converge: every hour fails, is counted, and takes the RBC's action.
    m = run(RunConfig(controller="mpc", district="vermont3", options={"solver_options": {"max_iter": 1}}),
            tmp_path / "fail")
    assert m["test"]["controller"]["fallbacks"] == 48 and "optimal" not in m["test"]["controller"]["statuses"]
    mine, rbc = _actions(tmp_path / "fail"), _actions(rbc3[0])
    np.testing.assert_allclose(mine.hvac_action.to_numpy(), rbc.hvac_action.to_numpy(), atol=1e-6)
    np.testing.assert_allclose(mine.battery_action.to_numpy(), rbc.battery_action.to_numpy(), atol=1e-6)
    assert m["test"]["cvrmse"] == pytest.approx(rbc3[1]["test"]["cvrmse"], rel=1e-6)


def test_battery_mpc_is_the_central_agent_and_tracks(tmp_path, rbc3, data_dir):
    m = run(RunConfig(controller="battery_mpc", district="vermont3"), tmp_path / "bmpc")
    r = read_run(tmp_path / "bmpc")
    assert r.config["controller_flags"]["drives"] == ["central"]
    tr = r.traces
    assert tr.battery_action.between(-1, 1).all() and tr.soc.between(0, 1).all()
    rbc = _actions(rbc3[0])
    test = _actions(tmp_path / "bmpc")
    # Heat pumps are the RBC thermostat's, exactly; only the batteries differ.
    np.testing.assert_allclose(test.hvac_action.to_numpy(), rbc.hvac_action.to_numpy(), atol=1e-6)
    assert m["test"]["controller"]["fallbacks"] == 0
    assert m["test"]["cvrmse"] < 0.8 * rbc3[1]["test"]["cvrmse"]
    assert m["test"]["exceedance_pct"] == pytest.approx(rbc3[1]["test"]["exceedance_pct"])


def test_mpc_load_model_matches_the_simulation(rbc3):
    # The MPC's district load: non-heat-pump baseline load + heat pumps + batteries. Check that
    # identity per building and hour on a controlled run (the RBC's), as CityLearn simulates it.
    from coordbench.envs.uncontrolled import run_baseline
    from coordbench.envs.district import load_district

    tr = read_run(rbc3[0]).traces
    for period in ("train", "test"):
        b = run_baseline(load_district("vermont3"), period).traces
        p = tr[tr.period == period]
        predicted = (b["net_load_kwh"] - b["hvac_kwh"]).ravel() + p.hvac_kwh.to_numpy() + p.battery_kwh.to_numpy()
        np.testing.assert_allclose(p.net_load_kwh.to_numpy(), predicted, atol=1e-4)


def test_a_mostly_fallback_mpc_row_is_marked_and_fails_the_command_unless_allowed(tmp_path, capsys, data_dir):
    from coordbench.cli import main
    from coordbench.leaderboard import FallbackError, leaderboard

    out = tmp_path / "lb"
    opts = ["--option", 'solver_options={"max_iter": 1}']
    args = ["run", "--controller", "mpc", "--district", "vermont3", "--out", str(tmp_path / "r")] + opts
    assert main(args) == 2  # written, then refused: every hour fell back
    assert "fell back to the RBC in 100 % of hours" in capsys.readouterr().err and (tmp_path / "r").is_dir()
    assert main(args + ["--allow-fallbacks"]) == 0
    # In a leaderboard: the table marks the row and the command fails after writing everything.
    from dataclasses import dataclass, field

    from coordbench import registry

    @dataclass(frozen=True, kw_only=True)
    class OneIteration(registry.get("mpc").config_cls):
        solver_options: dict = field(default_factory=lambda: {"max_iter": 1})

    registry.register("mpc_one_iteration_test", needs_state=True, drives=("building",), in_leaderboard=False)(
        OneIteration)
    try:
        with pytest.raises(FallbackError, match=r"mpc_one_iteration_test \(100 % of hours\)"):
            leaderboard(district="vermont3", controllers=["rbc", "mpc_one_iteration_test"], seeds=1, budget="smoke",
                        out=out, progress=False, executor="serial", figures=False)
        assert "100 % of hours: mostly the fallback's row" in (out / "results.md").read_text()
        leaderboard(district="vermont3", controllers=["rbc", "mpc_one_iteration_test"], seeds=1, budget="smoke",
                    out=out, progress=False, executor="serial", figures=False, allow_fallbacks=True)
    finally:
        registry._REGISTRY.pop("mpc_one_iteration_test")


def test_controller_options_are_checked_before_any_simulation(tmp_path, capsys):
    from coordbench.cli import main

    for option, message in (('solver="NOPE"', "solver 'NOPE' is not an installed cvxpy solver"),
                            ('horizon="long"', "option horizon='long' is not a valid int")):
        assert main(["run", "--controller", "mpc", "--district", "vermont3", "--out", str(tmp_path / "r"),
                     "--option", option]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and message in err
    assert main(["run", "--controller", "rbc", "--district", "vermont3", "--out", str(tmp_path / "r"),
                 "--option", 'gain="high"']) == 2
    assert "option gain='high' is not a valid float" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_the_equity_weight_lowers_the_worst_houses_planned_discomfort():
    """Against a reference far below the district's other load, the plain QP plans comfort slack in
    a few houses (their heat is the cheapest to cut); the min-max term (`equity_weight`) takes the
    worst house's planned K.h down, paid for in heat-pump energy (tracking)."""
    rng = np.random.default_rng(0)
    n = 5
    a, b, c, kw = rng.uniform(0.3, 0.9, n), rng.uniform(0.05, 0.3, n), rng.uniform(0.2, 1.0, n), rng.uniform(2, 6, n)
    cap = rng.uniform(8, 20, n)
    model = identify.ThermalModel(a=a, b=b, c=c, d=21.0 * (1 - a) + 5.0 * b - c * kw * 0.3)

    def planned(weight):
        qp = DistrictQP(hvac_kw=kw, battery_kwh=cap, battery_kw=cap, band=(20.0, 24.0), horizon=12, weights=Weights(),
                        model=model, equity_weight=weight)
        sol = qp.solve(soc0=np.zeros(n), other_load_kwh=np.full(12, 200.0), reference_kwh=np.zeros(12),
                       temp0_c=np.full(n, 20.5), t_out_c=np.full(12, -10.0))
        assert sol.ok
        slack = next(v for v in qp.problem.variables() if v.name() == "slack").value.sum(axis=1)
        return slack, float((qp.u.value * kw[:, None]).sum())

    (plain, plain_kwh), (fair, fair_kwh) = planned(0.0), planned(3000.0)
    assert plain.max() > 5.0 and (plain < 1e-3).sum() >= 2  # a few houses bear it, the others none
    assert fair.max() < plain.max() - 5.0
    assert fair_kwh > plain_kwh + 1.0
