"""The episode loop every learner and evaluation shares: step the env with the learner's building
actions (and a partner's actions for the other groups, e.g. the battery MPC in the hybrid), and
hand each transition to the learner as tensors of shape (A, ...); and the progress report of a
training."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch

from coordbench.envs.parallel_env import CENTRAL
from coordbench.envs.vector import DistrictVectorEnv

log = logging.getLogger(__name__)


@dataclass(frozen=True, kw_only=True)
class Transition:
    """One step of the building agents; with seeds trained together, every tensor has a leading
    seed dimension S (one district copy per seed)."""

    obs: torch.Tensor  # ([S,] A, O) local observations before the action
    action: torch.Tensor  # ([S,] A, U)
    reward: torch.Tensor  # ([S,] A) each building agent's reward (all equal under the SPEC's shared reward)
    next_obs: torch.Tensor  # ([S,] A, O)
    done: bool  # the period ended (a time limit the agents can see through the hour features)
    state: torch.Tensor  # ([S,] S_dim) district state before the action (for centralized critics)
    next_state: torch.Tensor

    def of_seed(self, i: int) -> "Transition":
        """Seed i's transition, without the seed dimension."""
        return Transition(obs=self.obs[i], action=self.action[i], reward=self.reward[i], next_obs=self.next_obs[i],
                          done=self.done, state=self.state[i], next_state=self.next_state[i])


def local_obs(env, observations) -> torch.Tensor:
    return torch.as_tensor(np.stack([observations[a] for a in env.building_agents]), dtype=torch.float32)


def building_actions(env, actions: np.ndarray) -> dict:
    return {a: np.asarray(actions[i], dtype=np.float32) for i, a in enumerate(env.building_agents)}


def random_policy(env, seed: int) -> Callable[[torch.Tensor], np.ndarray]:
    """Uniform over each building agent's action box: the yardstick a learner must beat."""
    rng = np.random.default_rng(seed)
    space = env.action_space(env.building_agents[0])
    return lambda obs: rng.uniform(space.low, space.high, (env.n_buildings, space.shape[0])).astype(np.float32)


def run_episode(env, policy: Callable[[torch.Tensor], np.ndarray], partner=None,
                on_step: Callable[[Transition], None] | None = None, stats: dict | None = None,
                options: dict | None = None) -> float:
    """One episode of `policy` (local obs (A, O) -> actions (A, U)); returns the episode return
    (of the shared reward: with per-agent comfort credit, the agents' mean). A `stats` dict gets
    the return's two parts, `tracking` and `comfort`, and the (K, N) `net_load_kwh` and
    `indoor_temp_c` of the episode; `options`: the env's reset options."""
    return run_episodes([env], lambda o: np.asarray(policy(o[0]))[None], partners=[partner],
                        on_step=None if on_step is None else (lambda t: on_step(t.of_seed(0))),
                        stats=None if stats is None else [stats], options=None if options is None else [options])[0]


def run_episodes(envs: list, policy: Callable[[torch.Tensor], np.ndarray], partners: list | None = None,
                 on_step: Callable[[Transition], None] | None = None, stats: list[dict] | None = None,
                 options: list[dict] | None = None) -> list[float]:
    """One episode on each of S district copies stepped in lockstep (the seeds of a learner
    trained together): `policy` maps (S, A, O) to (S, A, U); `on_step` gets Transitions with a
    leading seed dimension. Returns each copy's return; `stats` (S dicts) as in `run_episode`;
    `options`: each copy's reset options (`Learner.reset_options`)."""
    if isinstance(envs, DistrictVectorEnv):
        return _run_vector(envs, policy, on_step, stats, options)
    partners = partners or [None] * len(envs)
    options = options or [None] * len(envs)
    out = []
    for env, partner, opts in zip(envs, partners, options):
        out.append(env.reset(options=opts))
        if partner is not None:
            partner.reset(env)
    obs, infos = [o for o, _ in out], [i for _, i in out]
    state = torch.stack([torch.as_tensor(env.state()) for env in envs])
    totals = [0.0] * len(envs)
    parts = [{"tracking": 0.0, "comfort": 0.0, "net_load_kwh": [], "indoor_temp_c": []} for _ in envs]
    while envs[0].agents:
        o = torch.stack([local_obs(env, ob) for env, ob in zip(envs, obs)])
        act = np.asarray(policy(o), dtype=np.float32)
        rewards, dones = [], []
        for i, (env, partner) in enumerate(zip(envs, partners)):
            actions = building_actions(env, act[i])
            if env.central_agent:
                if partner is None:
                    raise ValueError("in central mode a learner of the building agents needs a partner for `central`")
                actions[CENTRAL] = partner.act(obs[i], infos[i])[CENTRAL]
            obs[i], rew, terms, _, infos[i] = env.step(actions)
            r = np.array([rew[a] for a in env.building_agents])
            totals[i] += float(r[0]) if np.all(r == r[0]) else float(r.mean())  # the mean is the shared reward
            rewards.append(r)
            dones.append(bool(terms[env.building_agents[0]]))
            if stats is not None:  # only when asked: this loop is every training step
                b = env.building_agents
                tracking = [infos[i][a]["reward_tracking"] for a in b]  # the agents' mean, exact when shared
                parts[i]["tracking"] += tracking[0] if tracking.count(tracking[0]) == len(b) else float(np.mean(tracking))
                parts[i]["comfort"] += float(np.mean([infos[i][a]["reward_comfort"] for a in b]))
                for key in ("net_load_kwh", "indoor_temp_c"):
                    parts[i][key].append([infos[i][a][key] for a in b])
        next_state = torch.stack([torch.as_tensor(env.state()) for env in envs])
        if on_step is not None:
            on_step(Transition(obs=o, action=torch.as_tensor(act), reward=torch.as_tensor(np.stack(rewards), dtype=torch.float32),
                               next_obs=torch.stack([local_obs(env, ob) for env, ob in zip(envs, obs)]),
                               done=all(dones), state=state, next_state=next_state))
        state = next_state
    if stats is not None:
        for s, p in zip(stats, parts):
            s.update({k: np.asarray(v) if isinstance(v, list) else v for k, v in p.items()})
    return totals


def _run_vector(venv: DistrictVectorEnv, policy, on_step, stats, options=None) -> list[float]:
    """`run_episodes` on the E copies of a vector env, stepped in one call each hour."""
    obs = torch.from_numpy(venv.reset(options=options))
    state = torch.from_numpy(venv.state())
    totals = np.zeros(venv.copies)
    parts = [{"tracking": 0.0, "comfort": 0.0, "net_load_kwh": [], "indoor_temp_c": []} for _ in range(venv.copies)]
    done = False
    while not done:
        act = np.asarray(policy(obs), dtype=np.float32)  # (E, A, U)
        hvac, battery = act[..., 0], act[..., 1]
        next_obs, rewards, done, info = venv.step(hvac, battery)
        next_obs, next_state = torch.from_numpy(next_obs), torch.from_numpy(venv.state())
        # the shared reward (all agents equal) or, with own comfort, the agents' mean, as above
        totals += np.where(np.all(rewards == rewards[:, :1], axis=1), rewards[:, 0], rewards.mean(axis=1))
        if stats is not None:
            for i, p in enumerate(parts):
                p["tracking"] += float(np.mean(info["reward_tracking"][i]))  # (E,) shared, (E, N) own
                p["comfort"] += float(info["reward_comfort"][i].mean())
                for key in ("net_load_kwh", "indoor_temp_c"):
                    p[key].append(info[key][i].tolist())
        if on_step is not None:
            on_step(Transition(obs=obs, action=torch.as_tensor(act), reward=torch.as_tensor(rewards, dtype=torch.float32),
                               next_obs=next_obs, done=done, state=state, next_state=next_state))
        obs, state = next_obs, next_state
    if stats is not None:
        for s, p in zip(stats, parts):
            s.update({k: np.asarray(v) if isinstance(v, list) else v for k, v in p.items()})
    return totals.tolist()


def evaluate_policy(env, policy: Callable[[torch.Tensor], np.ndarray], partner=None) -> dict:
    """One episode of a frozen `policy` on `env`: return and its parts under the env's reward (the
    learner's own: with per-house credit not the protocol's), `protocol_return` (the SPEC's shared
    reward summed, what the results' return columns hold), and the period's district NMBE/CVRMSE
    [%], mean exceedance [%] and mean discomfort [K.h per house]."""
    from coordbench.envs.reward import PROTOCOL_REWARD
    from coordbench.metrics import period_metrics

    s: dict = {}
    ret = run_episode(env, policy, partner=partner, stats=s)
    m = period_metrics(load=s["net_load_kwh"], temp_c=s["indoor_temp_c"], reference=env.reference_kwh,
                       baseline_load=env.baseline.traces["net_load_kwh"], rbc_load=None, band=env.house_bands,
                       dt_h=env.district.seconds_per_step / 3600, reward=PROTOCOL_REWARD)
    return {"return": ret, "tracking": s["tracking"], "comfort": s["comfort"], "protocol_return": m["return"],
            **{k: m[k] for k in ("nmbe", "cvrmse", "exceedance_pct", "discomfort_kh")}}


def episode_record(episode: int, ret: float, stats: dict, losses: dict, *, env, policy, partner=None,
                   eval_every: int = 0) -> dict:
    """One training episode's record: return and its tracking and comfort parts, the last update's
    losses, and every `eval_every` episodes the frozen (deterministic) policy's metrics on the
    training period (`jan_*`: one more episode, no learning, no random draws)."""
    rec = {"episode": episode, "return": ret, "return_tracking": stats["tracking"], "return_comfort": stats["comfort"],
           **losses}
    if eval_every > 0 and (episode + 1) % eval_every == 0:
        rec.update({f"jan_{k}": v for k, v in evaluate_policy(env, policy, partner).items()})
    return rec


class TrainingProgress:
    """A training's progress over its budget: a bar on a terminal, one log line per episode
    (steps done, return, the episode's rate in steps/s, time left at that rate), for the
    hours-long runs that have no terminal, and, when the runner asked for it
    (`coordbench.logs.training_log`), the learner's `history` written at every episode end as
    `training.csv` and through TorchRL's logger (csv, TensorBoard or Weights & Biases)."""

    def __init__(self, name: str, *, total: int, done: int = 0, history: list[dict] | None = None, index: int = 0):
        """`index`: which of the seeds trained together this is (its own record folder; the
        first one draws the bar)."""
        from tqdm import tqdm

        from coordbench.logs import training_log_target

        self.name, self.total, self.done = name, total, done
        self._mark = (done, time.monotonic())  # (steps, time) at the last episode end
        self.bar = tqdm(total=total, initial=done, desc=f"{name} train", unit="step", leave=False,
                        disable=None if index == 0 else True)
        self.history = history if history is not None else []
        self.folder, self.logger = None, None
        target = training_log_target()
        if target is not None:
            self.folder, backend = target
            if isinstance(self.folder, (list, tuple)):  # seeds trained together: one folder each
                self.folder = self.folder[index]
            self.folder.mkdir(parents=True, exist_ok=True)
            if backend:
                from torchrl.record.loggers import get_logger

                self.logger = get_logger(backend, logger_name=str(self.folder / "torchrl"), experiment_name=name)

    def step(self, n: int = 1) -> None:
        """`n` env steps done (one per district copy stepped)."""
        self.done += n
        self.bar.update(n)

    def episode(self, episode: int, ret: float, losses: dict) -> None:
        """After episode `episode` (0-based, counted over resumes) with return `ret`."""
        self.bar.set_postfix(ret=f"{ret:.1f}", **{k: f"{v:.3g}" for k, v in losses.items()})
        # The last episode's rate: a learner's first episodes (random warm-up, no updates) run faster.
        now = time.monotonic()
        rate = (self.done - self._mark[0]) / max(now - self._mark[1], 1e-9)  # steps/s
        self._mark = (self.done, now)
        left = max(self.total - self.done, 0) / rate if rate > 0 else 0.0
        log.info("%s training: episode %d, %d/%d steps (%.0f%%), return %.2f, %.1f steps/s, %dh%02dm left",
                 self.name, episode + 1, self.done, self.total, 100 * self.done / self.total, ret, rate,
                 left // 3600, left % 3600 // 60)
        if self.history and "jan_exceedance_pct" in self.history[-1]:
            rec = self.history[-1]
            log.info("%s frozen policy on the training period after episode %d: exceedance %.1f%%, %.1f K.h per "
                     "house, NMBE %.1f%%, CVRMSE %.1f%%, protocol return %.2f", self.name, episode + 1,
                     rec["jan_exceedance_pct"], rec["jan_discomfort_kh"], rec["jan_nmbe"], rec["jan_cvrmse"],
                     rec["jan_protocol_return"])
        self.write()

    def write(self, keys: tuple[str, ...] | None = None) -> None:
        """The history so far as training.csv, and its last record's scalars to the logger (only
        `keys` of them where given: a record rewritten after it was logged)."""
        if self.folder is None or not self.history:
            return
        import pandas as pd

        tmp = self.folder / "training.csv.tmp"
        pd.DataFrame(self.history).to_csv(tmp, index=False)
        tmp.replace(self.folder / "training.csv")  # a reader never sees half a file
        if self.logger is not None:
            for key, value in self.history[-1].items():
                if key != "episode" and isinstance(value, (int, float)) and (keys is None or key in keys):
                    self.logger.log_scalar(key, float(value), step=self.done)

    def close(self) -> None:
        self.bar.close()
