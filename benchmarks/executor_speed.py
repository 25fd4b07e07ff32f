"""Leaderboard wall time by executor: the same runs serially (the baseline, in this run), on the
local process pool and on Ray, each into a fresh folder; prints times, speed-ups and whether
the tables are identical. Then a pool's start-up: one RBC run on vermont3 per worker, on
spawned workers (the baseline) and on workers forked from the fork server (the first pool, which
starts the server, and a second one).

    python benchmarks/executor_speed.py [--district vermont25] [--controllers mpc,battery_mpc] [--seeds 1]

On vermont3 the runs last seconds and the pool's start-up (its fork server imports torch and
CityLearn once) weighs; vermont25 runs last minutes, which is what the leaderboard spends.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

from coordbench import executors
from coordbench.executors import default_workers
from coordbench.leaderboard import leaderboard
from coordbench.runner import RunConfig

# The smallest run of this script, for tests/test_scripts.py (every script runs in CI at its smallest size).
SMALLEST = "--district vermont3 --controllers rbc --executors serial,process --workers 2"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--district", default="vermont25")
    p.add_argument("--controllers", default="mpc,battery_mpc")
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--budget", default="smoke")
    p.add_argument("--workers", type=int, default=default_workers())
    p.add_argument("--executors", default="serial,process,ray")
    args = p.parse_args()
    names = args.controllers.split(",")
    with tempfile.TemporaryDirectory() as tmp:
        # Warm the shared caches (sizing, baseline, RBC loads, MPC identification) so every executor
        # times the same work.
        leaderboard(district=args.district, controllers=names, seeds=1, budget=args.budget, out=Path(tmp, "warm"),
                    progress=False, executor="serial", figures=False)
        times, csv = {}, {}
        for ex in args.executors.split(","):
            out = Path(tmp, ex)
            t0 = time.perf_counter()
            leaderboard(district=args.district, controllers=names, seeds=args.seeds, budget=args.budget, out=out,
                        progress=False, executor=ex, workers=args.workers, figures=False)
            times[ex] = time.perf_counter() - t0
            csv[ex] = (out / "results.csv").read_text()
    base = times.get("serial", next(iter(times.values())))
    print(f"{args.district}: {len(names)} controllers x {args.seeds} seeds, budget {args.budget}, "
          f"{args.workers} workers ({default_workers()} cores)\n")
    print("| executor | wall [s] | speed-up vs serial | table identical |")
    print("|---|---|---|---|")
    first = next(iter(csv.values()))
    for ex, t in times.items():
        print(f"| {ex} | {t:.1f} | {base / t:.2f} | {csv[ex] == first} |")
    startup(args.workers)


def startup(workers: int) -> None:
    """Wall time from creating a pool to the end of one vermont3 RBC run per worker."""

    def timed(make_pool, tmp):
        t0 = time.perf_counter()
        with make_pool() as pool:
            futures = [pool.submit(executors._job, [asdict(RunConfig(controller="rbc", district="vermont3", seed=s))],
                                   [str(Path(tmp, f"rbc_{s}"))], None) for s in range(workers)]
            [f.result() for f in futures]
        return time.perf_counter() - t0

    rows = []
    for label, method in (("spawned", "spawn"), ("fork server, first pool", None), ("fork server, next pool", None)):
        with tempfile.TemporaryDirectory() as tmp:
            rows.append((label, timed(lambda: executors.process_pool(workers, 1, start_method=method), tmp)))
    print(f"\npool start-up: {workers} workers, one vermont3 RBC run each\n")
    print("| workers | wall [s] | vs spawned |")
    print("|---|---|---|")
    for label, t in rows:
        print(f"| {label} | {t:.2f} | {rows[0][1] / t:.2f} |")


if __name__ == "__main__":
    main()
