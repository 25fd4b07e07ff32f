"""The fast backend against CityLearn, measured in one run: step time per backend (1 torch
thread) and the parity residuals over whole months, under random actions (3 seeds), the RBC and
the MPC, on the train and test periods.

    python benchmarks/fast_backend.py [--district vermont25] [--steps 200] [--repeats 3] [--copies 1,8,64]
                                      [--sizes 25,100,400] [--no-mpc]

Prints six tables: ms per district step (and the ratio to CityLearn's plain, unpatched step);
district copies stepped together (envs/vector.py): env-steps/s against the copies, and each
copy's largest temperature difference from a single env driven by the same random actions over
the test month; step time against the number of houses (the dataset's, and the district's
houses repeated to N = 25, 100, 400 on both LSTM paths); the per-house LSTMs' two paths
(wavefront, layer by layer) against the copies; and, per trajectory, the largest
difference from CityLearn's in indoor temperature [K] and net load [kWh] at any house and hour,
and the largest difference in any leaderboard metric.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from env_overhead import time_env_steps  # a sibling script: benchmarks/ is on sys.path when run

# The smallest run of this script, for tests/test_scripts.py (every script runs in CI at its smallest size).
SMALLEST = "--district vermont3 --steps 5 --repeats 1 --copies 1,2 --sizes 3,6"

METRICS = ("nmbe", "cvrmse", "exceedance_pct", "discomfort_kh")


class _Random:
    def __init__(self, seed: int):
        self.seed = seed

    def reset(self, env):
        self.rng = np.random.default_rng(self.seed)
        self.env = env

    def act(self, observations, infos=None):
        return {a: self.rng.uniform(self.env.action_space(a).low, self.env.action_space(a).high).astype(np.float32)
                for a in self.env.agents}


def _metrics(env, traces) -> dict:
    from coordbench.metrics import cvrmse_pct, discomfort_kh, exceedance_pct, nmbe_pct

    y = traces["net_load_kwh"].sum(axis=1)
    t = traces["indoor_temp_c"]
    return {"nmbe": nmbe_pct(y, env.reference_kwh), "cvrmse": cvrmse_pct(y, env.reference_kwh),
            "exceedance_pct": float(exceedance_pct(t, env.comfort_band).mean()),
            "discomfort_kh": float(discomfort_kh(t, env.comfort_band).mean())}


def _every_house(district):
    """`district` with every building of its dataset (in schema order) instead of its own."""
    import dataclasses

    from coordbench.envs.dataset import resolve_dataset
    from coordbench.envs.district import BuildingConfig

    _, raw = resolve_dataset(district)
    prefix, suffix = district.building_key_template.split("{id}")
    ids = [k[len(prefix):len(k) - len(suffix)] for k in raw["buildings"] if k.startswith(prefix) and k.endswith(suffix)]
    own = {b.id: b for b in district.buildings}
    buildings = tuple(own.get(i) or BuildingConfig(id=i, floor_area_m2=150.0, battery_kwh=13.5, battery_kw=13.5, pv_kw=4.0)
                      for i in ids)
    return dataclasses.replace(district, name=f"{district.name}_every_house", buildings=buildings)


def time_repeated(env, k: int, stacked: bool, steps: int, repeats: int, hvac_fraction: float = 0.5):
    """Median seconds per step of the district's houses repeated k times (every heat pump at
    `hvac_fraction` of its power, in the district's sign, batteries charging at 5 %), and the
    repeated stepper."""
    times = []
    for _ in range(repeats):
        env.reset()
        fd = _repeated(env.core.stepper.fast, k, stacked)
        hvac, battery = np.full((1, fd.n), hvac_fraction * (env.hvac_sign or 1)), np.full((1, fd.n), 0.05)
        for _ in range(5):  # warm-up: the first calls allocate
            fd.step(hvac, battery)
        t0 = time.perf_counter()
        for _ in range(steps):
            fd.step(hvac, battery)
        times.append((time.perf_counter() - t0) / steps)
    return float(np.median(times)), fd


def _repeated(fd, k: int, stacked: bool):
    """A started FastDistrict of one copy with every house repeated k times (N -> kN, state
    included), stepping its LSTMs either as one block-diagonal module (the exact one-copy path)
    or stacked per house (`HouseLSTMs`, the copies path). Only for timing: the houses are copies."""
    import copy

    r = copy.copy(fd)
    house = lambda a, axis: np.concatenate([a] * k, axis=axis)  # noqa: E731
    r.n = fd.n * k
    r.hp = {side: {key: house(v, 0) for key, v in d.items()} for side, d in fd.hp.items()}
    for name in ("dhw_p", "dhw_eff", "cap", "bat_p", "loss", "fade", "min_soc", "dod",
                 "cp_x", "cp_y", "pe_x", "pe_y", "lo", "hi"):
        setattr(r, name, house(getattr(fd, name), 0))
    for name in ("soc", "degraded", "hvac_mode", "dhw_demand", "nsl", "solar", "history", "inputs"):
        setattr(r, name, house(getattr(fd, name), 1))
    r.lstm, r.exact = fd.lstm * k, not stacked
    r.start_lstms()
    return r


def _scaling(district, sizes: list[int], steps: int, repeats: int) -> None:
    """ms per district step against the number of houses (the district's houses repeated), on the
    fast backend's two LSTM paths."""

    from coordbench.envs import parallel_env

    env = parallel_env(district=district, period="test", hvac_action="power")
    print("| houses | exact one-copy path (block LSTM) [ms/step] | per house [ms] "
          "| stacked path (HouseLSTMs) [ms/step] | per house [ms] |")
    print("|---|---|---|---|---|")
    for n in sizes:
        k = max(1, n // district.n_buildings)
        row = [f"{district.n_buildings * k}"]
        for stacked in (False, True):
            if not stacked and k > 4:  # the block module's dense weights grow as N^2 (400 houses: 1.6 GB)
                row += ["(not run)", ""]
                continue
            m, fd = time_repeated(env, k, stacked, steps, repeats)
            row += [f"{1e3 * m:.2f}", f"{1e3 * m / fd.n:.3f}"]
        print("| " + " | ".join(row) + " |")


def _copies(district, copies: list[int], steps: int, repeats: int, base_s: float) -> None:
    """Env-steps/s of E copies in one vector step, and copy e's temperatures against a single
    env's under the same random actions (a whole test month)."""

    from coordbench.envs import parallel_env, vector_env

    print("| copies | ms per vector step | env-steps/s | x CityLearn's plain step | max abs dT vs a single env [K] |")
    print("|---|---|---|---|---|")
    for e in copies:
        venv = vector_env(copies=e, district=district, period="test", hvac_action="power")
        hvac, battery = np.full((e, venv.n_buildings), 0.5), np.full((e, venv.n_buildings), 0.05)
        times = []
        for _ in range(repeats):
            venv.reset()
            t0 = time.perf_counter()
            for _ in range(steps):
                venv.step(hvac, battery)
            times.append((time.perf_counter() - t0) / steps)
        m = float(np.median(times))
        rng = np.random.default_rng(0)
        acts = rng.uniform(0, 1, (venv.window.steps, e, venv.n_buildings, 2)) * [1, 2] - [0, 1]
        venv.reset()
        temps = np.stack([venv.step(a[..., 0], a[..., 1])[3]["indoor_temp_c"] for a in acts], axis=1)  # (E, K, N)
        single = parallel_env(district=district, period="test", hvac_action="power")
        dt = 0.0
        for c in sorted({0, e - 1}):  # the first and last copy
            single.reset()
            ref = [[info[b]["indoor_temp_c"] for b in single.building_agents]
                   for info in (single.step({b: a[i] for i, b in enumerate(single.building_agents)})[4]
                                for a in acts[:, c])]
            dt = max(dt, float(np.abs(temps[c] - np.array(ref)).max()))
        print(f"| {e} | {1e3 * m:.2f} | {e / m:.0f} | {base_s * e / m:.1f} | {dt:.1e} |")


def _lstm_paths(district, copies: list[int], repeats: int) -> None:
    """ms per call of the per-house LSTMs (`HouseLSTMs`) on the district's own models, both paths
    at each copy count: what `WAVEFRONT_BELOW` is chosen by."""

    import torch

    from coordbench.envs import parallel_env

    env = parallel_env(district=district, period="test", hvac_action="power", backend="stacked")
    env.reset()
    fd = env.core.stepper.fast
    m = fd.houses  # the stacked backend's own HouseLSTMs
    print(f"| copies | wavefront [ms/call] | layer by layer [ms/call] | path used (wavefront below {m.WAVEFRONT_BELOW}) |")
    print("|---|---|---|---|")
    gen = torch.Generator().manual_seed(0)
    for e in copies:
        x = torch.rand(fd.n, e, fd.lookback, len(fd.names), generator=gen)
        state = tuple(torch.randn(m.n_layers, fd.n, e, m.hidden, generator=gen) for _ in range(2))
        t = {True: [], False: []}
        with torch.no_grad():
            for _ in range(repeats):  # interleaved
                for path in t:
                    t0 = time.perf_counter()
                    for _ in range(100):
                        m(x, state, wavefront=path)
                    t[path].append((time.perf_counter() - t0) / 100)
        w, b = (1e3 * float(np.median(t[p])) for p in (True, False))
        print(f"| {e} | {w:.3f} | {b:.3f} | {'wavefront' if e < m.WAVEFRONT_BELOW else 'layer by layer'} |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--district", default="vermont25")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--copies", default="1,8,64", help="district copies per vector step, comma-separated")
    p.add_argument("--sizes", default="25,100,400", help="house counts for the scaling table (the district repeated)")
    p.add_argument("--no-mpc", action="store_true", help="skip the MPC trajectories (the slowest)")
    args = p.parse_args()
    import torch

    torch.set_num_threads(1)  # as the simulation runs in training (envs.threads)
    from coordbench import registry
    from coordbench.envs import load_district, parallel_env
    from coordbench.runner import simulate

    district = load_district(args.district)
    envs = {"CityLearn, plain step": parallel_env(district=district, period="test", hvac_action="power",
                                                  backend="citylearn", citylearn_shortcuts=False),
            "CityLearn, with coordbench's shortcuts": parallel_env(district=district, period="test",
                                                                   hvac_action="power", backend="citylearn"),
            "fast": parallel_env(district=district, period="test", hvac_action="power", backend="fast"),
            "stacked (fast, per-house LSTMs)": parallel_env(district=district, period="test", hvac_action="power",
                                                            backend="stacked")}
    steps = min(args.steps, envs["fast"].window.steps)
    times = {k: [] for k in envs}
    for _ in range(args.repeats):  # interleaved, so drift on a busy machine hits all alike
        for k, env in envs.items():
            times[k].append(time_env_steps(env, steps))
    base = np.median(times["CityLearn, plain step"])
    print(f"district {district.name}: {district.n_buildings} buildings, {steps} steps x {args.repeats} repeats "
          "(median), 1 torch thread")
    print("| backend | ms per district step | steps/s | x CityLearn's plain step |")
    print("|---|---|---|---|")
    for k, t in times.items():
        m = np.median(t)
        print(f"| {k} | {1e3 * m:.2f} | {1 / m:.0f} | {base / m:.1f} |")

    print()
    _copies(district, [int(c) for c in args.copies.split(",")], steps, args.repeats, base)

    # Cost per step against the number of houses: vermont3, the district, and every house of the
    # dataset (the district's devices, batteries of 13.5 kWh / 13.5 kW and 4 kW of PV for the others).
    print()
    print("| houses | fast [ms/step] | CityLearn with shortcuts [ms/step] | fast per house [ms] |")
    print("|---|---|---|---|")
    for d in (load_district("vermont3"), district, _every_house(district)):
        pair = {b: parallel_env(district=d, period="test", hvac_action="power", backend=b) for b in ("fast", "citylearn")}
        t = {b: np.median([time_env_steps(env, min(100, env.window.steps)) for _ in range(args.repeats)])
             for b, env in pair.items()}
        print(f"| {d.n_buildings} | {1e3 * t['fast']:.2f} | {1e3 * t['citylearn']:.2f} | {1e3 * t['fast'] / d.n_buildings:.3f} |")

    # The same against N = 25, 100, 400: the district's houses repeated, one copy, both LSTM paths.
    print()
    _scaling(district, [int(n) for n in args.sizes.split(",")], min(100, steps), args.repeats)

    print()
    _lstm_paths(district, [1, 2, 4, 8, 16, 32, 64], args.repeats)

    controllers = [(f"random actions, seed {s}", lambda env, s=s: _Random(s)) for s in range(3)]
    controllers.append(("rbc", lambda env: registry.get("rbc").make_config().build(env)))
    if not args.no_mpc:
        def mpc(env):
            ctrl = registry.get("mpc").make_config().build(env)
            train = parallel_env(district=district, period="train", hvac_action="power", backend="fast")
            ctrl.fit(train)  # identified on the train period, the same record either way
            return ctrl
        controllers.append(("mpc", mpc))
    print()
    print("| trajectory | period | hours | max abs dT [K] | max abs d net load [kWh] | max abs d metric |")
    print("|---|---|---|---|---|---|")
    for period in ("train", "test"):
        pair = {b: parallel_env(district=district, period=period, hvac_action="power", backend=b)
                for b in ("fast", "citylearn")}
        for name, make in controllers:
            out = {}
            for b, env in pair.items():
                out[b] = simulate(make(env), env)
            dt = np.max(np.abs(out["fast"]["indoor_temp_c"] - out["citylearn"]["indoor_temp_c"]))
            dy = np.max(np.abs(out["fast"]["net_load_kwh"] - out["citylearn"]["net_load_kwh"]))
            m = {b: _metrics(pair[b], out[b]) for b in pair}
            dm = max(abs(m["fast"][k] - m["citylearn"][k]) for k in METRICS)
            print(f"| {name} | {period} | {out['fast']['net_load_kwh'].shape[0]} | {dt:.1e} | {dy:.1e} | {dm:.1e} |")


if __name__ == "__main__":
    main()
