"""I-SAC agent-updates per second, batched over the agent dimension against a per-agent loop of
N separate learners (same loss, same network sizes), measured in one run; the FLOP-based
ceiling of this machine and the fraction of it each reaches; and the time of one MAPPO update
epoch on a 1024-step x N-agent batch.

    python benchmarks/learner_throughput.py [--district vermont25] [--threads 2] [--repeats 20]

An "agent-update" is one gradient step of one agent's actor and both critics on a 256-sample
batch. FLOPs per update are the networks' matmuls counted by hand (`_sac_flops`); the ceiling is the
FLOP rate of a large float32 matmul in the same run, on the same threads.
Target (issue 4): batched >= 2x the loop.
"""

from __future__ import annotations

import argparse
import time

import torch


def _batch(n_agents: int, n_obs: int, n_act: int, b: int):
    from tensordict import TensorDict

    from coordbench.agents.networks import GROUP

    done = torch.zeros(b, n_agents, 1, dtype=torch.bool)
    return TensorDict({(GROUP, "observation"): torch.randn(b, n_agents, n_obs), (GROUP, "action"): torch.rand(b, n_agents, n_act),
                       ("next", GROUP, "observation"): torch.randn(b, n_agents, n_obs),
                       ("next", GROUP, "reward"): torch.randn(b, n_agents, 1),
                       ("next", GROUP, "done"): done, ("next", GROUP, "terminated"): done.clone()}, batch_size=[b])


class _OneAgentView:
    """The env seen by one building only: the per-agent loop's learners each own one network."""

    def __init__(self, env):
        self.n_buildings, self.building_agents = 1, env.building_agents[:1]
        self.action_space, self.observation_space = env.action_space, env.observation_space


def _time(fn, repeats: int) -> float:
    fn()  # warm-up
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - t0) / repeats


def _sac_flops(n_agents: int, n_obs: int, n_act: int, hidden: tuple[int, ...], batch: int) -> float:
    """Matmul FLOPs of one SAC update of every agent (2 critics, targets, actor), counted by hand:
    per sample the critic loss runs both critics forward and backward (x3) and the actor and both
    target critics forward (x1); the actor loss runs the actor forward and backward (x3) and both
    critics forward and back to the action only (x2)."""
    def macs(n_in, n_out):
        widths = (n_in, *hidden, n_out)
        return sum(a * b for a, b in zip(widths[:-1], widths[1:]))

    actor, critic = macs(n_obs, 2 * n_act), macs(n_obs + n_act, 1)
    per_sample = 2 * critic * 3 + actor + 2 * critic + actor * 3 + 2 * critic * 2
    return 2.0 * per_sample * batch * n_agents


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--district", default="vermont25")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--repeats", type=int, default=20)
    args = p.parse_args()
    from coordbench.agents.isac import ISACConfig
    from coordbench.agents.mappo import MAPPOConfig
    from coordbench.envs import parallel_env

    env = parallel_env(district=args.district, period="train")
    torch.set_num_threads(args.threads)  # the env build pins torch to 1 thread for the simulation
    torch.manual_seed(0)
    cfg = ISACConfig()
    n = env.n_buildings
    n_obs, n_act = env.observation_space(env.building_agents[0]).shape[0], env.action_space(env.building_agents[0]).shape[0]
    batched = cfg.build(env)
    big = _batch(n, n_obs, n_act, cfg.batch_size)
    singles = [cfg.build(_OneAgentView(env)) for _ in range(n)]
    smalls = [_batch(1, n_obs, n_act, cfg.batch_size) for _ in range(n)]

    def loop():
        for learner, b in zip(singles, smalls):
            learner.update(b)

    t_batched = _time(lambda: batched.update(big), args.repeats)
    t_loop = _time(loop, max(3, args.repeats // 4))
    f_batched = _sac_flops(n, n_obs, n_act, cfg.hidden, cfg.batch_size)
    a = torch.randn(2048, 2048)
    t_mm = _time(lambda: a @ a, 10)
    peak = 2 * 2048 ** 3 / t_mm

    mappo = MAPPOConfig(epochs=1).build(env)
    from coordbench.agents.rollout import Transition

    s = env.state_space.shape[0]
    rollout = [Transition(obs=torch.randn(n, n_obs), action=torch.rand(n, n_act), reward=-1.0, next_obs=torch.randn(n, n_obs),
                          done=(i % 720 == 719), state=torch.randn(s), next_state=torch.randn(s)) for i in range(1024)]
    log_probs = [torch.randn(n) for _ in range(1024)]
    t_epoch = _time(lambda: mappo.update(rollout, log_probs), max(3, args.repeats // 4))

    rows = [("I-SAC batched (one vmapped learner)", n / t_batched, t_batched * 1e3),
            (f"I-SAC loop ({n} separate learners)", n / t_loop, t_loop * 1e3)]
    print(f"\n{args.district}: {n} agents, obs {n_obs}, action {n_act}, hidden {cfg.hidden}, batch {cfg.batch_size}, "
          f"torch threads {torch.get_num_threads()}\n")
    print("| learner | agent-updates/s | ms per update of all agents | GFLOP/s | fraction of matmul ceiling |")
    print("|---|---|---|---|---|")
    for name, rate, ms in rows:
        gflops = f_batched / (ms / 1e3) / 1e9  # same arithmetic either way: N agents' update
        print(f"| {name} | {rate:.0f} | {ms:.1f} | {gflops:.1f} | {gflops * 1e9 / peak:.1%} |")
    print(f"\nbatched / loop: {t_loop / t_batched:.2f}x (target >= 2x)")
    print(f"FLOPs per update of all {n} agents: {f_batched / 1e9:.2f} GFLOP; float32 matmul ceiling: {peak / 1e9:.1f} GFLOP/s; "
          f"ceiling on agent-updates/s: {n * peak / f_batched:.0f}")
    print(f"MAPPO: one update epoch on a 1024 x {n} batch (4 minibatches of 256 steps): {t_epoch * 1e3:.0f} ms")


if __name__ == "__main__":
    main()
