"""The controller contract: what `config.build(env)` returns. `reset` and `act` are required;
every other hook is declared here with its default, so the runner and the groups call them
without asking whether they exist. A controller class that defines a method whose name is a
near miss of a hook (`diagnostic`, `steplog`, `fitt`) is refused at its first build
(`check_contract`), instead of having the misspelt hook skipped without a word.
"""

from __future__ import annotations

import difflib
from pathlib import Path
from typing import Any, Mapping

HOOKS = ("reset", "act", "fit", "save", "load", "diagnostics", "step_log", "input_normalizer")


class Controller:
    """Base class of every built controller (fixed, model-based or learned)."""

    resumable = False  # `fit` accepts `checkpoint=` and resumes from it (the learners)

    def reset(self, env) -> None:
        """Before an episode on `env` (its agents, its period)."""
        raise NotImplementedError

    def act(self, observations: Mapping[str, Any], infos: Mapping[str, Any] | None = None) -> dict:
        """The actions of the agents it drives, from this hour's observations."""
        raise NotImplementedError

    def fit(self, env, budget=None, seed: int = 0, **kwargs) -> None:
        """Training or identification on the train period (`env`); nothing for a fixed controller."""

    def save(self, folder: Path) -> None:
        """Write what `load` needs into `folder` (RUN/controller/); nothing to save by default."""

    def load(self, folder: Path) -> None:
        """Restore from `folder` what `save` wrote (for `coordbench evaluate`)."""

    def diagnostics(self, env, traces: dict) -> dict:
        """A period's summary for metrics.json (e.g. solver fallbacks); empty by default."""
        return {}

    def step_log(self) -> list[dict]:
        """One record per hour of the last episode (e.g. solver status), for RUN/controller_log.csv."""
        return []

    def input_normalizer(self):
        """(loc, scale, gain[, lo, hi]) arrays (buildings, features) with which the policy
        standardises each building agent's observation (gain 0: a feature it does not read; lo, hi:
        the range of the inputs its training fed it, NaN where unknown), or None: what the run's
        input-coverage check (coordbench/inputs.py) scores the test period on."""
        return None

    # -- which hooks a class fills in (the runner writes no empty folder or log for the others) --

    @classmethod
    def overrides(cls, hook: str) -> bool:
        return getattr(cls, hook) is not getattr(Controller, hook)


def check_contract(controller, name: str) -> None:
    """A one-line TypeError unless `controller` subclasses Controller, defines reset and act, and
    defines no method named like a misspelt hook."""
    cls = type(controller)
    if not isinstance(controller, Controller):
        raise TypeError(f"controller {name!r}: build() returned a {cls.__name__}, which does not subclass "
                        "coordbench.controller.Controller")
    missing = [h for h in ("reset", "act") if not cls.overrides(h)]
    if missing:
        raise TypeError(f"controller {name!r}: {cls.__name__} does not define {' or '.join(missing)}")
    for attr in dir(cls):
        if attr.startswith("_") or attr in HOOKS or hasattr(Controller, attr) or not callable(getattr(cls, attr)):
            continue
        near = difflib.get_close_matches(attr, HOOKS, n=1, cutoff=0.8)
        if near:
            raise TypeError(f"controller {name!r}: {cls.__name__}.{attr}() is not a hook of "
                            f"coordbench.controller.Controller; did you mean {near[0]}()?")
