"""Learner update cost against this machine's matmul ceiling, and seeds trained together, measured
in one run (issue 17):

1. one I-SAC update of every agent (actor and both critics, batch 256): TorchRL's `SACLoss` over
   vmapped `MultiAgentMLP`s (the update before, agents/sac_reference.py; with the allocator as
   before, and with the lean learner's `keep_freed_memory()`) against the lean stacked update
   (agents/isac.py; with its narrow output layers as w^T x^T, and with torch's bmm in every
   layer), at 25 and 100 agents, as ms per update, GFLOP/s and share of the ceiling (a large
   float32 matmul on the same threads, timed in the same run);
2. the lean update of S = 1, 3, 5 seeds stacked, and where one lean update's time goes (a
   torch.profiler breakdown: matmuls, Adam, other ops, the rest) with the matmuls' own rate;
3. one MAPPO update (10 epochs of 4 minibatches on a 1024-hour batch, TorchRL's `ClipPPOLoss`);
4. MAPPO collecting from C = 1, 2, 4 district copies in one vector step (`copies`): s per
   training episode on the district;
5. the wall time of training S = 1, 3, 5 seeds together: a training step of S district copies
   (one vector step, envs/vector.py, as training does; and the S steps in turn, as before) + one
   stacked update on the district, and an end-to-end `fit_seeds` on vermont3.

    python benchmarks/learner_throughput.py [--district vermont25] [--threads 2] [--repeats 20] [--compile]
                                            [--agents 100] [--seeds 1,3,5] [--copies 1,2,4] [--episodes 4]

FLOPs per update are the networks' matmuls counted by hand (`sac_flops`).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

# The smallest run of this script, for tests/test_scripts.py (every script runs in CI at its smallest size).
SMALLEST = "--district vermont3 --repeats 1 --sim-steps 2 --agents 6 --seeds 1,2 --copies 1,2 --episodes 2"


class _Spaces:
    """An env's agent spaces with `n` building agents (the 100-agent rows: no shipped district is that big)."""

    def __init__(self, env, n: int):
        self.n_buildings, self.building_agents = n, [f"building_{i}" for i in range(n)]
        self.comfort_band = env.comfort_band  # the learners' observation scale floors read it
        self.observation_names, self.state_names = env.observation_names, env.state_names
        self._env = env

    def action_space(self, _):
        return self._env.action_space(self._env.building_agents[0])

    def observation_space(self, _):
        return self._env.observation_space(self._env.building_agents[0])


def _time(fn, repeats: int) -> float:
    fn()  # warm-up
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - t0) / repeats


def sac_flops(n_agents: int, n_obs: int, n_act: int, hidden: tuple[int, ...], batch: int) -> float:
    """Matmul FLOPs of one SAC update of every agent: per sample the critic loss runs both critics
    forward and backward (x3) and the actor and both target critics forward (x1); the actor loss
    runs the actor forward and backward (x3) and both critics forward and back to the action only (x2)."""
    def macs(n_in, n_out):
        widths = (n_in, *hidden, n_out)
        return sum(a * b for a, b in zip(widths[:-1], widths[1:]))

    actor, critic = macs(n_obs, 2 * n_act), macs(n_obs + n_act, 1)
    per_sample = 2 * critic * 3 + actor + 2 * critic + actor * 3 + 2 * critic * 2
    return 2.0 * per_sample * batch * n_agents


def _raw_batch(s: int, a: int, o: int, u: int, b: int) -> dict:
    return {"obs": torch.randn(s, b, a, o), "action": torch.rand(s, b, a, u), "reward": -torch.rand(s, b, a),
            "next_obs": torch.randn(s, b, a, o), "terminated": torch.zeros(s, b, a)}


# aten ops by what they are: the networks' matmuls, Adam's fused or foreach step, the rest
# (activations, the loss arithmetic, sampling, copies).
_MATMUL = ("aten::bmm", "aten::baddbmm", "aten::addmm", "aten::mm", "aten::addbmm")


def _profile(lean, raw: dict, flops: float, peak: float, repeats: int) -> None:
    """Where one lean I-SAC update's time goes (torch.profiler, self CPU time of the aten ops),
    and the matmuls' own rate: the share of the ceiling the update could reach if everything but
    its matmuls cost nothing."""
    from torch.profiler import ProfilerActivity, profile

    lean.update(raw)  # warm-up
    t0 = time.perf_counter()
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(repeats):
            lean.update(raw)
    wall = (time.perf_counter() - t0) / repeats
    groups = {"matmuls (bmm, baddbmm, addmm, mm)": 0.0, "Adam step (fused / foreach)": 0.0, "other aten ops": 0.0}
    other = {}
    for ev in prof.key_averages():
        if not ev.key.startswith("aten::"):
            continue
        us = ev.self_cpu_time_total / repeats
        if ev.key in _MATMUL:
            groups["matmuls (bmm, baddbmm, addmm, mm)"] += us
        elif "adam" in ev.key or ev.key.startswith("aten::_foreach"):
            groups["Adam step (fused / foreach)"] += us
        else:
            groups["other aten ops"] += us
            other[ev.key] = us
    ops = sum(groups.values())
    print(f"\nWhere one lean {lean.n_agents}-agent update goes (torch.profiler, {repeats} updates, "
          f"{wall * 1e3:.1f} ms each under the profiler):\n")
    print("| part | ms per update | share of the update |")
    print("|---|---|---|")
    for k, us in groups.items():
        print(f"| {k} | {us / 1e3:.1f} | {us / 1e3 / (wall * 1e3):.0%} |")
    top = sorted(other.items(), key=lambda kv: -kv[1])[:6]
    print("| (largest other ops: " + ", ".join(f"{k[6:]} {us / 1e3:.1f} ms" for k, us in top) + ") | | |")
    rest = wall * 1e6 - ops
    print(f"| Python, autograd and dispatch between ops | {rest / 1e3:.1f} | {rest / (wall * 1e6):.0%} |")
    mm = groups["matmuls (bmm, baddbmm, addmm, mm)"] / 1e6
    print(f"\nThe matmuls alone run at {flops / mm / 1e9:.1f} GFLOP/s = {flops / mm / peak:.0%} of the ceiling: an "
          "update with every other op free would reach that share.")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--district", default="vermont25")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--sim-steps", type=int, default=48, help="training steps timed per S on the district")
    p.add_argument("--agents", type=int, default=100, help="the update rows' agent count beside the district's")
    p.add_argument("--seeds", default="1,3,5", help="seeds trained together, comma-separated (1 first)")
    p.add_argument("--copies", default="1,2,4", help="MAPPO's district copies per vector step, comma-separated")
    p.add_argument("--episodes", type=int, default=4,
                   help="training episodes of the timed fits (MAPPO's copies; vermont3's fit_seeds)")
    p.add_argument("--compile", action="store_true",
                   help="also time the lean update with torch.compile of its losses (compiles for about a minute)")
    args = p.parse_args()
    seed_counts, copy_counts = [int(x) for x in args.seeds.split(",")], [int(x) for x in args.copies.split(",")]
    if seed_counts[0] != 1 or copy_counts[0] != 1:
        raise SystemExit("--seeds and --copies start at 1 (the rows' baseline)")
    from coordbench.agents.isac import ISAC, ISACConfig
    from coordbench.agents.mappo import MAPPOConfig
    from coordbench.agents.rollout import Transition, random_policy, run_episodes
    from coordbench.agents.sac_reference import TorchRLSAC, reference_batch
    from coordbench.budgets import Budget
    from coordbench.envs import parallel_env
    from coordbench.envs.vector import copies_of
    from coordbench.agents import batched

    narrow_width = batched.NARROW

    env = parallel_env(district=args.district, period="train")
    torch.set_num_threads(args.threads)  # the env build pins torch to 1 thread for the simulation
    torch.manual_seed(0)
    cfg = ISACConfig(update_threads=args.threads)
    n = env.n_buildings
    o, u = env.observation_space(env.building_agents[0]).shape[0], env.action_space(env.building_agents[0]).shape[0]
    b = cfg.batch_size
    a_mm = torch.randn(2048, 2048)

    def matmul_rate(repeats: int) -> float:
        """The ceiling: FLOP/s of a 2048^3 float32 matmul on this run's threads."""
        return 2 * 2048 ** 3 / _time(lambda: a_mm @ a_mm, repeats)

    peak = matmul_rate(10)

    print(f"\n{args.district}: obs {o}, action {u}, hidden {cfg.hidden}, batch {b}, torch threads "
          f"{torch.get_num_threads()}; float32 matmul ceiling {peak / 1e9:.1f} GFLOP/s (2048^3, this run)\n")
    print("| update | agents x seeds | ms per update | GFLOP/s | share of the ceiling | agent-updates/s |")
    print("|---|---|---|---|---|---|")
    lean_ms = {}

    def row(name, agents, seeds, seconds, ceiling=None):
        gflops = sac_flops(agents * seeds, o, u, cfg.hidden, b) / seconds / 1e9
        print(f"| {name} | {agents} x {seeds} | {seconds * 1e3:.1f} | {gflops:.1f} | {gflops * 1e9 / (ceiling or peak):.1%} | "
              f"{agents * seeds / seconds:.0f} |")

    sizes = (n, args.agents) if n != args.agents else (n,)
    # The update before, exactly as it ran: TorchRL's SACLoss with glibc's default allocator
    # settings (building a lean learner calls keep_freed_memory(), process-wide, so first).
    from coordbench.agents.policy import agent_spaces

    sp = agent_spaces(env)
    for agents in sizes:
        ref = TorchRLSAC(cfg, agents, o, u, sp.low[:1].expand(agents, u), sp.high[:1].expand(agents, u))
        raw = {k: v[0] for k, v in _raw_batch(1, agents, o, u, b).items()}
        td = reference_batch(raw, lambda x: x)  # raw observations: this row is timing only
        row("I-SAC, TorchRL SACLoss, default allocator (before)", agents, 1,
            _time(lambda: ref.update(td), max(3, args.repeats // 2)))
    for agents in sizes:
        view = env if agents == n else _Spaces(env, agents)
        lean = ISAC(cfg, view)
        ref = TorchRLSAC.from_lean(lean)
        raw = _raw_batch(1, agents, o, u, b)
        td = reference_batch({k: v[0] for k, v in raw.items()}, lean.normalizer)
        t_ref = _time(lambda: ref.update(td), max(3, args.repeats // 2))
        # The narrow output layers' operand order (agents/batched.py) on and off, and the ceiling
        # beside them, interleaved three times (medians): this machine's speed drifts by tens of
        # percent within minutes, so these rows' shares are of the ceiling timed between them.
        plain, narrow, ceilings = [], [], []
        for _ in range(3):
            batched.NARROW = 0
            plain.append(_time(lambda: lean.update(raw), args.repeats))
            batched.NARROW = narrow_width
            narrow.append(_time(lambda: lean.update(raw), args.repeats))
            ceilings.append(matmul_rate(5))
        t_lean, ceiling = float(np.median(narrow)), float(np.median(ceilings))
        lean_ms[(agents, 1)] = t_lean
        row("I-SAC, TorchRL SACLoss, keep_freed_memory()", agents, 1, t_ref)
        row(f"I-SAC, lean stacked, every layer torch's bmm (ceiling beside it {ceiling / 1e9:.1f} GFLOP/s)", agents, 1,
            float(np.median(plain)), ceiling)
        row("I-SAC, lean stacked (after; narrow output layers as w^T x^T; same ceiling)", agents, 1, t_lean, ceiling)
    for seeds in seed_counts[1:]:
        lean = ISAC(cfg, env, n_seeds=seeds)
        raw = _raw_batch(seeds, n, o, u, b)
        t = _time(lambda: lean.update(raw), max(3, args.repeats // 2))
        lean_ms[(n, seeds)] = t
        row("I-SAC, lean stacked (after)", n, seeds, t)

    if args.compile:
        # Tried for issue 17: inductor fuses the element-wise ops, but at these shapes its update
        # was slower than eager (docs/benchmarks.md); a row, so that the claim can be rerun.
        for mode in ("default", "max-autotune-no-cudagraphs"):
            lean = ISAC(cfg, env)
            lean.losses = torch.compile(lean.losses, mode=mode, dynamic=False)
            raw = _raw_batch(1, n, o, u, b)
            t0 = time.perf_counter()
            lean.update(raw)
            print(f"(torch.compile, mode {mode}: {time.perf_counter() - t0:.0f} s to compile)")
            row(f"I-SAC, lean stacked, torch.compile of the losses ({mode})", n, 1, _time(lambda: lean.update(raw),
                                                                                            args.repeats))

    _profile(ISAC(cfg, env), _raw_batch(1, n, o, u, b), sac_flops(n, o, u, cfg.hidden, b), peak, args.repeats)

    mappo = MAPPOConfig(update_threads=args.threads).build(env)
    s_dim = env.state_space.shape[0]
    rollout = [Transition(obs=torch.randn(1, n, o), action=torch.rand(1, n, u), reward=-torch.rand(1, n),
                          next_obs=torch.randn(1, n, o), done=(i % 720 == 719), state=torch.randn(1, s_dim),
                          next_state=torch.randn(1, s_dim)) for i in range(1024)]  # one copy
    log_probs = [torch.randn(1, n) for _ in range(1024)]
    t_mappo = _time(lambda: mappo.update(rollout, log_probs), 2)
    print(f"\nMAPPO, TorchRL ClipPPOLoss: one update (10 epochs x 4 minibatches of 256 h on a 1024-h x {n}-agent "
          f"batch) {t_mappo * 1e3:.0f} ms = {t_mappo / 1024 * 1e3:.2f} ms per env step of the batch")

    # MAPPO collecting from C district copies in one vector step (envs/vector.py)
    print(f"\n| MAPPO copies | {args.district}: s per training episode ({args.episodes} episodes, fit, "
          "no frozen scores) | x one copy |")
    print("|---|---|---|")
    base = None
    for copies in copy_counts:
        learner = MAPPOConfig(update_threads=args.threads, eval_every=0, copies=copies).build(env)
        t0 = time.perf_counter()
        learner.fit(env, Budget(name="bench", train_steps=args.episodes * env.window.steps, description=""), seed=0)
        per_episode = (time.perf_counter() - t0) / args.episodes
        base = base or per_episode
        print(f"| {copies} | {per_episode:.2f} | {per_episode / base:.2f} |")

    # Seeds trained together: S district copies in one vector step (or stepped in turn), one stacked update per step.
    print(f"\n| seeds together | {args.district}: s per training step (S copies in one vector step + 1 update) | "
          "x one seed | S copies stepped in turn [ms] | vermont3 fit_seeds end to end [s] | x one seed |")
    print("|---|---|---|---|---|---|")
    small = parallel_env(district="vermont3", period="train")
    base = None
    for seeds in seed_counts:
        envs = [env] * seeds if seeds == 1 else [parallel_env(district=args.district, period="train") for _ in range(seeds)]
        rand = [random_policy(e, i) for i, e in enumerate(envs)]
        steps = 0

        class _Stop(Exception):
            pass

        def on_step(_):
            nonlocal steps
            steps += 1
            if steps >= args.sim_steps:
                raise _Stop

        torch.set_num_threads(1)  # the simulation runs on one thread, as in training
        sims = []
        for target in (copies_of(envs) or envs, envs):  # as training steps them; then in turn
            steps = 0
            t0 = time.perf_counter()
            try:
                run_episodes(target, lambda obs: np.stack([r(x) for r, x in zip(rand, obs)]), on_step=on_step)
            except _Stop:
                pass
            sims.append((time.perf_counter() - t0) / steps)
        sim, in_turn = sims
        per_step = sim + lean_ms[(n, seeds)]
        torch.set_num_threads(args.threads)
        learner = ISACConfig(update_threads=args.threads, eval_every=0).build_seeds([small] * seeds)
        smalls = [parallel_env(district="vermont3", period="train") for _ in range(seeds)]
        t0 = time.perf_counter()
        learner.fit_seeds(smalls, Budget(name="bench", train_steps=args.episodes * 48, description=""),
                           list(range(seeds)))
        e2e = time.perf_counter() - t0
        if base is None:
            base = (per_step, e2e)
        print(f"| {seeds} | {per_step:.3f} (sim {sim * 1e3:.1f} ms + update {lean_ms[(n, seeds)] * 1e3:.0f} ms) | "
              f"{per_step / base[0]:.2f} | {in_turn * 1e3:.1f} | {e2e:.1f} | {e2e / base[1]:.2f} |")
    print(f"\nvermont3 end to end: {args.episodes} episodes of 48 h (1 random warm-up, then one update per hour), "
          "frozen-policy scoring off.")


if __name__ == "__main__":
    main()
