"""Named training budgets, in environment steps (hours) of the train period. Fixed controllers
ignore them; a learner trains whole episodes (passes over the train period: 720 h on vermont25,
48 h on vermont3) until it has taken at least `train_steps` steps."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, kw_only=True)
class Budget:
    name: str
    train_steps: int
    description: str


BUDGETS = {
    b.name: b
    for b in (
        Budget(name="smoke", train_steps=960, description="CI smoke: 20 vermont3 episodes (2 of vermont25)"),
        Budget(name="quick", train_steps=2_160, description="the quick start's budget: 3 vermont25 episodes per learner"),
        Budget(name="full", train_steps=72_000, description="the study: 100 vermont25 episodes per learner"),
    )
}


def get_budget(name: str) -> Budget:
    if name not in BUDGETS:
        raise ValueError(f"unknown budget {name!r} (known: {', '.join(BUDGETS)})")
    return BUDGETS[name]
