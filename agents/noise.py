"""Exploration noise held over several hours: a learner's standard-normal draw kept for `hold`
consecutive steps of an episode (1: a fresh draw every hour, the SPEC's protocol).

Why: a house's thermal mass and its setpoint loop (envs/hvac.py: the loop's x moves 0.04 per K.h
of setpoint error) filter an hour's setpoint jitter out of its load, so hourly noise tells a
learner little about a setpoint held lower for a day, which is what the tracking term asks for
(benchmarks/study/vermont25_probes/NOTES.md, "What the hybrid would have to learn"). Noise held for a day moves the load by as much
as the same offset held on purpose. Off-policy (I-SAC) any behaviour is valid; on-policy (MAPPO)
each held action is still scored by the policy's own log-probability (as state-dependent
exploration, gSDE, holds its noise matrix with PPO).
"""

from __future__ import annotations

from typing import Callable

import torch


def check_hold(hold) -> None:
    """A one-line error unless `hold` is a positive whole number of hours."""
    if not isinstance(hold, int) or isinstance(hold, bool) or hold < 1:
        raise ValueError(f"noise_hold_h must be a positive integer (hours), got {hold!r}")


class HeldNoise:
    """`draw(*args)` every `hold` calls, the last draw in between; one per episode (a fresh
    episode starts with a fresh draw, so a resumed training draws what an uninterrupted one does)."""

    def __init__(self, hold: int, draw: Callable[..., torch.Tensor]):
        check_hold(hold)
        self.hold, self.draw, self.calls, self.value = hold, draw, 0, None

    def __call__(self, *args) -> torch.Tensor:
        if self.calls % self.hold == 0:
            self.value = self.draw(*args)
        self.calls += 1
        return self.value
