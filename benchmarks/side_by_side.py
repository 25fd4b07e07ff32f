"""The 25-agent I-SAC update as the leaderboard's pool runs it, on 1 thread beside the other
core's work, against the two other ways 2 cores could run it, interleaved in one run (issue 12):

1. alone on 1 thread (the other core idle);
2. on 1 thread beside a cache-resident matmul loop on the other core (512 x 512, 1 MB: it
   takes the core, not the memory);
3. on 1 thread beside a second update on the other core: how one seed of the full study trains
   its two SAC learners (I-SAC and the hybrid), 72,000 updates each;
4. alone on 2 threads: the learners one after the other instead;

and then the two learners' trainings themselves side by side, as the pool runs them (I-SAC and
the hybrid, 1 thread each, frozen-policy scores off): a random warm-up episode, then `--episodes`
updating ones, each training step split into its update and the rest (simulation, acting, the
replay batch; the hybrid's battery QP), with the full budget's 72,000 steps at that rate.

    python benchmarks/side_by_side.py [--district vermont25] [--updates 60] [--rounds 3] [--episodes 1]

Why: those updates are almost all of the full study's critical path, and this machine's speed
moves by tens of percent within minutes, so only ratios measured together mean anything. The
matmul ceiling (2048^3, 1 thread) is timed in each round; "updates/s of 2 cores" counts both
processes' updates in mode 3.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import time

import numpy as np
import torch

from learner_throughput import _raw_batch, sac_flops

# The smallest run of this script, for tests/test_scripts.py (every script runs in CI at its smallest size).
SMALLEST = "--district vermont3 --updates 2 --rounds 1 --episodes 1"

MODES = ("alone, 1 thread", "1 thread, a matmul loop on the other core", "1 thread, another update on the other core",
         "alone, 2 threads")


def _env(district: str):
    from coordbench.envs import parallel_env

    return parallel_env(district=district, period="train")


def _learner(env, threads: int):
    from coordbench.agents.isac import ISAC, ISACConfig

    torch.set_num_threads(threads)  # the env build pins torch to 1 thread for the simulation
    torch.manual_seed(0)
    lean = ISAC(ISACConfig(update_threads=threads), env)
    o, u = lean.n_obs, lean.n_act
    return lean, _raw_batch(1, lean.n_agents, o, u, lean.cfg.batch_size), (lean.n_agents, o, u, lean.cfg.hidden)


def _background(kind: str, district: str, ready, stop) -> None:
    """The other core's work until `stop`: a matmul loop or lean updates, on 1 thread."""
    torch.set_num_threads(1)
    if kind == "matmul":
        a = torch.randn(512, 512)
        work = lambda: a @ a  # noqa: E731
    else:
        lean, raw, _ = _learner(_env(district), 1)
        work = lambda: lean.update(raw)  # noqa: E731
    work()
    ready.set()
    while not stop.is_set():
        work()


def _training(name: str, district: str, episodes: int) -> tuple[float, float]:
    """One learner's training (`isac` or `hybrid`) in a leaderboard pool worker: (s per updating
    training step, s of it in the update)."""
    import os

    torch.set_num_threads(int(os.environ["COORDBENCH_MAX_THREADS"]))  # the worker's share, as executors._job sets it
    from coordbench import registry
    from coordbench.agents.isac import ISAC
    from coordbench.budgets import Budget
    from coordbench.envs import parallel_env

    spec = registry.get(name)
    off = {"eval_every": 0}
    cfg = spec.make_config(off if name == "isac" else {"building_options": off})
    env = parallel_env(district=district, period="train", central_agent=spec.central_agent)
    controller = spec.build(cfg, env)
    spent, marks = [0.0], []  # update seconds so far; (time, update seconds) at each episode's end
    update, end_episode = ISAC.update, ISAC.end_episode

    def timed_update(self, batch):
        t0 = time.perf_counter()
        out = update(self, batch)
        spent[0] += time.perf_counter() - t0
        return out

    def marked_end(self, *args):
        marks.append((time.perf_counter(), spent[0]))
        return end_episode(self, *args)

    ISAC.update, ISAC.end_episode = timed_update, marked_end
    steps = env.window.steps
    controller.fit(env, budget=Budget(name="bench", train_steps=(1 + episodes) * steps, description=""), seed=0)
    (t0, u0), (t1, u1) = marks[0], marks[-1]  # the end of the warm-up, the end of the last episode
    return (t1 - t0) / (episodes * steps), (u1 - u0) / (episodes * steps)


def _median_ms(fn, n: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)) * 1e3


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--district", default="vermont25")
    p.add_argument("--updates", type=int, default=60, help="updates timed per mode and round (their median)")
    p.add_argument("--rounds", type=int, default=3, help="passes over the modes (medians of the rounds reported)")
    p.add_argument("--episodes", type=int, default=1, help="updating episodes of the side-by-side trainings (0: none)")
    args = p.parse_args()
    ctx = mp.get_context("spawn")
    env = _env(args.district)
    one, raw, (agents, o, u, hidden) = _learner(env, 1)
    two, _, _ = _learner(env, 2)
    flops = sac_flops(agents, o, u, hidden, one.cfg.batch_size)
    big = torch.randn(2048, 2048)
    ms = {m: [] for m in MODES}
    ceilings = []
    for _ in range(args.rounds):
        torch.set_num_threads(1)
        ceilings.append(2 * 2048 ** 3 / (_median_ms(lambda: big @ big, 5) / 1e3))
        for mode in MODES:
            stop, ready, proc = ctx.Event(), ctx.Event(), None
            if mode.startswith("1 thread,"):
                kind = "matmul" if "matmul" in mode else "update"
                proc = ctx.Process(target=_background, args=(kind, args.district, ready, stop), daemon=True)
                proc.start()
                if not ready.wait(300):
                    raise RuntimeError(f"the background {kind} did not start within 300 s")
            learner = two if mode.endswith("2 threads") else one
            torch.set_num_threads(2 if learner is two else 1)
            ms[mode].append(_median_ms(lambda: learner.update(raw), args.updates))
            if proc is not None:
                stop.set()
                proc.join()
    ceiling = float(np.median(ceilings))
    print(f"\n{args.district}: {agents} agents, obs {o}, action {u}, hidden {hidden}, batch {one.cfg.batch_size}, "
          f"{flops / 1e9:.2f} GFLOP per update; 1-thread matmul ceiling {ceiling / 1e9:.1f} GFLOP/s (2048^3, median of "
          f"{args.rounds} rounds: {', '.join(f'{c / 1e9:.1f}' for c in ceilings)})\n")
    print("| the update | ms per update (rounds) | x alone on 1 thread | share of the 1-thread ceiling | "
          "updates/s of 2 cores |")
    print("|---|---|---|---|---|")
    base = float(np.median(ms[MODES[0]]))
    for mode in MODES:
        t = float(np.median(ms[mode]))
        per_s = (2 if "another update" in mode else 1) * 1e3 / t
        share = flops / (t / 1e3) / ceiling / (2 if mode.endswith("2 threads") else 1)
        print(f"| {mode} | {t:.1f} ({', '.join(f'{x:.1f}' for x in ms[mode])}) | {t / base:.2f} | {share:.0%} | "
              f"{per_s:.1f} |")
    print("\nThe 2-thread row's share is of twice the 1-thread ceiling.")
    if args.episodes < 1:
        return
    from coordbench.budgets import get_budget
    from coordbench.executors import process_pool

    with process_pool(2, 1) as pool:  # the leaderboard's pool on 2 cores: 2 workers of 1 thread
        futures = {name: pool.submit(_training, name, args.district, args.episodes) for name in ("isac", "hybrid")}
        got = {name: f.result() for name, f in futures.items()}
    full = get_budget("full").train_steps
    print(f"\nI-SAC and the hybrid training side by side, 1 thread each, {args.episodes} updating episode(s) after "
          "the random warm-up, frozen-policy scores off:\n")
    print(f"| learner | ms per training step | the update | the rest | the full budget's {full:,} steps at that rate [min] |")
    print("|---|---|---|---|---|")
    for name in ("isac", "hybrid"):
        step, upd = got[name]
        print(f"| {name} | {step * 1e3:.1f} | {upd * 1e3:.1f} | {(step - upd) * 1e3:.1f} | {full * step / 60:.0f} |")


if __name__ == "__main__":
    main()
