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
wrong type or value (a reference or backend coordbench lacks) is refused in one line naming the
file, by the same check as a run folder's record (`runner.run_config_from_record`). Whether the
controller and its options exist is the registry's check, as for `--controller` and `--option`.
"""

from __future__ import annotations

import dataclasses
import difflib
from pathlib import Path

from .runner import RunConfig, run_config_from_record
from .text import shown

FIELDS = {f.name: f for f in dataclasses.fields(RunConfig)}


def load_run_config(path: str | Path) -> RunConfig:
    """The RunConfig a run file (YAML or JSON) holds; ValueError, in one line, for a file that is
    no mapping, has an unknown key, lacks `controller` or has a field of the wrong type or value."""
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
            raise ValueError(f"{path}: unknown key {shown(key)}{hint}")
    if "controller" not in data:
        raise ValueError(f"{path}: no 'controller' (the one field a run file must name)")
    return run_config_from_record(data, path, prefix="")  # types and values, as a run folder's record
