"""Exploration noise held over several hours: a learner's standard-normal draw kept for `hold`
consecutive steps of an episode (1: a fresh draw every hour, the SPEC's protocol), for the whole
action or per action dimension.

Why: a house's thermal mass and its setpoint loop (envs/hvac.py: the loop's x moves 0.04 per K.h
of setpoint error) filter an hour's setpoint jitter out of its load, so hourly noise tells a
learner little about a setpoint held lower for a day, which is what the tracking term asks for
(benchmarks/study/vermont25_probes/NOTES.md, "What the hybrid would have to learn"). Noise held for a day moves the load by as much
as the same offset held on purpose. Off-policy (I-SAC) any behaviour is valid; on-policy (MAPPO)
each held action is still scored by the policy's own log-probability (as state-dependent
exploration, gSDE, holds its noise matrix with PPO).

Per dimension: a battery's power matters within the hour and a setpoint over many, so one hold
for both is wrong for one of them. `hold` may be a list of one hold per action dimension, in the
action's order `[hvac, battery]` (`ACTION_DIMS`; in the env's central mode a building agent acts
on hvac only, so one entry), e.g. `[24, 1]`: the hvac draw held a day, the battery's redrawn
every hour. Whenever any dimension is due, the whole vector is drawn (one call of the same draw)
and only the due dimensions take the fresh values, so `[h, h]` is `h` bit for bit, and the draws
a dimension of hold 1 sees are those of an int hold of 1. An int hold draws the whole vector once
every `hold` calls and nothing in between (tests/test_exploration.py holds it to that).
"""

from __future__ import annotations

from typing import Callable

import torch

from coordbench.text import shown

# A building agent's action dimensions, in the action's order (envs/spaces.py building_action_space);
# in the env's central mode a building agent has the first only.
ACTION_DIMS = ("hvac", "battery")


def dim_names(n_dims: int) -> tuple[str, ...]:
    """The names of a building agent's `n_dims` action dimensions (`ACTION_DIMS`, then `dim<i>`)."""
    return tuple(ACTION_DIMS[i] if i < len(ACTION_DIMS) else f"dim{i}" for i in range(n_dims))


def _hours(h) -> bool:
    return isinstance(h, int) and not isinstance(h, bool) and h >= 1


def _entries(n: int) -> str:
    return f"{n} entry" if n == 1 else f"{n} entries"


def check_hold(hold, n_dims: int | None = None) -> None:
    """A one-line error unless `hold` is a positive whole number of hours, or a list of them, one
    per action dimension (`n_dims` of them when given; otherwise 1 to len(ACTION_DIMS))."""
    if isinstance(hold, (list, tuple)):
        if not hold or not all(_hours(h) for h in hold):
            raise ValueError("noise_hold_h must be a positive integer (hours) or a list of them, one per action "
                             f"dimension {list(ACTION_DIMS)}, got {shown(hold)}")
        want = (n_dims,) if n_dims is not None else range(1, len(ACTION_DIMS) + 1)
        if len(hold) not in want:
            names = list(dim_names(n_dims)) if n_dims is not None else list(ACTION_DIMS)
            raise ValueError(f"noise_hold_h {shown(list(hold))} has {_entries(len(hold))}; give one per action "
                             f"dimension of a building agent here, {names}" + (
                                 " (in the central mode the batteries are the central agent's)"
                                 if n_dims == 1 else ""))
    elif not _hours(hold):
        raise ValueError(f"noise_hold_h must be a positive integer (hours) or a list of them, one per action "
                         f"dimension {list(ACTION_DIMS)}, got {shown(hold)}")


def uniform_hold(hold) -> int | None:
    """The one hold of every dimension (an int, or a list of equal entries), else None."""
    if isinstance(hold, (list, tuple)):
        return hold[0] if len(set(hold)) == 1 else None
    return hold


class HeldNoise:
    """`draw(*args)` every `hold` calls, the last draw in between; one per episode (a fresh
    episode starts with a fresh draw, so a resumed training draws what an uninterrupted one does).
    With a list `hold` (one per action dimension, the draw's last axis), a fresh draw whenever any
    dimension is due, of which only the due dimensions are taken."""

    def __init__(self, hold, draw: Callable[..., torch.Tensor]):
        check_hold(hold)
        self.hold, self.draw, self.calls, self.value = hold, draw, 0, None
        if uniform_hold(hold) is not None:  # one hold for every dimension: the int's draws
            self.hold = uniform_hold(hold)
        self.per_dim = isinstance(self.hold, (list, tuple))

    def __call__(self, *args) -> torch.Tensor:
        if not self.per_dim:
            if self.calls % self.hold == 0:
                self.value = self.draw(*args)
        else:
            due = [self.calls % h == 0 for h in self.hold]
            if any(due):
                fresh = self.draw(*args)
                if fresh.shape[-1] != len(self.hold):
                    raise ValueError(f"noise_hold_h {shown(list(self.hold))} has {len(self.hold)} entries for "
                                     f"an action of {fresh.shape[-1]} dimensions")
                if self.value is None:
                    self.value = fresh
                else:
                    self.value = torch.where(torch.tensor(due), fresh, self.value)
        self.calls += 1
        return self.value
