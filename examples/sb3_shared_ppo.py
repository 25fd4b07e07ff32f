"""Parameter-shared PPO from Stable-Baselines3 on coordbench's building agents, through SuperSuit.

The usual route for a PettingZoo ParallelEnv: SuperSuit turns the building agents into the slots
of one vectorised env (every house is one slot, all slots share one policy), SB3 trains PPO on it.
Run (needs `pip install -e ".[clients]"`; about 30 s on vermont3):

    python examples/sb3_shared_ppo.py --district vermont3 --steps 12000

It prints the frozen policy's test-period return, comfort and tracking against a uniform random
policy's. This is a client example, not a leaderboard controller: the learners coordbench ranks
are registered controllers (see the README's "Adding a controller" and docs/controllers.md).
"""

from __future__ import annotations

import argparse

import numpy as np

# The smallest run of this script, for tests/test_scripts.py (every script runs in CI at its smallest size).
SMALLEST = "--district vermont3 --steps 384"
SMALLEST_NEEDS = ("supersuit", "stable_baselines3")  # the extra "clients"


def train(*, district: str = "vermont3", steps: int = 12000, seed: int = 0):
    """PPO with one policy shared by every building agent; returns (model, obs normaliser)."""
    import supersuit as ss
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecNormalize

    from coordbench import envs

    env = envs.parallel_env(district=district, period="train")  # building agents only: one action box each
    venv = ss.pettingzoo_env_to_vec_env_v1(env)
    venv = ss.concat_vec_envs_v1(venv, 1, num_cpus=0, base_class="stable_baselines3")
    venv = VecNormalize(venv, norm_obs=True, norm_reward=True, gamma=0.99)
    n_steps = max(64, min(512, steps // 2))
    # PPO(seed=...) would call venv.seed(), which SuperSuit's ConcatVecEnv lacks; the simulation
    # is deterministic, so seeding torch/numpy/random (all of PPO's randomness) is the same thing.
    set_random_seed(seed)
    # Initial action noise std exp(-1) = 0.37 instead of 1: the boxes are [0, 1] and [-1, 1] wide.
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=64, gamma=0.99, verbose=0,
                policy_kwargs={"log_std_init": -1.0})
    # SB3's default logger makes an empty tempdir/SB3-<date> folder per training even at verbose=0;
    # a logger with no outputs writes nothing anywhere.
    model.set_logger(Logger(folder=None, output_formats=[]))
    model.learn(total_timesteps=steps)
    venv.training = False  # freeze the observation statistics for evaluation
    return model, venv


def evaluate(policy, *, district: str = "vermont3", period: str = "test") -> dict:
    """One episode of `policy` (stacked building observations (N, O) -> actions (N, 2)) on a plain
    ParallelEnv loop: return, mean comfort violation [K per house and hour], mean |y - r| [kWh]."""
    from coordbench import envs

    env = envs.parallel_env(district=district, period=period)
    obs, infos = env.reset(seed=0)
    ret, viol, err = 0.0, [], []
    while env.agents:
        act = policy(np.stack([obs[a] for a in env.building_agents]))
        obs, rewards, _, _, infos = env.step({a: act[i] for i, a in enumerate(env.building_agents)})
        ret += rewards[env.building_agents[0]]
        viol.append(np.mean([infos[a]["comfort_violation_k"] for a in env.building_agents]))
        err.append(abs(sum(infos[a]["net_load_kwh"] for a in env.building_agents) - env.reference_kwh[env.step_index - 1]))
    return {"return": ret, "violation_k": float(np.mean(viol)), "abs_error_kwh": float(np.mean(err))}


def shared_policy(model, venv):
    """The trained shared policy as (N, O) raw observations -> (N, 2) actions within the action box."""
    return lambda obs: model.predict(venv.normalize_obs(obs), deterministic=True)[0]


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--district", default="vermont3")
    p.add_argument("--steps", type=int, default=12000, help="PPO timesteps (agent-steps: houses x hours)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    model, venv = train(district=args.district, steps=args.steps, seed=args.seed)
    ppo = evaluate(shared_policy(model, venv), district=args.district)
    rng = np.random.default_rng(args.seed)
    rand = evaluate(lambda obs: np.column_stack([rng.uniform(0, 1, len(obs)), rng.uniform(-1, 1, len(obs))]),
                    district=args.district)
    print(f"{args.district}, test period, {args.steps} PPO timesteps, seed {args.seed}\n")
    print("| policy | return | mean violation [K] | mean abs(y - r) [kWh] |")
    print("|---|---|---|---|")
    for name, m in (("shared PPO", ppo), ("uniform random", rand)):
        print(f"| {name} | {m['return']:.2f} | {m['violation_k']:.2f} | {m['abs_error_kwh']:.2f} |")


if __name__ == "__main__":
    main()
