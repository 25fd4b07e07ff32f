"""Run files (coordbench/run_file.py) and the probes' config files, which must not drift from
the run records they stand for."""

import json
from dataclasses import asdict, replace
from pathlib import Path

import pytest

from coordbench.run_file import load_run_config
from coordbench.runner import RunConfig

PROBES = Path(__file__).resolve().parents[1] / "benchmarks" / "study" / "vermont25_probes"
CONFIGS = sorted((PROBES / "configs").rglob("*.yaml"))


def _records(folder: Path) -> dict[Path, dict]:
    """The run records of a probe folder: its own config.json, or one per seed_N/ folder."""
    own = folder / "config.json"
    files = [own] if own.is_file() else sorted(folder.glob("seed_*/config.json"))
    return {f: json.loads(f.read_text())["run"] for f in files}


def test_there_are_probe_config_files():
    assert len(CONFIGS) >= 20


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: str(p.relative_to(PROBES / "configs")))
def test_probe_config_file_is_its_run_record(path):
    """configs/<probe>.yaml is the RunConfig its folder's config.json records under "run" (for a
    probe of several seeds: the file's seed, and every other seed differs in its seed only)."""
    cfg = load_run_config(path)
    folder = PROBES / path.relative_to(PROBES / "configs").with_suffix("")
    records = _records(folder)
    assert records, f"{path.name}: no run record in {folder}"
    assert cfg.seed in [r["seed"] for r in records.values()]
    for file, record in records.items():
        assert replace(cfg, seed=record["seed"]) == RunConfig(**record), file
        assert replace(cfg, seed=record["seed"]).record() == record, file  # no field the record lacks
    assert path.read_text().startswith("# Probe: "), "each file says what it probes in its first line"


def test_every_probe_run_record_has_a_config_file():
    covered = {f for path in CONFIGS for f in _records(PROBES / path.relative_to(PROBES / "configs").with_suffix(""))}
    runs = {f for f in PROBES.rglob("config.json") if "run" in json.loads(f.read_text())}
    assert runs and runs <= covered, sorted(str(f.relative_to(PROBES)) for f in runs - covered)


def test_a_run_file_holds_runconfig_fields_with_their_defaults(tmp_path):
    path = tmp_path / "probe.yaml"
    path.write_text("# a probe\ncontroller: mappo\noptions: {entropy_coeff: 0.01, building_options: {x: 0.25}}\n")
    assert load_run_config(path) == RunConfig(controller="mappo", options={"entropy_coeff": 0.01,
                                                                           "building_options": {"x": 0.25}})
    path.write_text(json.dumps(asdict(RunConfig(controller="isac", seed=2, budget="full"))))  # JSON is YAML too
    assert load_run_config(path) == RunConfig(controller="isac", seed=2, budget="full")


@pytest.mark.parametrize("text, match", [
    ("controller: mappo\nseeds: 3\n", r"probe\.yaml: unknown key 'seeds'; did you mean 'seed'\?"),
    ("controller: mappo\nhvac_action: power\n", r"probe\.yaml: unknown key 'hvac_action' \(known: controller, "),
    ("district: vermont3\n", r"probe\.yaml: no 'controller'"),
    ("controller: mappo\nseed: '1'\n", r"probe\.yaml: seed must be an integer, not '1'"),
    ("controller: mappo\nseed: true\n", r"probe\.yaml: seed must be an integer"),
    ("controller: mappo\noptions: [1, 2]\n", r"probe\.yaml: options must be a mapping"),
    ("controller: mappo\nreference: flat\n", r"probe\.yaml: reference is 'flat', not one of constant_mean"),
    ("- controller: mappo\n", r"probe\.yaml: a run file is a mapping of RunConfig fields .*not list"),
    ("", r"probe\.yaml: a run file is a mapping .*not NoneType"),
    ("controller: [mappo\n", r"probe\.yaml: not valid YAML \(line 2\)"),
])
def test_a_run_file_is_refused_in_one_line(tmp_path, text, match):
    path = tmp_path / "probe.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=match) as err:
        load_run_config(path)
    assert "\n" not in str(err.value)
