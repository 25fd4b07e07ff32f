"""The cost of every part of a run against the district's size, N = 25 to 1,000 houses, measured in
one run: one simulated hour and its memory for the simulator (the fast backend's per-house
LSTMs), the RBC's act, the MPC's QP (build, first solve and warm hourly solves, Clarabel and OSQP
side by side) and a learner's acting step and update (I-SAC with per-house networks, and with one
network pair shared by every house, `isac_shared`; MAPPO's update with the SPEC's networks and with
one actor and critic shared by every house, `mappo_shared`).

    python benchmarks/scaling.py [--district vermont25] [--sizes 25 50 100 400 1000] [--hours 24]
                                 [--osqp-up-to 1000] [--repeats 3] [--parts simulator rbc mpc isac mappo]

Beyond the district's own houses the houses are its houses repeated (synthetic: each copy with
the original's devices, weather, state and LSTM), as `benchmarks/fast_backend.py` and
`benchmarks/mpc_solvers.py` repeat them; the loads and reference scale with them. Each table ends
with the fitted exponent of cost against N (a least-squares line through log cost on log N over
the sizes run): 1 is linear. Memory is what each part holds: the simulator's arrays and tensors,
the QP's Python-side allocations after build and first solve (held) and their peak during the
first solve's DPP compilation (cvxpy's parameter tensors, transient; the solver's own C memory is
not counted), the learner's parameters and their Adam state. One torch thread for the simulator (as the env runs it), the machine's threads (2
here) for the learner's update.

Targets (issue 49): the simulator's cost per house-hour at N = 1,000 at most 2x that at N = 25;
the MPC's median solve at N = 1,000 at most 2 s with Clarabel and Clarabel at least 3x faster
than OSQP at N >= 100; the shared-network learner's update at N = 1,000 at most 3x its cost at
N = 25; memory linear in N.
"""

from __future__ import annotations

import argparse
import time
import tracemalloc
from types import SimpleNamespace

import numpy as np
import torch

# sibling scripts: benchmarks/ is on sys.path when run
from fast_backend import time_repeated
from learner_throughput import _raw_batch, _Spaces
from mpc_solvers import OSQP_STUDY, _instances, _tile

SMALLEST = "--district vermont3 --sizes 3 6 --hours 3 --repeats 1 --steps 3"
PARTS = ("simulator", "rbc", "mpc", "isac", "mappo")


def exponent(sizes, costs) -> float:
    """The slope of log cost against log N (least squares): 1 is linear, 2 quadratic."""
    return float(np.polyfit(np.log(sizes), np.log(costs), 1)[0])


def nbytes(obj) -> int:
    """Bytes of the numpy arrays and torch tensors an object holds (its attributes, one level of
    containers deep)."""
    def size(v) -> int:
        if isinstance(v, np.ndarray):
            return v.nbytes
        if isinstance(v, torch.Tensor):
            return v.element_size() * v.nelement()
        if isinstance(v, dict):
            return sum(size(x) for x in v.values())
        if isinstance(v, (list, tuple)):
            return sum(size(x) for x in v)
        return 0
    return sum(size(v) for v in vars(obj).values()) + sum(size(v) for v in vars(getattr(obj, "houses", obj)).values()
                                                          if hasattr(obj, "houses"))


def _table(head: list[str], rows: list[list[str]]) -> None:
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in rows:
        print("| " + " | ".join(r) + " |")
    print()


def simulator(env, sizes: list[int], steps: int, repeats: int) -> None:
    """ms per simulated hour and per house-hour, and MB held, against N (the stacked per-house LSTM path)."""
    n0 = env.n_buildings
    rows, per_house, mem = [], [], []
    for n in sizes:
        k = n // n0
        m, fd = time_repeated(env, k, True, steps, repeats)
        per_house.append(m / fd.n)
        mem.append(nbytes(fd) / 1e6)
        rows.append([str(fd.n), f"{1e3 * m:.2f}", f"{1e6 * m / fd.n:.1f}", f"{per_house[-1] / per_house[0]:.2f}",
                     f"{mem[-1]:.1f}", f"{1e3 * mem[-1] / fd.n:.1f}"])
    print(f"Simulator (fast backend, per-house LSTMs), {steps} hours x {repeats} repeats, median\n")
    _table(["N", "ms per hour", "us per house-hour", "per house-hour / N0's", "MB held", "kB per house"], rows)
    if len(sizes) > 1:
        ns = [int(r[0]) for r in rows]
        print(f"fitted exponent: time per hour {exponent(ns, np.array(per_house) * ns):.2f}, memory "
              f"{exponent(ns, mem):.2f}\n")


def rbc(env, sizes: list[int], repeats: int) -> None:
    """us per act of the RBC's law (thermostat and battery schedule) against N."""
    from coordbench.agents.rbc import RBCConfig

    rows, times = [], []
    for n in sizes:
        k = n // env.n_buildings
        view = SimpleNamespace(building_agents=[f"building_{i}" for i in range(n)], central_agent=False,
                               house_bands=env.house_bands, hvac_mode=env.hvac_mode, hvac_sign=env.hvac_sign,
                               district=env.district, battery_capacity_kwh=_tile(env.battery_capacity_kwh, k),
                               battery_nominal_kw=_tile(env.battery_nominal_kw, k))
        controller = RBCConfig().build(view)
        obs, _ = env.reset()
        obs = {f"building_{i}": obs[env.building_agents[i % env.n_buildings]] for i in range(n)}
        controller.act(obs)
        t0 = time.perf_counter()
        for _ in range(20 * repeats):
            controller.act(obs)
        times.append((time.perf_counter() - t0) / (20 * repeats))
        rows.append([str(n), f"{1e6 * times[-1]:.0f}", f"{1e6 * times[-1] / n:.2f}"])
    print("RBC act (every house's thermostat and battery, dict in and out)\n")
    _table(["N", "us per act", "us per house"], rows)
    if len(sizes) > 1:
        print(f"fitted exponent: {exponent(sizes, times):.2f}\n")


def mpc(district: str, sizes: list[int], hours: int, osqp_up_to: int) -> None:
    """The centralized MPC's QP: build (s), first (compiling) solve (s), median warm hourly solve (ms),
    memory (MB), Clarabel and OSQP (the study's settings) on the same hourly problems."""
    from coordbench.mpc import identify
    from coordbench.mpc.qp import DistrictQP

    env, cfg, model, problems = _instances(district, hours + 1)
    n0 = env.n_buildings
    rows, clarabel_med, held, peaks = [], [], [], []
    for n in sizes:
        m = n // n0
        big = identify.ThermalModel(**{k: _tile(getattr(model, k), m) for k in ("a", "b", "c", "d")})
        cells = [str(n)]
        for solver, options in (("CLARABEL", {}), ("OSQP", OSQP_STUDY)):
            if solver == "OSQP" and n > osqp_up_to:
                cells += ["(not run)"] * 3
                continue
            tracemalloc.start()
            t0 = time.perf_counter()
            qp = DistrictQP(hvac_kw=_tile(env.hvac_nominal_kw, m), battery_kwh=_tile(env.battery_capacity_kwh, m),
                            battery_kw=_tile(env.battery_nominal_kw, m), band=env.comfort_band, horizon=cfg.horizon,
                            weights=cfg.weights, model=big, solver=solver, solver_options=options)
            build = time.perf_counter() - t0
            times = []
            for j, pr in enumerate(problems):
                sol = qp.solve(temp0_c=_tile(pr["temp0_c"], m), soc0=_tile(pr["soc0"], m), t_out_c=pr["t_out_c"],
                               other_load_kwh=pr["other_load_kwh"] * m, reference_kwh=pr["reference_kwh"] * m,
                               hvac_prev=None if pr["hvac_prev"] is None else _tile(pr["hvac_prev"], m))
                times.append(sol.solve_time_ms)
                if j == 0:
                    now, peak = tracemalloc.get_traced_memory()
                    tracemalloc.stop()
            med = float(np.median(times[1:]))
            cells += [f"{build:.2f}", f"{times[0] / 1e3:.2f}", f"{med:.0f}"]
            if solver == "CLARABEL":
                clarabel_med.append(med)
                held.append(now)
                peaks.append(peak)
                cells += [f"{now / 1e6:.1f}", f"{peak / 1e6:.0f}"]
        osqp = cells[8]
        cells.append(f"{float(osqp) / clarabel_med[-1]:.1f}" if osqp != "(not run)" else "")
        rows.append(cells)
    print(f"Centralized MPC QP ({district} houses repeated, H = {cfg.horizon}), {hours} warm hourly solves per cell\n")
    _table(["N", "Clarabel build [s]", "first solve [s]", "median solve [ms]", "held [MB]", "compile peak [MB]",
            "OSQP build [s]", "first solve [s]", "median solve [ms]", "OSQP / Clarabel median"], rows)
    if len(sizes) > 1:
        print(f"fitted exponent, Clarabel median solve: {exponent(sizes, clarabel_med):.2f}, memory held "
              f"{exponent(sizes, held):.2f}, compile peak {exponent(sizes, peaks):.2f}\n")


def _isac(env, n: int, shared: bool):
    """An I-SAC learner for N houses: the district's houses repeated (sizes too, for the shared networks' input)."""
    import dataclasses

    from coordbench.agents.isac import ISAC, ISACConfig

    view = _Spaces(env, n)
    view.district = dataclasses.replace(env.district, buildings=env.district.buildings * (n // env.n_buildings))
    return ISAC(ISACConfig(share_networks=shared), view)


def _time_learner(agent, repeats: int) -> tuple[float, float, float]:
    """(s per acting step, s per update, MB of parameters and Adam state) of one learner."""
    n, o, u = agent.n_agents, agent.n_obs, agent.n_act
    batch = _raw_batch(1, n, o, u, agent.cfg.batch_size)
    obs = torch.randn(n, o)
    agent.update(batch)  # warm-up
    t0 = time.perf_counter()
    for _ in range(repeats):
        agent.update(batch)
    update = (time.perf_counter() - t0) / repeats
    t0 = time.perf_counter()
    for _ in range(10 * repeats):
        agent.actions(obs)
    act = (time.perf_counter() - t0) / (10 * repeats)
    held = sum(p.nelement() * p.element_size() for p in agent.actor + agent.critic + agent.target_critic)
    adam = sum(t.nelement() * t.element_size() for st in agent.opt.state.values() for t in st.values()
               if isinstance(t, torch.Tensor))
    return act, update, (held + adam) / 1e6


def _mappo(env, n: int, shared: bool):
    """A MAPPO learner for N houses (the district's houses repeated; the SPEC's state grows with them)."""
    import dataclasses

    from coordbench.agents.mappo import MAPPO, MAPPOConfig

    n0, names = env.n_buildings, list(env.state_names)
    per_house = sum(1 for name in set(names) if names.count(name) == n0)  # the state's block of each house
    view = _Spaces(env, n)
    view.district = dataclasses.replace(env.district, buildings=env.district.buildings * (n // n0))
    view.state_names = tuple(names[:per_house] * n + names[n0 * per_house:])
    view.state_space = SimpleNamespace(shape=(len(view.state_names),))
    view.window = env.window
    return MAPPO(MAPPOConfig(share_networks=shared), view)


def _mappo_rollout(agent, steps: int) -> tuple[list, list]:
    """`steps` synthetic transitions (one copy) and log-probabilities: what one update reads."""
    from coordbench.agents.rollout import Transition

    g = torch.Generator().manual_seed(0)
    a, o, u, s = agent.n_agents, agent.n_obs, agent.n_act, agent.state_norm.loc.shape[-1]
    rollout = [Transition(obs=torch.randn(1, a, o, generator=g), action=torch.rand(1, a, u, generator=g),
                          reward=torch.randn(1, a, generator=g), next_obs=torch.randn(1, a, o, generator=g),
                          done=t == steps - 1, state=torch.randn(1, s, generator=g),
                          next_state=torch.randn(1, s, generator=g)) for t in range(steps)]
    return rollout, [-torch.rand(1, a, generator=g) for _ in range(steps)]


def mappo_learner(env, sizes: list[int], repeats: int, spec_up_to: int) -> None:
    """MAPPO's update (batch_steps 1,024 hours, 10 epochs) with the SPEC's networks (an actor per
    house, V(s) on the district state) and with one actor and critic shared by every house
    (`mappo_shared`, 25 houses an update): s per update, MB of parameters and Adam state."""
    rows, updates = [], {False: [], True: []}
    for n in sizes:
        row = [str(n)]
        for shared in (False, True):
            if not shared and n > spec_up_to:
                row += ["-", "-", "-"]
                continue
            agent = _mappo(env, n, shared)
            rollout, log_probs = _mappo_rollout(agent, agent.cfg.batch_steps)
            agent.update(rollout, log_probs)  # warm-up
            t0 = time.perf_counter()
            for _ in range(repeats):
                agent.update(rollout, log_probs)
            update = (time.perf_counter() - t0) / repeats
            updates[shared].append(update)
            params = list(agent.loss.parameters())
            adam = sum(t.nelement() * t.element_size() for st in agent.opt.state.values() for t in st.values()
                       if isinstance(t, torch.Tensor))
            mb = (sum(p.nelement() * p.element_size() for p in params) + adam) / 1e6
            row += [f"{update:.2f}", f"{update / updates[shared][0]:.1f}", f"{mb:.2f}"]
            del agent, rollout, log_probs
        rows.append(row)
    print(f"MAPPO learner (hidden [128, 128], 1,024 hours x 10 epochs an update), {repeats} updates: the SPEC's "
          f"networks (`mappo`, to N = {spec_up_to}) and one actor and critic shared by every house (`mappo_shared`)\n")
    _table(["N", "mappo update [s]", "update / N0's", "params + Adam [MB]",
            "mappo_shared update [s]", "update / N0's", "params + Adam [MB]"], rows)
    if len(updates[True]) > 1:
        spec = f"mappo {exponent(sizes[:len(updates[False])], updates[False]):.2f}, " if len(updates[False]) > 1 else ""
        print(f"fitted exponent, update: {spec}mappo_shared {exponent(sizes, updates[True]):.2f}\n")


def learner(env, sizes: list[int], repeats: int) -> None:
    """I-SAC with one actor and two critics per house, and with one pair shared by every house
    (`isac_shared`, batch 256 house-transitions): ms per acting step and per update, MB."""
    rows, updates = [], {False: [], True: []}
    for n in sizes:
        row = [str(n)]
        for shared in (False, True):
            agent = _isac(env, n, shared)
            act, update, mb = _time_learner(agent, repeats)
            updates[shared].append(update)
            row += [f"{1e3 * act:.2f}", f"{1e3 * update:.0f}", f"{update / updates[shared][0]:.1f}", f"{mb:.1f}"]
            del agent
        rows.append(row)
    print(f"I-SAC learner (hidden [128, 128], batch 256), {repeats} updates: per-house networks (`isac`) and one "
          "network pair shared by every house (`isac_shared`)\n")
    _table(["N", "isac act [ms]", "update [ms]", "update / N0's", "params + Adam [MB]",
            "isac_shared act [ms]", "update [ms]", "update / N0's", "params + Adam [MB]"], rows)
    if len(sizes) > 1:
        print(f"fitted exponent, update: isac {exponent(sizes, updates[False]):.2f}, "
              f"isac_shared {exponent(sizes, updates[True]):.2f}\n")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--district", default="vermont25")
    p.add_argument("--sizes", type=int, nargs="+", default=[25, 50, 100, 400, 1000])
    p.add_argument("--hours", type=int, default=24, help="hourly MPC problems per solver and size (the first compiles)")
    p.add_argument("--steps", type=int, default=48, help="simulated hours per timing")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--osqp-up-to", type=int, default=1000, help="largest N OSQP is run at")
    p.add_argument("--learner-up-to", type=int, default=1000, help="largest N the learner's update is timed at")
    p.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS), help="the tables to print (default: all)")
    p.add_argument("--spec-mappo-up-to", type=int, default=100,
                   help="largest N the SPEC's MAPPO update (an actor per house) is timed at")
    args = p.parse_args()
    from coordbench.envs import parallel_env

    env = parallel_env(district=args.district, period="test", hvac_action="power")
    n0 = env.n_buildings
    bad = [n for n in args.sizes if n % n0]
    if bad:
        raise SystemExit(f"sizes {bad} are not multiples of {args.district}'s {n0} houses")
    torch.set_num_threads(torch.get_num_threads())
    learners = [n for n in args.sizes if n <= args.learner_up_to]
    run = {"simulator": lambda: simulator(env, args.sizes, args.steps, args.repeats),
           "rbc": lambda: rbc(env, args.sizes, args.repeats),
           "mpc": lambda: mpc(args.district, args.sizes, args.hours, args.osqp_up_to),
           "isac": lambda: learner(env, learners, max(1, args.repeats)),
           "mappo": lambda: mappo_learner(env, learners, max(1, args.repeats), args.spec_mappo_up_to)}
    for part in args.parts:
        run[part]()


if __name__ == "__main__":
    main()
