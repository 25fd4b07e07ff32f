"""Named training budgets. Fixed controllers ignore them; learners train for `train_episodes`
passes over the train period (each pass is the whole period, e.g. 720 h on vermont25)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, kw_only=True)
class Budget:
    name: str
    train_episodes: int
    description: str


BUDGETS = {
    b.name: b
    for b in (
        Budget(name="smoke", train_episodes=1, description="CI smoke: one training episode per learner"),
        Budget(name="quick", train_episodes=5, description="README quick start: minutes on 2 cores"),
        Budget(name="full", train_episodes=100, description="the study: hours per learner"),
    )
}


def get_budget(name: str) -> Budget:
    if name not in BUDGETS:
        raise ValueError(f"unknown budget {name!r} (known: {', '.join(BUDGETS)})")
    return BUDGETS[name]
