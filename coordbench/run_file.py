"""Run files: one run's config as YAML (or JSON), so that a probe is a file one command reruns
rather than a folder name that spells its options:

    coordbench run --config FILE.yaml --out DIR     (command-line arguments override the file)

A run file holds the fields of `coordbench.runner.RunConfig`, as a run's config.json records
them under "run"; `controller` is required, every other field has RunConfig's default:

    # what it probes, in a comment
    controller: mappo_local_reward
    district: vermont25
    seed: 0
    budget: full
    reference: constant_mean
    options: {noise_hold_h: 24, init_scale: 0.5, entropy_coeff: 0.01}
    backend: fast

The file is read with `yaml.safe_load`; an unknown key, a missing controller or a field of the
wrong type is refused in one line naming the file. Whether the controller and its options exist
is the runner's check (the registry's), as for `--controller` and `--option`.
"""

from __future__ import annotations

import dataclasses
import difflib
from pathlib import Path

from .runner import RunConfig

FIELDS = {f.name: f for f in dataclasses.fields(RunConfig)}
_TYPES = {"controller": str, "district": str, "seed": int, "budget": str, "reference": str, "options": dict,
          "backend": str}


def load_run_config(path: str | Path) -> RunConfig:
    """The RunConfig a run file (YAML or JSON) holds; ValueError, in one line, for a file that is
    no mapping, has an unknown key, lacks `controller` or has a field of the wrong type."""
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise ValueError(f"{path}: not valid YAML{where}: {getattr(err, 'problem', None) or err}".replace("\n", " ")) \
            from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a run file is a mapping of RunConfig fields ({', '.join(FIELDS)}), "
                         f"not {type(data).__name__}")
    for key in data:
        if key not in FIELDS:
            close = difflib.get_close_matches(str(key), FIELDS, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else f" (known: {', '.join(FIELDS)})"
            raise ValueError(f"{path}: unknown key {key!r}{hint}")
    if "controller" not in data:
        raise ValueError(f"{path}: no 'controller' (the one field a run file must name)")
    for key, value in data.items():
        want = _TYPES.get(key)
        if want is not None and (not isinstance(value, want) or (want is int and isinstance(value, bool))):
            kind = {str: "a string", int: "an integer", dict: "a mapping"}[want]
            raise ValueError(f"{path}: {key} must be {kind}, not {value!r}")
    return RunConfig(**data)
