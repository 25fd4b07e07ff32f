"""Variants are data: presets (a base controller + options) from agents/presets.yaml or a user's file."""

import dataclasses
import textwrap

import pandas as pd
import pytest
import yaml

from coordbench import registry
from coordbench.cli import main


@pytest.fixture()
def own_registry(monkeypatch):
    """A copy of the registry, so presets registered by a test leave no trace in other tests."""
    monkeypatch.setenv(registry.PRESETS_ENV, "")  # restored after the test, whatever the CLI set it to
    registry.controllers()
    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
    monkeypatch.setattr(registry, "_loaded_presets", set(registry._loaded_presets))


def test_every_builtin_preset_is_its_base_with_its_options():
    table = yaml.safe_load(registry.builtin_presets_file().read_text())
    specs = registry.controllers()
    assert set(table) == set(registry.presets()) and len(table) == 24
    for name, entry in table.items():
        spec, base = specs[name], specs[entry["base"]]
        assert spec.base == entry["base"] and base.base is None
        assert spec.config_cls is base.config_cls and spec.flags() == base.flags()
        assert spec.in_leaderboard is entry.get("in_leaderboard", False) and spec.description == entry["description"]
        assert spec.make_config() == base.make_config(entry["options"])
        # --option overrides a preset's option, as it would the base's default
        key, value = next(iter(entry["options"].items()))
        other = {"building_options": {}} if key == "building_options" else {key: base.make_config().__dict__[key]}
        assert spec.make_config(other) == base.make_config({**entry["options"], **other})


def test_no_config_class_exists_only_to_set_options():
    """A registered config class that subclasses another registered one must differ from it in its
    capability flags (what a preset cannot change); otherwise it belongs in the presets table."""
    bases = {n: s for n, s in registry.controllers().items() if s.base is None}
    for name, spec in bases.items():
        for other_name, other in bases.items():
            if other is not spec and issubclass(spec.config_cls, other.config_cls):
                assert spec.flags() != other.flags() or spec.in_leaderboard != other.in_leaderboard, (name, other_name)


def _write(tmp_path, text: str):
    path = tmp_path / "presets.yaml"
    path.write_text(textwrap.dedent(text))
    return path


def test_user_presets_file_registers_and_checks(tmp_path, own_registry):
    path = _write(tmp_path, """
        rbc_low_gain:
          base: rbc
          options: {gain: 0.5}
          description: RBC with a lower feed-forward gain.
        """)
    assert registry.load_presets(path) == ["rbc_low_gain"]
    assert registry.get("rbc_low_gain").make_config().gain == 0.5
    assert registry.get("rbc_low_gain").make_config({"gain": 0.6}).gain == 0.6
    for text, message in [
        ("x:\n  base: rbcc\n", "preset 'x' .*unknown base controller 'rbcc'; did you mean rbc"),
        ("x:\n  base: isac_day_noise\n", "base 'isac_day_noise' is itself a preset; name its base 'isac'"),
        ("x:\n  base: rbc\n  options: {gain: high}\n", "preset 'x' .*option gain='high' is not a valid float"),
        ("x:\n  base: rbc\n  options: {gian: 0.5}\n", r"preset 'x' .*has no option\(s\) \['gian'\]"),
        ("x:\n  base: rbc\n  colour: red\n", "preset 'x' has unknown key 'colour'"),
        ("x:\n  base: rbc\n  in_leaderboard: yes please\n", "in_leaderboard must be a bool"),
        ("- rbc\n", "expected a mapping of preset names, got list"),
        ("x: [1, 2\n", "cannot be read as YAML"),
        ("isac:\n  base: rbc\n", "preset 'isac' .*the name is already registered"),
    ]:
        path.write_text(text)
        with pytest.raises(ValueError, match=message) as err:
            registry.load_presets(path)
        assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_cli_lists_base_controllers_and_presets_apart(tmp_path, own_registry, capsys):
    path = _write(tmp_path, "rbc_low_gain:\n  base: rbc\n  options: {gain: 0.5}\n  description: lower gain\n")
    assert main(["controllers", "--presets", str(path)]) == 0
    out = capsys.readouterr().out.splitlines()
    split = next(i for i, line in enumerate(out) if line.startswith("presets"))
    base = {line.split()[0] for line in out[1:split]}
    presets = {line.split()[0] for line in out[split + 1:]}
    assert base == {n for n, s in registry.controllers().items() if s.base is None} and "isac" in base
    assert presets == set(registry.presets()) and {"rbc_low_gain", "isac_day_noise"} <= presets
    assert not base & presets
    assert main(["controllers", "--presets", str(tmp_path / "missing.yaml")]) == 2
    assert "--presets" in capsys.readouterr().err


def test_user_preset_runs_in_pool_workers_as_its_options_do(tmp_path, own_registry, data_dir):
    """A preset from --presets reaches the leaderboard's pool workers, and its run is the base's
    run with the same options, trace for trace."""
    path = _write(tmp_path, "rbc_low_gain:\n  base: rbc\n  options: {gain: 0.5}\n"
                            "rbc_high_gain:\n  base: rbc\n  options: {gain: 0.9}\n")
    out = tmp_path / "lb"  # two runs on two workers: a pool, not this process
    assert main(["leaderboard", "--district", "vermont3", "--controllers", "rbc_low_gain,rbc_high_gain",
                 "--presets", str(path), "--executor", "process", "--workers", "2", "--no-figures", "--out", str(out),
                 "--data-dir", str(data_dir)]) == 0
    by_option = tmp_path / "by_option"
    assert main(["run", "--controller", "rbc", "--option", "gain=0.5", "--district", "vermont3",
                 "--out", str(by_option), "--data-dir", str(data_dir)]) == 0
    preset = pd.read_csv(out / "runs" / "rbc_low_gain" / "seed_0" / "traces.csv")
    plain = pd.read_csv(by_option / "traces.csv")
    pd.testing.assert_frame_equal(preset, plain)
    default = tmp_path / "default"
    assert main(["run", "--controller", "rbc", "--district", "vermont3", "--out", str(default),
                 "--data-dir", str(data_dir)]) == 0
    assert not preset.equals(pd.read_csv(default / "traces.csv"))  # the option changed the run


def test_preset_record_keeps_its_resolved_options(tmp_path, data_dir):
    """A preset's run folder records its resolved config, so the run is reproducible from its base."""
    import json

    out = tmp_path / "mhc"
    assert main(["run", "--controller", "midpoint_heating_curve", "--district", "vermont3", "--out", str(out),
                 "--data-dir", str(data_dir)]) == 0
    record = json.loads((out / "config.json").read_text())
    assert record["controller_config"]["hvac_action"] == "heating_curve"
    assert dataclasses.asdict(registry.get("midpoint").make_config(record["controller_config"])) == \
        record["controller_config"]
