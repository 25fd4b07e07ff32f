"""Bad input gets the documented one-line error, never a silently corrupted result."""

import dataclasses

import numpy as np
import pytest

from coordbench.cli import main
from coordbench.envs import ActionError, DatasetError, DistrictConfigError, load_district, parallel_env


def _district_file(tmp_path, text):
    path = tmp_path / "d.yaml"
    path.write_text(text)
    return path


def test_unknown_building_id(data_dir):
    d = load_district("vermont3")
    bad = dataclasses.replace(d, buildings=d.buildings[:2] + (dataclasses.replace(d.buildings[2], id="999999"),))
    with pytest.raises(DatasetError, match=r"unknown building id '999999'"):
        parallel_env(district=bad)


def test_missing_dataset_folder(tmp_path):
    with pytest.raises(DatasetError, match=r"not found: no .*schema.json; set COORDBENCH_DATA_DIR"):
        parallel_env(district="vermont3", data_dir=tmp_path)


def test_incomplete_dataset_names_the_missing_file(tmp_path, data_dir):
    import shutil
    from pathlib import Path

    src = Path(data_dir) / "vt_chittenden_county_neighborhood"
    dst = tmp_path / "vt_chittenden_county_neighborhood"
    dst.mkdir()
    shutil.copy(src / "schema.json", dst / "schema.json")
    with pytest.raises(DatasetError, match=r"incomplete: missing .*112208\.csv"):
        parallel_env(district="vermont3", data_dir=tmp_path)


@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_non_finite_action_names_the_agent(env3, value):
    env3.reset()
    actions = {a: np.array([0.5, 0.0], np.float32) for a in env3.agents}
    actions["building_1"] = np.array([value, 0.0], np.float32)
    with pytest.raises(ActionError, match="building_1"):
        env3.step(actions)


def test_out_of_range_actions_are_clipped_and_counted(env3):
    env3.reset()
    actions = {a: np.array([0.5, 0.0], np.float32) for a in env3.agents}
    actions["building_0"] = np.array([1.7, -3.0], np.float32)
    _, _, _, _, infos = env3.step(actions)
    assert infos["building_0"]["clipped_actions"] == 2
    assert infos["building_1"]["clipped_actions"] == 0
    # applied as hvac = 1.0: the heat pump draws its full nominal power for the hour
    assert infos["building_0"]["hvac_kwh"] == pytest.approx(env3.hvac_nominal_kw[0], rel=1e-5)


def test_missing_agent_action(env3):
    env3.reset()
    with pytest.raises(ActionError, match=r"no action for agent\(s\) \['building_2'\]"):
        env3.step({a: np.array([0.5, 0.0], np.float32) for a in env3.agents[:2]})


@pytest.mark.parametrize("text, match", [
    ("name: x\ndataset: y\nbuildings: [}", "not valid YAML"),
    ("name: x\ndataset: y\nperiods: {}\n", "missing required key 'buildings'"),
    ("name: x\ndataset: y\nperiods: {}\n"  # found by tests/test_fuzz.py: a traceback in the dataset checks
     "buildings: [{id: 1, floor_area_m2: 1, battery_kwh: 1, battery_kw: 1, pv_kw: 1}]", "non-empty mapping"),
    ("name: x\ndataset: y\nperiods: {train: {start: '01-02', days: 2}}\n"  # found by test_fuzz: CityLearn's traceback
     "buildings: [{id: 1, floor_area_m2: 1, battery_kwh: 0, battery_kw: 1, pv_kw: 1}]", "has no battery"),
    ("name: x\ndataset: y\nperiods: {train: {start: '01-02', days: 2}}\n"
     "buildings: [{id: 1, floor_area_m2: 1, battery_kwh: 1, battery_kw: 1, pv_kw: 1, colour: red}]", "unknown key"),
    ("name: x\ndataset: y\nperiods: {train: {start: '13-40', days: 2}}\n"
     "buildings: [{id: 1, floor_area_m2: 1, battery_kwh: 1, battery_kw: 1, pv_kw: 1}]", "must be 'MM-DD'"),
    ("name: x\ndataset: y\nperiods: {train: {start: '01-02', days: 2}}\n"
     "buildings: [{id: 1, floor_area_m2: 1, battery_kwh: -5, battery_kw: 1, pv_kw: 1}]", "battery_kwh must be"),
    ("name: x\ndataset: y\nperiods: {train: {start: '01-01', days: 2}}\n"
     "buildings: [{id: 1, floor_area_m2: 1, battery_kwh: 1, battery_kw: 1, pv_kw: 1}]", "pre-roll"),
    # True is an int to Python; each of these read as 1 before
    ("name: x\ndataset: y\nperiods: {train: {start: '01-02', days: true}}\n"
     "buildings: [{id: 1, floor_area_m2: 1, battery_kwh: 1, battery_kw: 1, pv_kw: 1}]", "days must be an integer"),
    ("name: x\ndataset: y\nperiods: {train: {start: '01-02', days: 2}}\n"
     "buildings: [{id: 1, floor_area_m2: 1, battery_kwh: true, battery_kw: 1, pv_kw: 1}]", "battery_kwh must be"),
    ("name: x\ndataset: y\nperiods: {train: {start: '01-02', days: 2}}\n"
     "buildings: [{id: 1, floor_area_m2: 1, battery_kwh: 1.0e+12, battery_kw: 1, pv_kw: 1}]",
     r"battery_kwh must be a number in \[0, 1000\], got 1000000000000\.0"),
    ("name: x\ndataset: y\ncomfort_band_c: [20, .inf]\nperiods: {train: {start: '01-02', days: 2}}\n"
     "buildings: [{id: 1, floor_area_m2: 1, battery_kwh: 1, battery_kw: 1, pv_kw: 1}]", "comfort_band_c must be"),
    ("name: x\ndataset: y\nseconds_per_step: 7\nperiods: {train: {start: '01-02', days: 2}}\n"
     "buildings: [{id: 1, floor_area_m2: 1, battery_kwh: 1, battery_kw: 1, pv_kw: 1}]", "must divide a day"),
    # found by test_fuzz: numpy's RandomState refused it inside CityLearn, a traceback
    ("name: x\ndataset: y\ncitylearn_seed: 4294967296\nperiods: {train: {start: '01-02', days: 2}}\n"
     "buildings: [{id: 1, floor_area_m2: 1, battery_kwh: 1, battery_kw: 1, pv_kw: 1}]",
     r"citylearn_seed must be at most 2\*\*32 - 1, got 4294967296"),
])
def test_malformed_district_file(tmp_path, text, match):
    with pytest.raises(DistrictConfigError, match=match):
        load_district(_district_file(tmp_path, text))


def test_cli_reports_one_line_errors(tmp_path, capsys):
    assert main(["run", "--controller", "rbcc", "--district", "vermont3", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "did you mean rbc" in err
    assert main(["run", "--controller", "rbc", "--district", "nowhere", "--out", str(tmp_path / "r")]) == 2
    assert "unknown district 'nowhere'" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_cli_bad_controller_options_and_missing_run_are_one_line_errors(tmp_path, capsys):
    assert main(["run", "--controller", "mpc", "--district", "vermont3", "--out", str(tmp_path / "r"),
                 "--option", 'weights={"w_trak": 1}']) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "w_trak" in err
    assert main(["run", "--controller", "grouped", "--district", "vermont3", "--out", str(tmp_path / "g"),
                 "--option", 'central="mpc"']) == 2
    assert "cannot drive the 'central' group" in capsys.readouterr().err
    assert main(["evaluate", "--run", str(tmp_path / "nothing")]) == 2
    assert "not a complete run folder" in capsys.readouterr().err
    assert not (tmp_path / "r").exists() and not (tmp_path / "g").exists()


def test_run_never_deletes_what_coordbench_did_not_write(tmp_path, capsys, data_dir):
    # A project folder (not a run folder) at --out: refused in one line, before any simulation.
    project = tmp_path / "project"
    (project / "src").mkdir(parents=True)
    (project / "src" / "notes.txt").write_text("mine")
    assert main(["run", "--controller", "baseline", "--district", "vermont3", "--out", str(project)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "is not a coordbench run folder" in err
    assert (project / "src" / "notes.txt").read_text() == "mine"
    # A file at --out: refused, kept as it is (no hidden .old copy either).
    afile = tmp_path / "results.txt"
    afile.write_text("table")
    assert main(["run", "--controller", "baseline", "--district", "vermont3", "--out", str(afile)]) == 2
    assert "is not a folder" in capsys.readouterr().err and afile.read_text() == "table"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["project", "results.txt"]


def test_run_replaces_its_own_run_and_moves_another_aside_only_when_asked(tmp_path, capsys, data_dir):
    out = tmp_path / "r"
    assert main(["run", "--controller", "baseline", "--district", "vermont3", "--out", str(out)]) == 0
    first = (out / "metrics.json").read_text()
    assert main(["run", "--controller", "baseline", "--district", "vermont3", "--out", str(out)]) == 0  # same run
    assert (out / "metrics.json").read_text() == first and sorted(p.name for p in tmp_path.iterdir()) == ["r"]
    capsys.readouterr()
    args = ["run", "--controller", "baseline", "--district", "vermont3", "--seed", "1", "--out", str(out)]
    assert main(args) == 2
    assert "holds a finished run of another config" in capsys.readouterr().err
    assert main(args + ["--replace"]) == 0
    (aside,) = [p for p in tmp_path.iterdir() if p.name.startswith("r.replaced-")]
    assert (aside / "metrics.json").read_text() == first  # moved aside, never deleted
    import json

    assert json.loads((out / "config.json").read_text())["run"]["seed"] == 1


def test_unwritable_out_fails_before_training(tmp_path, capsys, data_dir):
    import os

    if os.geteuid() == 0:
        # root ignores permission bits: make the parent a file instead, which nobody can write into
        parent = tmp_path / "not_a_dir"
        parent.write_text("")
    else:
        parent = tmp_path / "ro"
        parent.mkdir()
        parent.chmod(0o500)
    assert main(["run", "--controller", "isac", "--district", "vermont3", "--budget", "smoke",
                 "--out", str(parent / "run")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(parent) in err


def test_a_planted_checkpoint_runs_no_code(tmp_path, monkeypatch, caplog, data_dir, tiny_budget):
    # The worst case: a payload under the right name, with a sidecar naming the right run and code.
    import json
    import logging
    import pathlib
    from dataclasses import asdict

    import torch

    from coordbench import checkpoints
    from coordbench.results import code_version
    from coordbench.runner import RunConfig, run

    marker = tmp_path / "payload-ran"

    class Payload:
        def __reduce__(self):
            return (pathlib.Path.touch, (marker,))

    tiny_budget(1)
    cfg = RunConfig(controller="isac", district="vermont3", budget="tiny")
    out = tmp_path / "runs" / "isac" / "seed_0"
    path = checkpoints.checkpoint_path(out)
    path.parent.mkdir(parents=True)
    tag = {"run": cfg.record(), "code_version": code_version()}
    torch.save({"tag": tag, "state": Payload(), "elapsed_s": 0.0}, path)
    path.with_suffix(".json").write_text(json.dumps({"tag": tag}))
    monkeypatch.setattr(logging.getLogger("coordbench"), "propagate", True)
    with caplog.at_level(logging.WARNING):
        run(cfg, out)
    assert not marker.exists()  # nothing was unpickled that could run code
    assert "unreadable with weights_only" in caplog.text
    assert (out / "metrics.json").is_file() and not path.exists()  # trained from scratch, checkpoint cleaned up


def test_seconds_per_step_must_match_the_dataset(tmp_path, data_dir):
    from coordbench.envs.district import DISTRICTS_DIR

    text = (DISTRICTS_DIR / "vermont3.yaml").read_text() + "seconds_per_step: 1800\n"
    with pytest.raises(DistrictConfigError, match=r"seconds_per_step 1800 does not match dataset .* 3600 s apart"):
        parallel_env(district=_district_file(tmp_path, text))


def _dataset_copy(data_dir, tmp_path):
    import shutil
    from pathlib import Path

    src = Path(data_dir) / "vt_chittenden_county_neighborhood"
    shutil.copytree(src, tmp_path / src.name)
    return tmp_path / src.name / "resstock-amy2018-2021-release-1-147002.csv"


def test_a_nan_in_a_building_csv_names_file_column_and_row(tmp_path, data_dir):
    csv = _dataset_copy(data_dir, tmp_path)
    lines = csv.read_text().splitlines()
    head = lines[0].split(",")
    row = lines[30].split(",")
    row[head.index("heating_demand")] = "nan"
    lines[30] = ",".join(row)
    csv.write_text("\n".join(lines) + "\n")
    with pytest.raises(DatasetError, match=r"147002\.csv: column 'heating_demand', data row 30 \(line 31\) is nan"):
        parallel_env(district="vermont3", data_dir=tmp_path)


def test_a_truncated_building_csv_says_so(tmp_path, data_dir):
    csv = _dataset_copy(data_dir, tmp_path)
    csv.write_text("\n".join(csv.read_text().splitlines()[:700]) + "\n")  # ends on 30 January
    with pytest.raises(DatasetError, match=r"147002\.csv: 699 data rows, the district's periods need 793"):
        parallel_env(district="vermont3", data_dir=tmp_path)


def test_traces_record_the_applied_actions_and_the_clip_count(env3):
    from coordbench.runner import simulate

    class Overreaching:
        def reset(self, env):
            self.agents = list(env.building_agents)

        def act(self, observations, infos=None):
            return {a: np.array([1.5, -0.25], np.float32) for a in self.agents}  # hvac above its box

    traces = simulate(Overreaching(), env3)
    assert np.all(traces["hvac_action"] == 1.0) and np.all(traces["battery_action"] == -0.25)
    assert traces["clipped_actions"] == 48 * 3  # one clipped value per house and hour
