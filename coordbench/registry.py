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

A *preset* is data, not a class: a base controller under a name of its own with some of its
options set (`agents/presets.yaml`; a user's own file with `--presets FILE`, or
`COORDBENCH_PRESETS`, a list of such files separated by the path separator). It inherits its
base's flags; `--option` values override its options.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import importlib
import importlib.resources
import logging
import math
import os
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import yaml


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
    base: str | None = None  # a preset's base controller; None for a base controller
    preset_options: Mapping[str, Any] = field(default_factory=dict)  # a preset's options (overridable)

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
        overrides = {**copy.deepcopy(dict(self.preset_options)), **dict(overrides or {})}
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


def learns(config) -> bool:
    """Whether `config` is a learner's (its class registered with `learns`): a learner's objective is
    the env's reward, a fixed controller's is its own."""
    _load_builtin()
    return any(spec.learns for spec in _REGISTRY.values() if spec.config_cls is type(config))


ENTRY_POINT_GROUP = "coordbench.controllers"
_loaded_plugins: set[str] = set()


# The modules whose import registers the built-in controllers.
BUILTIN_MODULES = ("coordbench.agents.baseline", "coordbench.agents.constant", "coordbench.agents.hybrid",
                   "coordbench.agents.isac", "coordbench.agents.mappo", "coordbench.agents.midpoint",
                   "coordbench.agents.rbc", "coordbench.groups", "coordbench.mpc.controllers")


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


def register_preset(name: str, *, base: str, options: Mapping[str, Any] | None = None, description: str = "",
                    in_leaderboard: bool = False, source: str = "") -> ControllerSpec:
    """Register preset `name`: base controller `base` with `options` set, its flags inherited.
    The options are checked now (a one-line ValueError naming the preset and `source`)."""
    where = f" ({source})" if source else ""
    if base not in _REGISTRY:
        close = difflib.get_close_matches(base, _REGISTRY, n=3, cutoff=0.4)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise ValueError(f"preset {name!r}{where}: unknown base controller {base!r}{hint}")
    parent = _REGISTRY[base]
    if parent.base is not None:
        raise ValueError(f"preset {name!r}{where}: base {base!r} is itself a preset; name its base {parent.base!r}")
    options = copy.deepcopy(dict(options or {}))
    try:
        parent.make_config(options)
    except (ValueError, TypeError) as err:
        raise ValueError(f"preset {name!r}{where}: {err}") from None
    spec = dataclasses.replace(parent, name=name, base=base, preset_options=options, description=description,
                               in_leaderboard=in_leaderboard)
    if name in _REGISTRY and _REGISTRY[name] != spec:
        raise ValueError(f"preset {name!r}{where}: the name is already registered")
    _REGISTRY[name] = spec
    return spec


_PRESET_KEYS = {"base": str, "options": dict, "description": str, "in_leaderboard": bool}


def load_presets(path: str | Path) -> list[str]:
    """Register every preset of a YAML file (format: `agents/presets.yaml`); returns their names."""
    path = Path(path)
    try:
        table = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise ValueError(f"presets file {path}: cannot be read as YAML ({str(err).splitlines()[0][:200]})") from None
    if not isinstance(table, dict):
        raise ValueError(f"presets file {path}: expected a mapping of preset names, got {type(table).__name__}")
    for name, entry in table.items():
        if not isinstance(name, str) or not isinstance(entry, dict) or "base" not in entry:
            raise ValueError(f"presets file {path}: preset {str(name)[:80]!r} must be a mapping with a `base`")
        for k, v in entry.items():
            if k not in _PRESET_KEYS:
                raise ValueError(f"presets file {path}: preset {name!r} has unknown key {str(k)[:80]!r} "
                                 f"(keys: {', '.join(_PRESET_KEYS)})")
            if not isinstance(v, _PRESET_KEYS[k]):
                raise ValueError(f"presets file {path}: preset {name!r}: {k} must be a {_PRESET_KEYS[k].__name__}")
    return [register_preset(name, source=str(path), **entry).name for name, entry in table.items()]


PRESETS_ENV = "COORDBENCH_PRESETS"
_loaded_presets: set[str] = set()


def builtin_presets_file() -> Path:
    return Path(str(importlib.resources.files("coordbench.agents") / "presets.yaml"))


def _load_presets():
    """The built-in table, then each file named by $COORDBENCH_PRESETS (once each)."""
    files = [builtin_presets_file(), *(Path(p) for p in os.environ.get(PRESETS_ENV, "").split(os.pathsep) if p)]
    for path in files:
        if str(path) not in _loaded_presets:
            load_presets(path)
            _loaded_presets.add(str(path))


def controllers() -> dict[str, ControllerSpec]:
    _load_builtin()
    _load_plugins()
    _load_presets()
    return dict(_REGISTRY)


def presets() -> dict[str, ControllerSpec]:
    return {name: spec for name, spec in controllers().items() if spec.base is not None}


def get(name: str) -> ControllerSpec:
    known = controllers()
    if name not in known:
        close = difflib.get_close_matches(name, known, n=3, cutoff=0.4)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise KeyError(f"unknown controller {name!r}{hint} (registered: {', '.join(sorted(known))})")
    return known[name]
