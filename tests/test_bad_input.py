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
    ("name: x\ndataset: y\nperiods: {train: {start: '01-02', days: 2}}\n"
     "buildings: [{id: 1, floor_area_m2: 1, battery_kwh: 1, battery_kw: 1, pv_kw: 1, colour: red}]", "unknown key"),
    ("name: x\ndataset: y\nperiods: {train: {start: '13-40', days: 2}}\n"
     "buildings: [{id: 1, floor_area_m2: 1, battery_kwh: 1, battery_kw: 1, pv_kw: 1}]", "must be 'MM-DD'"),
    ("name: x\ndataset: y\nperiods: {train: {start: '01-02', days: 2}}\n"
     "buildings: [{id: 1, floor_area_m2: 1, battery_kwh: -5, battery_kw: 1, pv_kw: 1}]", "battery_kwh must be"),
    ("name: x\ndataset: y\nperiods: {train: {start: '01-01', days: 2}}\n"
     "buildings: [{id: 1, floor_area_m2: 1, battery_kwh: 1, battery_kw: 1, pv_kw: 1}]", "pre-roll"),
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
