"""One registry for every controller, fixed or learned.

A controller is a keyword-only config dataclass (holding its real defaults) with a
`build(env) -> Controller` method, registered under a name with its capability flags:

    @register("rbc", learns=False, drives=("building", "central"))
    @dataclass(frozen=True, kw_only=True)
    class RBCConfig:
        gain: float = 0.7
        def build(self, env): ...

Outside packages register in one file: decorate the config there and name that module under the
entry-point group `coordbench.controllers` in the package's pyproject
(`[project.entry-points."coordbench.controllers"] myalgo = "my_package.my_algo"`).

A built controller subclasses `coordbench.controller.Controller` (`reset(env)` and
`act(observations, infos) -> actions` over the env's agents, and the optional hooks with their
defaults); `ControllerSpec.build` checks it. `passive` controllers (the baseline) are not
stepped at all: their traces are the cached uncontrolled run.
"""

from __future__ import annotations

import dataclasses
import difflib
import importlib
import logging
import math
import typing
from dataclasses import dataclass
from typing import Any, Mapping


@dataclass(frozen=True, kw_only=True)
class ControllerSpec:
    name: str
    config_cls: type
    learns: bool = False  # trained on the train period before the frozen test
    on_policy: bool | None = None  # for learners
    needs_state: bool = False  # uses the district state()/aggregate load
    drives: tuple[str, ...] = ("building",)  # agent groups it can act for
    central_agent: bool = False  # runs in the env's central mode (an agent `central` owns the batteries)
    passive: bool = False  # not stepped: the uncontrolled baseline
    in_leaderboard: bool = True  # run by a leaderboard that names no controllers
    seeds_together: bool = False  # can train several seeds in one process (config.build_seeds, fit_seeds, seed_view)
    description: str = ""

    def flags(self) -> dict:
        return {"learns": self.learns, "on_policy": self.on_policy, "needs_state": self.needs_state,
                "drives": list(self.drives), "central_agent": self.central_agent, "passive": self.passive,
                "seeds_together": self.seeds_together}

    def build(self, config, env):
        """`config.build(env)`, checked against the controller contract (a one-line TypeError)."""
        from .controller import check_contract

        controller = config.build(env)
        check_contract(controller, self.name)
        return controller

    def make_config(self, overrides: Mapping[str, Any] | None = None):
        overrides = dict(overrides or {})
        names = {f.name for f in dataclasses.fields(self.config_cls)}
        unknown = set(overrides) - names
        if unknown:
            raise ValueError(f"controller {self.name!r} has no option(s) {sorted(unknown)} (options: {sorted(names)})")
        try:
            hints = typing.get_type_hints(self.config_cls)
        except Exception:  # noqa: BLE001 - a plugin's unresolvable annotations: its constructor still checks
            hints = {}
        for key, value in overrides.items():
            _check_option(self.name, key, value, hints.get(key))
        try:
            return self.config_cls(**overrides)
        except TypeError as err:  # e.g. an unknown key inside a nested option such as MPC weights
            raise ValueError(f"controller {self.name!r}: bad option value ({err})") from None


def _check_option(controller: str, key: str, value, hint) -> None:
    """A one-line error for an option value of the wrong kind (e.g. gain="high"), before any
    simulation; nested dataclass options (dicts) are checked by their own constructors."""
    origin = typing.get_origin(hint) or hint
    ok = {float: lambda v: isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v),
          int: lambda v: isinstance(v, int) and not isinstance(v, bool),
          bool: lambda v: isinstance(v, bool), str: lambda v: isinstance(v, str),
          tuple: lambda v: isinstance(v, (list, tuple)), dict: lambda v: isinstance(v, dict)}.get(origin)
    if ok is None and dataclasses.is_dataclass(origin):
        ok = lambda v: isinstance(v, (dict, origin))  # noqa: E731
    if ok is not None and not ok(value):
        name = getattr(origin, "__name__", str(origin))
        raise ValueError(f"controller {controller!r}: option {key}={value!r} is not a valid {name}")


_REGISTRY: dict[str, ControllerSpec] = {}


def register(name: str, **flags):
    """Class decorator: register a config dataclass as controller `name`."""

    def deco(cls):
        if not dataclasses.is_dataclass(cls) or not hasattr(cls, "build"):
            raise TypeError(f"{cls.__name__} must be a dataclass with a build(env) method")
        if name in _REGISTRY and _REGISTRY[name].config_cls is not cls:
            raise ValueError(f"controller {name!r} is already registered by {_REGISTRY[name].config_cls.__qualname__}")
        doc = (cls.__doc__ or "").strip().splitlines()
        _REGISTRY[name] = ControllerSpec(name=name, config_cls=cls, description=doc[0] if doc else "", **flags)
        return cls

    return deco


ENTRY_POINT_GROUP = "coordbench.controllers"
_loaded_plugins: set[str] = set()


# The modules whose import registers the built-in controllers.
BUILTIN_MODULES = ("coordbench.agents.baseline", "coordbench.agents.hybrid", "coordbench.agents.isac",
                   "coordbench.agents.mappo", "coordbench.agents.midpoint", "coordbench.agents.rbc",
                   "coordbench.groups", "coordbench.mpc.controllers")


def _load_builtin():
    for name in BUILTIN_MODULES:
        importlib.import_module(name)


def _load_plugins():
    """Import every module named by an entry point in group `coordbench.controllers`; importing it
    registers its controllers. A plugin that fails to import is skipped with a logged warning,
    so one broken package cannot hide the others."""
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.value in _loaded_plugins:
            continue
        _loaded_plugins.add(ep.value)
        try:
            ep.load()
        except Exception as err:  # noqa: BLE001 - any import failure of a third-party plugin
            logging.getLogger(__name__).warning("coordbench plugin %s (%s) failed to load: %s", ep.name, ep.value, err)


def controllers() -> dict[str, ControllerSpec]:
    _load_builtin()
    _load_plugins()
    return dict(_REGISTRY)


def get(name: str) -> ControllerSpec:
    known = controllers()
    if name not in known:
        close = difflib.get_close_matches(name, known, n=3, cutoff=0.4)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise KeyError(f"unknown controller {name!r}{hint} (registered: {', '.join(sorted(known))})")
    return known[name]
