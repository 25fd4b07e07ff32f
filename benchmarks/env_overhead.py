"""Step time of coordbench's ParallelEnv against raw CityLearn on the same district, measured
in one run: with CityLearn's plain step (target: our overhead <= 10 %) and with coordbench's
bit-identical shortcuts (envs/simulation.py; on vermont25 the first three took a step from 45 to
17 ms, the idle-store and action-feedback ones from 17 to 12.5 ms), and the wall time of one RBC
test month.

    python benchmarks/env_overhead.py [--district vermont25] [--steps 200] [--repeats 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

# The smallest run of this script, for tests/test_scripts.py (every script runs in CI at its smallest size).
SMALLEST = "--district vermont3 --steps 5 --repeats 1"


def _time_raw(district, steps: int) -> float:
    from coordbench.envs.simulation import make_citylearn_env

    raw, win = make_citylearn_env(district, "test", shortcuts=False)
    raw.reset()
    actions = [[0.5 if n == "cooling_or_heating_device" else 0.05 for n in names] for names in raw.action_names]
    for _ in range(win.pre_roll):
        raw.step(actions)
    t0 = time.perf_counter()
    for _ in range(steps):
        raw.step(actions)
    return (time.perf_counter() - t0) / steps


def time_env_steps(env, steps: int) -> float:
    """Seconds per `env.step` over `steps` steps of fixed actions after a reset (also used by
    benchmarks/fast_backend.py)."""
    env.reset()
    actions = {a: np.array([0.5, 0.05], np.float32) for a in env.possible_agents}
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(actions)
    return (time.perf_counter() - t0) / steps


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--district", default="vermont25")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    import torch

    torch.set_num_threads(1)  # as the simulation runs in training (envs.threads): raw CityLearn too
    from coordbench import registry
    from coordbench.envs import load_district, parallel_env
    from coordbench.runner import simulate

    district = load_district(args.district)
    # CityLearn steps both (backend="citylearn"): this benchmark measures the wrapper and the
    # shortcuts through CityLearn; benchmarks/fast_backend.py measures the fast backend.
    plain = parallel_env(district=district, period="test", hvac_action="power", citylearn_shortcuts=False,
                         backend="citylearn")
    env = parallel_env(district=district, period="test", hvac_action="power", backend="citylearn")
    steps = min(args.steps, env.window.steps)
    raw_t, plain_t, our_t = [], [], []
    for _ in range(args.repeats):  # interleaved, so drift on a busy machine hits all alike
        raw_t.append(_time_raw(district, steps))
        plain_t.append(time_env_steps(plain, steps))
        our_t.append(time_env_steps(env, steps))
    raw_ms, plain_ms, our_ms = (1e3 * np.median(t) for t in (raw_t, plain_t, our_t))
    t0 = time.perf_counter()
    test_env = parallel_env(district=district, period="test")
    simulate(registry.get("rbc").make_config().build(test_env), test_env)
    rbc_s = time.perf_counter() - t0
    print(f"district {district.name}: {district.n_buildings} buildings, {steps} steps x {args.repeats} repeats (median)")
    print("| what | time | ratio to raw CityLearn |")
    print("|---|---|---|")
    print(f"| raw CityLearnEnv.step | {raw_ms:.2f} ms/step | 1.000 |")
    print(f"| coordbench ParallelEnv.step, CityLearn's plain step | {plain_ms:.2f} ms/step | {plain_ms / raw_ms:.3f} |")
    print(f"| overhead of the ParallelEnv | {plain_ms - raw_ms:+.2f} ms/step | {100 * (plain_ms / raw_ms - 1):+.1f} % "
          "(target <= 10 %) |")
    print(f"| coordbench ParallelEnv.step, with the shortcuts | {our_ms:.2f} ms/step | {our_ms / raw_ms:.3f} |")
    print(f"| one RBC test month ({test_env.window.steps} h, env build + pre-roll + episode) | {rbc_s:.1f} s | |")


if __name__ == "__main__":
    main()
