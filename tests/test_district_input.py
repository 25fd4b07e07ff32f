"""Bad district files, reset options and actions (issue 51, env side): parsing with bounds, one
line naming the key for each, and `floor_area_m2` used to size the devices a house leaves out."""

import dataclasses
import math
import os
import subprocess
import time

import numpy as np
import pytest
import yaml

from coordbench.cli import main
from coordbench.envs import ActionError, DatasetError, DistrictConfigError, load_district, parallel_env
from coordbench.envs.district import (BATTERY_RULE, DISTRICTS_DIR, battery_kwh_from_floor_area, district_from_dict,
                                      pv_kw_from_floor_area)

VERMONT3 = (DISTRICTS_DIR / "vermont3.yaml").read_text()


def _file(tmp_path, text: str | bytes, name="d.yaml"):
    path = tmp_path / name
    (path.write_bytes if isinstance(text, bytes) else path.write_text)(text)
    return path


def _edited(**top) -> dict:
    """vermont3 as a mapping, with top-level keys set (a key set to None is removed)."""
    d = yaml.safe_load(VERMONT3)
    for k, v in top.items():
        if v is None:
            d.pop(k, None)
        else:
            d[k] = v
    return d


def _one_line_cli(capsys, path, tmp_path) -> str:
    assert main(["run", "--controller", "baseline", "--district", str(path), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("coordbench: error:") and "Traceback" not in err, err
    assert not (tmp_path / "r").exists()
    return err


# -- group 3: an anchor bomb, in any field -----------------------------------------------------------

def _bomb(levels: int = 9) -> str:
    """Billion laughs in one flow value: 9 aliases of the level below, `levels` deep (9**levels strings)."""
    parts = ['&a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    parts += [f"&a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, levels)]
    return "[" + ", ".join(parts) + "]"


BOMB_SITES = {
    "name": ("name: vermont3", "name: {}"),
    "dataset": ("dataset: vt_chittenden_county_neighborhood", "dataset: {}"),
    "comfort_band_c": ("comfort_band_c: [20.0, 24.0]", "comfort_band_c: {}"),
    "floor_area_m2": ("floor_area_m2: 306.7", "floor_area_m2: {}"),
    "buildings[].id": ('id: "112208"', "id: {}"),
    "periods.days": ("days: 2}", "days: {}}}"),
    "pv_model.tilt_deg": (None, "pv_model: {{tilt_deg: {}}}\n"),
    "pv_model.dc_ac_ratio": (None, "pv_model: {{dc_ac_ratio: {}}}\n"),
    "an unknown key": (None, "colour: {}\n"),
}


@pytest.mark.parametrize("site", sorted(BOMB_SITES))
def test_an_anchor_bomb_in_any_field_is_refused_in_one_line_within_5_s(site, tmp_path, capsys):
    old, new = BOMB_SITES[site]
    text = VERMONT3 + new.format(_bomb()) if old is None else VERMONT3.replace(old, new.format(_bomb()), 1)
    assert text != VERMONT3
    path = _file(tmp_path, text)
    start = time.monotonic()
    err = _one_line_cli(capsys, path, tmp_path)
    assert time.monotonic() - start < 5.0
    assert "d.yaml" in err and "anchor bomb" in err and len(err) < 500


def test_a_recursive_alias_is_refused_and_plain_aliases_still_load(tmp_path, capsys):
    err = _one_line_cli(capsys, _file(tmp_path, VERMONT3.replace("name: vermont3", "name: &r [*r]")), tmp_path)
    assert "recursive alias" in err
    # An anchor and a merge key within the bound: the same district as written out
    text = VERMONT3.replace('  - {id: "147002"', '  - &house {id: "147002"')
    text = text.replace('  - {id: "223581", floor_area_m2: 157.0, battery_kwh: 10.8, battery_kw: 10.8, pv_kw: 3.45}',
                        '  - {<<: *house, id: "223581", floor_area_m2: 157.0, battery_kwh: 10.8, battery_kw: 10.8, '
                        'pv_kw: 3.45}')
    assert "&house" in text and "<<: *house" in text
    d = load_district(_file(tmp_path, text, "aliased.yaml"))
    assert dataclasses.replace(d, name="vermont3") == load_district("vermont3")


@pytest.mark.parametrize("where", ["name", "dataset", "comfort_band_c", "hvac_mode", "year", "pre_roll_h",
                                   "weather_epw", "pv_model.tilt_deg", "pv_model.source", "buildings.id",
                                   "buildings.floor_area_m2", "buildings.pv_kw", "periods.start"])
def test_an_error_never_shows_a_whole_aliased_value(where):
    # What a YAML alias graph builds, passed straight in (district_from_dict is public): 3**9
    # leaves, shared; its full repr is about 130,000 characters.
    big = ["lol"] * 3
    for _ in range(8):
        big = [big] * 3
    d = _edited()
    if where.startswith("buildings."):
        d["buildings"][0][where.split(".")[1]] = big
    elif where == "periods.start":
        d["periods"]["train"]["start"] = big
    elif where.startswith("pv_model."):
        d["pv_model"] = {where.split(".")[1]: big}
    else:
        d[where] = big
    start = time.monotonic()
    with pytest.raises(DistrictConfigError, match=where.split(".")[-1]) as err:
        district_from_dict(d, "big.yaml")
    assert time.monotonic() - start < 1.0 and len(str(err.value)) < 500 and "\n" not in str(err.value)


# -- group 4: pv_model ---------------------------------------------------------------------------------

@pytest.mark.parametrize("key, value", [
    ("tilt_deg", ".nan"), ("tilt_deg", "steep"), ("tilt_deg", "-1"), ("tilt_deg", "91"), ("tilt_deg", ".inf"),
    ("tilt_deg", "true"), ("azimuth_deg", "-0.5"), ("azimuth_deg", "361"), ("azimuth_deg", ".nan"),
    ("dc_ac_ratio", "-1"), ("dc_ac_ratio", "0"), ("dc_ac_ratio", "12"), ("dc_ac_ratio", "[1]"),
    ("source", "[pvwatts]"),
])
def test_every_pv_model_field_is_checked(tmp_path, key, value):
    path = _file(tmp_path, VERMONT3 + f"pv_model: {{{key}: {value}}}\n")
    with pytest.raises(DistrictConfigError, match=rf"d\.yaml: pv_model\.{key} must be"):
        load_district(path)


def test_pv_model_edges_are_accepted(tmp_path):
    for text in ("{tilt_deg: 0, azimuth_deg: 0, dc_ac_ratio: 3}", "{tilt_deg: 90, azimuth_deg: 360, dc_ac_ratio: 0.1}"):
        load_district(_file(tmp_path, VERMONT3 + f"pv_model: {text}\n"))


# -- group 5: the cache folder, pre_roll_h, building_key_template ---------------------------------------

def test_a_cache_dir_that_is_a_file_is_one_line_naming_the_variable(tmp_path, monkeypatch, capsys, data_dir):
    afile = _file(tmp_path, "not a folder", "cache")
    monkeypatch.setenv("COORDBENCH_CACHE_DIR", str(afile))
    err = _one_line_cli(capsys, DISTRICTS_DIR / "vermont3.yaml", tmp_path)
    assert f"COORDBENCH_CACHE_DIR={afile} is a file" in err
    monkeypatch.setenv("COORDBENCH_CACHE_DIR", str(afile / "below"))
    err = _one_line_cli(capsys, DISTRICTS_DIR / "vermont3.yaml", tmp_path)
    assert "COORDBENCH_CACHE_DIR=" in err and "cannot create the folder" in err


def _read_only(folder):
    """Make `folder` read-only (root ignores permission bits: the immutable flag), or skip."""
    if os.geteuid() != 0:
        folder.chmod(0o500)
        return lambda: folder.chmod(0o700)
    if subprocess.run(["chattr", "+i", str(folder)], capture_output=True).returncode != 0:
        pytest.skip("root without chattr +i: no read-only folder to test")
    return lambda: subprocess.run(["chattr", "-i", str(folder)], check=True)


def test_a_read_only_cache_dir_is_read_and_refused_in_one_line_when_written(tmp_path, monkeypatch):
    from coordbench.envs.cache import CacheDirError, cache_dir, cached

    folder = tmp_path / "ro"
    folder.mkdir()
    monkeypatch.setenv("COORDBENCH_CACHE_DIR", str(folder))
    write = lambda p, v: p.write_text(v)  # noqa: E731
    read = lambda p: p.read_text()  # noqa: E731
    assert cached(cache_dir() / "old.txt", lambda: "kept", read=read, write=write) == "kept"
    undo = _read_only(folder)
    try:
        assert cached(cache_dir() / "old.txt", lambda: "new", read=read, write=write) == "kept"  # read, as before
        with pytest.raises(CacheDirError, match=rf"COORDBENCH_CACHE_DIR={folder}: cannot write .*new\.txt") as err:
            cached(cache_dir() / "new.txt", lambda: "new", read=read, write=write)
        assert "\n" not in str(err.value)
    finally:
        undo()


@pytest.mark.parametrize("text, match", [
    ("pre_roll_h: 0", "pre_roll_h must be at least 1"),
    ("building_key_template: '{id}{0}'", r"building_key_template '\{id\}\{0\}' is not a template"),
    ("building_key_template: '{id}{x}'", "building_key_template"),
    ("building_key_template: '{id}{id.real}'", "AttributeError"),
])
def test_pre_roll_and_key_template_that_cannot_run_are_refused(tmp_path, text, match):
    with pytest.raises(DistrictConfigError, match=match):
        load_district(_file(tmp_path, VERMONT3 + text + "\n"))


# -- group 7: non-UTF-8, weather_epw, names ---------------------------------------------------------------

def test_a_non_utf8_district_file_is_named(tmp_path, capsys):
    path = _file(tmp_path, VERMONT3.replace("vermont3", "verm\xf6nt3").encode("latin-1"))
    err = _one_line_cli(capsys, path, tmp_path)
    assert f"{path}: not UTF-8" in err


@pytest.mark.parametrize("value", ["../weather.epw", "/etc/passwd", "sub/../../x.epw", "..\\\\x.epw", "C:/x.epw"])
def test_weather_epw_outside_the_dataset_is_refused_naming_the_key(tmp_path, value):
    with pytest.raises(DistrictConfigError, match=r"weather_epw .* must be a file inside the dataset's folder"):
        load_district(_file(tmp_path, VERMONT3 + f'weather_epw: "{value}"\n'))


def test_a_weather_file_that_is_not_an_epw_names_the_key(tmp_path, data_dir):
    from coordbench.envs.simulation import epw_year

    with pytest.raises(DatasetError, match=r"weather_epw .*schema\.json: not an EPW weather file"):
        epw_year(os.path.join(data_dir, "vt_chittenden_county_neighborhood", "schema.json"))


@pytest.mark.parametrize("key, value", [("name", "a/b"), ("name", "..\\\\up"), ("name", ".."), ("name", "a\\tb"),
                                        ("name", "x" * 101), ("dataset", "/abs/vt"), ("dataset", "../vt"),
                                        ("dataset", "vt/sub"), ("dataset", "..")])
def test_names_that_are_paths_are_refused(tmp_path, capsys, key, value):
    text = VERMONT3.replace(f"{key}: {yaml.safe_load(VERMONT3)[key]}", f'{key}: "{value}"')
    assert text != VERMONT3
    err = _one_line_cli(capsys, _file(tmp_path, text), tmp_path)
    assert f"d.yaml: {key} " in err and "plain name" in err


def test_a_period_name_that_is_a_path_is_refused(tmp_path):
    with pytest.raises(DistrictConfigError, match=r"period name 'tr/ain' holds '/'"):
        load_district(_file(tmp_path, VERMONT3.replace("  train:", '  "tr/ain":')))


def test_a_dataset_path_built_in_code_is_refused_too(data_dir):
    d = dataclasses.replace(load_district("vermont3"), dataset="../vt_chittenden_county_neighborhood")
    with pytest.raises(DatasetError, match="must be a folder name under"):
        parallel_env(district=d)


# -- group 8: reset options, action types, floor_area_m2 ---------------------------------------------------

@pytest.fixture(scope="module")
def env(data_dir):
    return parallel_env(district="vermont3", period="test", hvac_action="power")


def test_unknown_reset_options_are_refused_naming_them(env):
    with pytest.raises(ValueError, match=r"unknown reset option 'design_load_factr' \(known: design_load_factor, "
                                         r"reference_scale\)"):
        env.reset(options={"design_load_factr": np.ones(3)})
    with pytest.raises(ValueError, match="reset options must be a dict"):
        env.reset(options=["design_load_factor"])
    env.reset(seed=0, options={"options": 1})  # PettingZoo's API-test probe, let through by the PettingZoo env
    with pytest.raises(ValueError, match="unknown reset option 'options'"):  # not by the core the vector envs step
        env.core.reset([{"options": 1}])
    env.reset()


@pytest.mark.parametrize("bad, kind", [("0.5", "str"), (b"0.5", "bytes"), (0.5 + 0j, "complex"), (True, "bool"),
                                       (np.array([0.5, 0.0], dtype=complex), "complex"),
                                       (np.array([True, False]), "bool"), (["0.5", "0.0"], "str"),
                                       (np.array([0.5, "x"], dtype=object), "str")])
def test_str_complex_and_bool_actions_are_refused_like_nan(env, bad, kind):
    env.reset()
    actions = {a: np.array([0.5, 0.0], np.float32) for a in env.agents}
    actions["building_2"] = bad
    with pytest.raises(ActionError, match=rf"action for building_2 must be real numbers, got {kind}"):
        env.step(actions)


@pytest.mark.parametrize("grid, kind", [(np.full((1, 3), "0.5"), "str"), (np.full((1, 3), 0.5 + 0j), "complex"),
                                        (np.full((1, 3), True), "bool"),
                                        (np.array([[0.5, 0.5, "x"]], dtype=object), "str")])
def test_the_array_face_refuses_them_too(env, grid, kind):
    # what the vector and TorchRL envs step through
    with pytest.raises(ActionError, match=rf"hvac actions must be real numbers, got {kind}"):
        env.core.clip(grid, 0)
    assert env.core.clip(np.full((1, 3), 2), 0)[1].tolist() == [3]  # ints still clip, as before


def test_real_actions_of_every_kind_still_step(env):
    import torch

    env.reset()
    for kinds in ([np.array([0.5, 0.0], np.float32), [0.5, 0], (1, 0)],
                  [np.array([1, 0], np.int64), torch.tensor([0.5, 0.0]), np.array([0.5, 0.0], dtype=object)]):
        _, rewards, *_ = env.step({a: kinds[i] for i, a in enumerate(env.agents)})
        assert all(math.isfinite(r) for r in rewards.values())


def test_floor_area_sizes_the_pv_and_battery_a_house_leaves_out(tmp_path):
    # The SPEC's PV rule gives every vermont25 house its written pv_kw, exactly.
    v25 = load_district("vermont25")
    assert all(pv_kw_from_floor_area(b.floor_area_m2) == b.pv_kw for b in v25.buildings)
    # vermont3 with no pv_kw written is vermont3: the same config, so the same simulation.
    text = VERMONT3
    for b in load_district("vermont3").buildings:
        text = text.replace(f", pv_kw: {b.pv_kw:g}}}", "}")
    assert "pv_kw" not in text
    assert load_district(_file(tmp_path, text)) == load_district("vermont3")
    # A house with neither battery key gets the documented rule, at 1C; its floor area matters.
    text = VERMONT3.replace('floor_area_m2: 306.7, battery_kwh: 21.6, battery_kw: 21.6, pv_kw: 8.05',
                            "floor_area_m2: 120.0")
    b = load_district(_file(tmp_path, text)).buildings[0]
    expected = round(BATTERY_RULE[0] + BATTERY_RULE[1] * 120.0, 1)
    assert (b.pv_kw, b.battery_kwh, b.battery_kw) == (2.31, expected, expected) == (2.31, 14.6, 14.6)
    assert pv_kw_from_floor_area(30.0) == 0.0 and pv_kw_from_floor_area(10_000.0) > pv_kw_from_floor_area(300.0)
    assert battery_kwh_from_floor_area(10_000.0) == 17.1


@pytest.mark.parametrize("building, match", [
    ("floor_area_m2: 0, battery_kwh: 1, battery_kw: 1, pv_kw: 1",
     r"floor_area_m2 must be a number in \(0, 10000\], got 0"),
    ("floor_area_m2: -3", r"floor_area_m2 must be a number in \(0"),
    ("floor_area_m2: .nan", r"floor_area_m2 must be a number in \(0"),
    ("floor_area_m2: .inf", r"floor_area_m2 must be a number in \(0"),
    ("floor_area_m2: big", r"floor_area_m2 must be a number in \(0"),
    ("floor_area_m2: 100, battery_kwh: 5", "give battery_kwh and battery_kw together"),
    ("floor_area_m2: 100, battery_kw: 5", "give battery_kwh and battery_kw together"),
])
def test_floor_area_is_checked(tmp_path, building, match):
    text = VERMONT3.replace('floor_area_m2: 306.7, battery_kwh: 21.6, battery_kw: 21.6, pv_kw: 8.05', building)
    with pytest.raises(DistrictConfigError, match=r"buildings\[0\]"):
        load_district(_file(tmp_path, text))
    with pytest.raises(DistrictConfigError, match=match):
        load_district(_file(tmp_path, text))
