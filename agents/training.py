"""The one training loop: every learner (I-SAC, MAPPO, a plugin) trains through `train`, which owns
what learners share (resuming from a checkpoint, whole episodes until the budget, progress lines,
the per-episode history with the frozen policy's periodic scores, checkpoint saving) and leaves
each learner only its own rule: how it acts while training and what it does with a transition.

A learner subclasses `Learner` and fills in its hooks:

    class MyLearner(Learner):
        name = "mine"
        def begin(self, envs, seeds, total_steps): ...   # fresh networks, buffers (seed-determined)
        def behaviour(self, episode): ...                 # (S, A, O) -> (S, A, U) exploration actions
        def observe(self, transition, episode): ...       # per step; returns per-seed losses after an update
        def seed_actions(self, i, obs): ...               # seed i's frozen (deterministic) actions
        def training_state(self) / load_training_state(state)   # what a checkpoint must hold

`envs` holds one district copy per seed trained together (one env for a learner of one seed). On
the fast backend, without partner controllers, `train` steps them (and a learner's `copies` of
each) as one vector env (envs/vector.py).
"""

from __future__ import annotations

import logging
from typing import Callable

import numpy as np
import torch

from coordbench.checkpoints import rng_state, set_rng_state
from coordbench.controller import Controller
from coordbench.envs.vector import copies_of

from .rollout import Transition, TrainingProgress, episode_record, run_episodes

log = logging.getLogger(__name__)


class Learner(Controller):
    """The hooks the shared loop calls; defaults are what a learner without that need wants."""

    resumable = True  # the loop saves and resumes checkpoints

    name = "learner"  # in progress lines
    n_seeds = 1
    # District copies each seed collects from in one episode pass (envs/vector.py): transitions
    # then have a leading dimension of n_seeds * copies (seed-major), and a pass counts `copies`
    # episodes and `copies` env steps per hour against the budget. MAPPO's `copies` option.
    copies = 1
    eval_every = 10  # episodes between frozen-policy scores on the training period (0: never)
    # Keep, for each seed, the scored policy with the best protocol return on the training period
    # (`jan_protocol_return`) instead of the last one: selection on the training period only.
    keep_best = False

    def __init__(self):
        self.histories: list[list[dict]] = [[] for _ in range(self.n_seeds)]

    @property
    def history(self) -> list[dict]:
        """Seed 0's per-episode record (the history of a learner of one seed)."""
        return self.histories[0]

    @history.setter
    def history(self, value: list[dict]) -> None:
        self.histories[0] = value

    # -- hooks -------------------------------------------------------------------------------------

    def begin(self, envs: list, seeds: list[int], total_steps: int) -> None:
        """Start a fresh training (also before a resume, which then loads the saved state)."""

    def prepare(self, envs: list, partners: list) -> None:
        """Work before the first counted episode of a fresh training (not run on a resume)."""

    def behaviour(self, episode: int) -> Callable[[torch.Tensor], np.ndarray]:
        raise NotImplementedError

    def observe(self, transition: Transition, episode: int) -> list[dict] | None:
        """One step of every seed (tensors with a leading seed dimension); per-seed losses if it updated."""
        return None

    def end_episode(self, episode: int, done_steps: int, total_steps: int) -> list[dict] | None:
        """After each episode; per-seed losses if it updated."""
        return None

    def seed_actions(self, i: int, obs: torch.Tensor) -> np.ndarray:
        raise NotImplementedError

    def reset_options(self, episode: int) -> list[dict] | None:
        """Each district copy's reset options for the training pass that starts at `episode`
        (seed-major, as transitions), or None: the period as it is."""
        return None

    def seed_snapshot(self, i: int) -> dict:
        """Seed i's frozen policy (networks and normalisers), as `load_seed_snapshot` restores it;
        for `keep_best`. One seed: `module_states` (FrozenPolicy's)."""
        if self.n_seeds != 1:
            raise NotImplementedError(f"{self.name}: keep_best with seeds trained together needs seed_snapshot")
        return cloned(self.module_states())

    def load_seed_snapshot(self, i: int, snapshot: dict) -> None:
        self.load_module_states(snapshot)

    def training_state(self) -> dict:
        return {}

    def load_training_state(self, state: dict) -> None:
        pass

    # -- the loop ------------------------------------------------------------------------------------

    def fit(self, env, budget, seed: int = 0, partner=None, checkpoint=None) -> None:
        """Train on env (the train period) for `budget.train_steps` env steps, whole episodes.
        `checkpoint` (coordbench.checkpoints.TrainingCheckpoint): resume from it, save to it."""
        train(self, [env], budget, [seed], partners=[partner], checkpoint=checkpoint)

    def fit_seeds(self, envs: list, budget, seeds: list[int], partners: list | None = None, checkpoint=None) -> None:
        """Train seed i on envs[i], every seed at once (learners whose config has `build_seeds`)."""
        train(self, envs, budget, seeds, partners=partners, checkpoint=checkpoint)


def randomised_load_options(seeds: list[int], episode: int, copies: int, n_buildings: int,
                            spread: float) -> list[dict] | None:
    """Training-only randomisation of each house's design load (load-curve actions): for copy j
    of seed s, episode `episode + j` scales house k's `Q_d` by a factor log-uniform in
    [1/spread, spread], drawn from (s, episode + j, k) alone, so a resumed training draws the same
    and no other random stream moves. `spread` 1: off. Why: the load curve's x = 0.5 keeps every
    house near the band's middle on the train period, so a policy can learn a constant and never
    read the indoor temperature; with the load varied, only feedback keeps a house in band."""
    if spread == 1.0:
        return None
    out = []
    for s in seeds:
        for j in range(copies):
            rng = np.random.default_rng([s, episode + j, 0x10AD])
            out.append({"design_load_factor": np.exp(rng.uniform(-np.log(spread), np.log(spread), n_buildings))})
    return out


def randomised_reference_options(seeds: list[int], episode: int, copies: int, steps: int,
                                 spread: float) -> list[dict] | None:
    """Training-only randomisation of the reference: for copy j of seed s, episode `episode + j`
    multiplies r_k by a factor log-uniform in [1/spread, spread], one per day from the period's
    first hour, drawn from (s, episode + j) alone, so a resumed training draws the same and no
    other random stream moves. `spread` 1: off. Why: under the SPEC's constant reference r_k is
    one number all training long (gain 0 in the normaliser, so never read), and a policy that
    learns when to give up comfort for tracking learns it for January's r_k only: February's
    is 30 % lower on vermont25 and the policy cannot know (benchmarks/study/vermont25_probes/NOTES.md, "What the hybrid would have
    to learn"). With r_k varied by day, the trade is learned as a function of it."""
    if spread == 1.0:
        return None
    days = -(-steps // 24)
    out = []
    for s in seeds:
        for j in range(copies):
            rng = np.random.default_rng([s, episode + j, 0x4EF5])
            daily = np.exp(rng.uniform(-np.log(spread), np.log(spread), days))
            out.append({"reference_scale": np.repeat(daily, 24)[:steps]})
    return out


def check_spread(owner: str, name: str, spread) -> None:
    """A config's randomisation spread `name` (`load_spread`, `reference_spread`): a number in
    [1, 10) (1: off)."""
    if not (isinstance(spread, (int, float)) and 1.0 <= spread < 10.0):
        raise ValueError(f"{owner}: {name} must be a number in [1, 10), got {spread!r}")


def merged_options(*per_copy: list[dict] | None) -> list[dict] | None:
    """Each copy's reset options from several randomisations (each a list per copy, or None)."""
    lists = [opts for opts in per_copy if opts is not None]
    if not lists:
        return None
    return [{k: v for d in ds for k, v in d.items()} for ds in zip(*lists)]


def check_keep_best(owner: str, keep_best, eval_every: int) -> None:
    """`keep_best` chooses among the scored policies: it needs a boolean and scores (eval_every > 0)."""
    if not isinstance(keep_best, bool):
        raise ValueError(f"{owner}: keep_best must be true or false, got {keep_best!r}")
    if keep_best and eval_every == 0:
        raise ValueError(f"{owner}: keep_best chooses among the policies scored every eval_every episodes; "
                         "eval_every 0 scores none")


def cloned(x):
    """A deep copy of nested dicts and lists of tensors (a state dict the training goes on changing).
    Not copy.deepcopy: that copies a view's whole base storage, and a seed's slice of the stacked
    parameters (`ISAC.seed_states`) is a view of every seed's."""
    if isinstance(x, torch.Tensor):
        return x.detach().clone()
    if isinstance(x, dict):
        return {k: cloned(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return type(x)(cloned(v) for v in x)
    return x


def train(learner: Learner, envs: list, budget, seeds: list[int], partners: list | None = None,
          checkpoint=None) -> None:
    """Train `learner` for `budget.train_steps` steps of whole episodes on each district copy.
    With `learner.keep_best`, each seed ends with its scored policy of the best protocol return on
    the training period; its last record then says which (`kept_episode`, `kept_jan_protocol_return`)."""
    if len(envs) != learner.n_seeds or len(seeds) != learner.n_seeds:
        raise ValueError(f"a learner of {learner.n_seeds} seed(s) got {len(envs)} envs and {len(seeds)} seeds")
    partners = partners or [None] * len(envs)
    steps = max(budget.train_steps, envs[0].window.steps)
    learner.begin(envs, seeds, steps)
    done_steps, episode, last = 0, 0, [{} for _ in seeds]
    best: list[tuple[float, int, dict] | None] = [None] * len(seeds)  # keep_best: (return, episode, snapshot)
    saved = checkpoint.load() if checkpoint is not None else None
    if saved is not None:
        learner.load_training_state(saved["learner"])
        learner.histories = saved["histories"]
        done_steps, episode, last = saved["done_steps"], saved["episode"], saved["last"]
        best = saved.get("best", best)
        set_rng_state(saved["rng"])
    else:
        learner.histories = [[] for _ in seeds]
        learner.prepare(envs, partners)
    label = (lambda i: learner.name) if len(seeds) == 1 else (lambda i: f"{learner.name} seed {seeds[i]}")
    progress = [TrainingProgress(label(i), total=steps, done=done_steps, history=learner.histories[i], index=i)
                for i in range(len(seeds))]

    # On the fast backend, without partner controllers, every district copy (one per seed, times
    # the learner's `copies`) in one vector step (envs/vector.py; one copy: bit for bit the single
    # env, without its per-agent dicts); otherwise the single envs, stepped in turn.
    c = learner.copies
    collect = (copies_of(envs, c) if all(p is None for p in partners) else None) or envs
    if c > 1 and collect is envs:
        raise ValueError(f"{learner.name}: copies = {c} needs the fast backend and no partner controller")

    def on_step(tr: Transition) -> None:
        nonlocal done_steps, last
        done_steps += c
        for p in progress:
            p.step(c)
        out = learner.observe(tr, episode)
        if out is not None:
            last = out

    while done_steps < steps:
        stats = [{} for _ in range(len(seeds) * c)]
        rets = run_episodes(collect, learner.behaviour(episode), partners=partners, on_step=on_step, stats=stats,
                            options=learner.reset_options(episode))
        out = learner.end_episode(episode, done_steps, steps)
        if out is not None:
            last = out
        for i in range(len(seeds)):
            for j in range(c):  # one record per episode: seed i's copies are i * c ... i * c + c - 1
                learner.histories[i].append(episode_record(
                    episode + j, rets[i * c + j], stats[i * c + j], last[i], env=envs[i],
                    policy=lambda ob, i=i: learner.seed_actions(i, ob), partner=partners[i],
                    eval_every=learner.eval_every))
                progress[i].episode(episode + j, rets[i * c + j], last[i])
                scored = learner.histories[i][-1].get("jan_protocol_return")
                if learner.keep_best and scored is not None and (best[i] is None or scored > best[i][0]):
                    best[i] = (scored, episode + j, learner.seed_snapshot(i))
        episode += c
        if checkpoint is not None and done_steps < steps and checkpoint.due():
            checkpoint.save({"learner": learner.training_state(), "histories": learner.histories,
                             "done_steps": done_steps, "episode": episode, "last": last, "rng": rng_state(),
                             "best": best})
    for i, kept in enumerate(best):
        if kept is not None:
            learner.load_seed_snapshot(i, kept[2])
            learner.histories[i][-1].update(kept_episode=kept[1], kept_jan_protocol_return=kept[0])
            progress[i].write(keys=("kept_episode", "kept_jan_protocol_return"))  # the rest was logged
            log.info("%s: kept the policy scored after episode %d (protocol return %.2f on the training period)",
                     label(i), kept[1] + 1, kept[0])
    for p in progress:
        p.close()
