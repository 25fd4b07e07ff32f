"""Per-hour solve time of the centralized MPC: Clarabel (DPP, warm) against OSQP at the original
study's settings (max 4e5 iterations, eps_abs = eps_rel = 1e-4, warm), on the same sequence of
hourly problems, at 25, 50 and 100 buildings; plus the objectives' relative difference.

    python benchmarks/mpc_solvers.py [--district vermont25] [--sizes 25 50 100] [--hours 120]

The problems are the real ones: the district's identified thermal models and heat-pump sizes,
the train period's outdoor temperature, non-heat-pump baseline load and reference, and the
indoor temperatures of the RBC's identification run, hour after hour. Larger districts repeat
the 25 houses (loads and reference scaled with them). Times are wall clock around `solve()`,
cvxpy's parameter update included; the first (compiling) solve is reported apart. A negative
objective difference with a larger violation means OSQP's lower objective was bought by
breaking constraints (its eps 1e-4 is loose), not a better solution.
Targets (issue 3): Clarabel's median <= OSQP's at 25 and >= 4x faster at 100; its p90 >= 4x
faster at every size; objective equal or better; 100 buildings <= 5x the time of 25.
"""

from __future__ import annotations

import argparse

import numpy as np

# The smallest run of this script, for tests/test_scripts.py (every script runs in CI at its smallest size).
SMALLEST = "--district vermont3 --sizes 3 6 --hours 3"

OSQP_STUDY = {"max_iter": 400000, "eps_abs": 1e-4, "eps_rel": 1e-4}


def _instances(district: str, hours: int):
    from coordbench.envs import parallel_env
    from coordbench.mpc import identify
    from coordbench.mpc.controllers import MPCConfig, _record
    from coordbench.mpc.forecast import PerfectForecaster

    env = parallel_env(district=district, period="train")
    cfg = MPCConfig()
    data = _record(env, cfg.fallback, cfg.excitation)
    model = identify.fit(data)
    fc = PerfectForecaster(env)
    rng = np.random.default_rng(0)
    soc = rng.uniform(0.1, 0.9, env.n_buildings)
    hours = min(hours, env.window.steps)
    problems = []
    for k in range(hours):
        f = fc.forecast(k, cfg.horizon)
        problems.append(dict(temp0_c=data.temp_c[k], soc0=soc, t_out_c=f.t_out_c, other_load_kwh=f.other_load_kwh,
                             reference_kwh=f.reference_kwh, hvac_prev=np.clip(data.hvac_kwh[k - 1] / np.maximum(
                                 env.hvac_nominal_kw, 1e-9), 0, 1) if k else None))
        soc = np.clip(soc + rng.normal(0, 0.05, soc.size), 0.05, 0.95)
    return env, cfg, model, problems


def _tile(x, m):
    return np.tile(np.asarray(x, dtype=float), m)


def _run(solver: str, options: dict, env, cfg, model, problems, m: int):
    from coordbench.mpc import identify
    from coordbench.mpc.qp import DistrictQP

    big = identify.ThermalModel(**{k: _tile(getattr(model, k), m) for k in ("a", "b", "c", "d")})
    qp = DistrictQP(hvac_kw=_tile(env.hvac_nominal_kw, m), battery_kwh=_tile(env.battery_capacity_kwh, m),
                    battery_kw=_tile(env.battery_nominal_kw, m), band=env.comfort_band, horizon=cfg.horizon,
                    weights=cfg.weights, model=big, solver=solver, solver_options=options)
    times, objectives, statuses, violations = [], [], [], []
    first = None
    for pr in problems:
        sol = qp.solve(temp0_c=_tile(pr["temp0_c"], m), soc0=_tile(pr["soc0"], m), t_out_c=pr["t_out_c"],
                       other_load_kwh=pr["other_load_kwh"] * m, reference_kwh=pr["reference_kwh"] * m,
                       hvac_prev=None if pr["hvac_prev"] is None else _tile(pr["hvac_prev"], m))
        if first is None:
            first = sol.solve_time_ms
            continue  # the compiling solve: reported apart
        times.append(sol.solve_time_ms)
        objectives.append(sol.objective)
        statuses.append(sol.status)
        violations.append(qp.max_violation() if sol.ok else np.nan)
    return first, np.array(times), np.array(objectives), statuses, np.array(violations)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--district", default="vermont25")
    p.add_argument("--sizes", type=int, nargs="+", default=[25, 50, 100])
    p.add_argument("--hours", type=int, default=120, help="consecutive hourly problems per solver and size")
    args = p.parse_args()
    env, cfg, model, problems = _instances(args.district, args.hours + 1)
    n0 = env.n_buildings
    rows = []
    for n in args.sizes:
        if n % n0:
            raise SystemExit(f"size {n} is not a multiple of the district's {n0} buildings")
        m = n // n0
        c_first, c_t, c_obj, c_st, c_v = _run("CLARABEL", {}, env, cfg, model, problems, m)
        o_first, o_t, o_obj, o_st, o_v = _run("OSQP", OSQP_STUDY, env, cfg, model, problems, m)
        rel = (o_obj - c_obj) / np.abs(c_obj)  # > 0: Clarabel's objective is lower (better)
        rows.append(dict(n=n, c_first=c_first, c_med=np.median(c_t), c_p90=np.percentile(c_t, 90), o_first=o_first,
                         o_med=np.median(o_t), o_p90=np.percentile(o_t, 90), rel_med=np.median(rel), rel_min=rel.min(),
                         c_ok=sum(s == "optimal" for s in c_st), o_ok=sum(s == "optimal" for s in o_st), k=len(c_st),
                         c_viol=np.nanmax(c_v), o_viol=np.nanmax(o_v)))
    print(f"\nCentralized MPC, {args.district} x tiles, H = {cfg.horizon}, {rows[0]['k']} warm hourly solves per cell; "
          "times in ms (wall clock)\n")
    head = ("| N | Clarabel med | Clarabel p90 | OSQP med | OSQP p90 | med ratio OSQP/Clarabel | p90 ratio | "
            f"obj (OSQP-Clarabel)/Clarabel med | min | max violation C / O | optimal C / O | Clarabel med / "
            f"med@{rows[0]['n']} | first solve C / O |")
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    base = rows[0]["c_med"]
    for r in rows:
        print(f"| {r['n']} | {r['c_med']:.1f} | {r['c_p90']:.1f} | {r['o_med']:.1f} | {r['o_p90']:.1f} | "
              f"{r['o_med'] / r['c_med']:.2f} | {r['o_p90'] / r['c_p90']:.2f} | {r['rel_med']:.2e} | {r['rel_min']:.2e} | "
              f"{r['c_viol']:.1e} / {r['o_viol']:.1e} | "
              f"{r['c_ok']}/{r['k']} / {r['o_ok']}/{r['k']} | {r['c_med'] / base:.2f} | "
              f"{r['c_first']:.0f} / {r['o_first']:.0f} |")


if __name__ == "__main__":
    main()
