"""Property-based bad input: random district files and random action dicts give a valid result or
a one-line error that names the problem; never a traceback, never a file outside the cache."""

import math
import os

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from coordbench.envs import ActionError, DatasetError, DistrictConfigError, parallel_env
from coordbench.envs.district import DISTRICTS_DIR, district_from_dict

pytestmark = pytest.mark.xdist_group("test_fuzz")  # its module-scoped fixtures are built once

VALID = yaml.safe_load((DISTRICTS_DIR / "vermont3.yaml").read_text())
ODD = st.one_of(st.none(), st.booleans(), st.integers(-10**15, 10**15), st.text(max_size=6),
                st.floats(allow_nan=True, allow_infinity=True), st.lists(st.integers(-5, 50), max_size=3),
                st.dictionaries(st.text(max_size=3), st.integers(), max_size=2))
ONE_LINE = (DistrictConfigError, DatasetError)


def _mutations():
    """One edit of the valid vermont3 file: a top-level, period or building key set to an odd
    value, or removed."""
    top = st.tuples(st.just("top"), st.sampled_from(sorted(VALID) + ["seconds_per_step", "pre_roll_h",
                                                                     "citylearn_seed", "colour"]), ODD)
    period = st.tuples(st.just("period"), st.sampled_from(["start", "days", "end"]), ODD)
    building = st.tuples(st.just("building"), st.sampled_from(["id", "floor_area_m2", "battery_kwh", "battery_kw",
                                                               "pv_kw", "colour"]), ODD)
    return st.lists(st.one_of(top, period, building), min_size=1, max_size=3)


def _apply(edits) -> dict:
    d = yaml.safe_load(yaml.safe_dump(VALID))
    for where, key, value in sorted(edits, key=lambda e: e[0] == "top"):  # nested edits before top-level ones
        target = d if where == "top" else d["periods"]["test"] if where == "period" else d["buildings"][1]
        if value is None and key in target:
            del target[key]
        else:
            target[key] = value
    return d


def _one_line(err: Exception) -> bool:
    return "\n" not in str(err) and str(err).strip() != ""


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(edits=_mutations())
def test_random_district_files_load_or_fail_in_one_line(edits, tmp_path, data_dir):
    before = set(os.listdir(tmp_path))
    try:
        district = district_from_dict(_apply(edits), source="fuzz.yaml")
    except ONE_LINE as err:
        assert _one_line(err), err
        return
    # Accepted: it must describe a real district, and build (or refuse in one line) on the dataset.
    assert all(0 <= b.battery_kwh <= 1000 and math.isfinite(b.pv_kw) for b in district.buildings)
    assert all(isinstance(p.days, int) and not isinstance(p.days, bool) and p.days >= 1
               for p in district.periods.values())
    try:
        env = parallel_env(district=district, period="test", hvac_action="power")
        env.reset()
    except ONE_LINE as err:
        assert _one_line(err), err
    assert set(os.listdir(tmp_path)) == before  # nothing written outside the cache


ACTION = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32),
                   st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), max_size=4))


@pytest.fixture(scope="module")
def env(data_dir):
    return parallel_env(district="vermont3", period="test", hvac_action="power")


@settings(max_examples=150, deadline=None)
@given(actions=st.dictionaries(st.sampled_from(["building_0", "building_1", "building_2", "central", "b9"]), ACTION,
                               max_size=5))
def test_random_action_dicts_step_or_fail_in_one_line(env, actions):
    env.reset()
    try:
        obs, rewards, *_ , infos = env.step({k: np.asarray(v, dtype=np.float32) for k, v in actions.items()})
    except ActionError as err:
        assert _one_line(err), err
        return
    # Accepted: exactly the three houses, each with two finite values, and a finite result.
    assert sorted(actions) == ["building_0", "building_1", "building_2"]
    assert all(np.asarray(v).size == 2 and np.all(np.isfinite(v)) for v in actions.values())
    assert all(np.isfinite(r) for r in rewards.values()) and all(np.all(np.isfinite(o)) for o in obs.values())


# -- the command line, and the run-folder files that `evaluate` and `--table-only` read ---------------

import dataclasses  # noqa: E402
import json  # noqa: E402
import shutil  # noqa: E402
from pathlib import Path  # noqa: E402

from coordbench import registry  # noqa: E402
from coordbench.cli import main  # noqa: E402

FUZZ = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
JSON_VALUE = st.one_of(ODD, st.lists(st.integers(-3, 300), max_size=3)).map(json.dumps)  # small widths only
TEXT = st.text(max_size=8)


def _cli(capsys, argv) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) of the CLI; a well-formed refusal or a traceback-free result asserted."""
    capsys.readouterr()
    try:
        rc = main(argv)
    except SystemExit as exit:  # argparse: --help, or a refused argument
        rc = exit.code
    out, err = capsys.readouterr()
    assert "Traceback" not in err, err
    if rc != 0:
        lines = [ln for ln in err.splitlines() if ln.strip()]
        errors = [ln for ln in lines if "error:" in ln]
        assert rc in (1, 2), (rc, err)
        if rc == 2:  # exactly one error line, the last, in coordbench's format
            assert len(errors) == 1 and lines[-1] == errors[0] and errors[0].startswith("coordbench: error: "), err
            assert len(errors[0]) <= 2100, errors[0]
        else:  # evaluate: the reloaded controller differs
            assert "DIFFERENT" in out, out
    return rc, out, err


_ENVS: dict = {}


def _build_only(cfg, out, data_dir, progress, trained=None):
    """`runner._run` up to the controller's first action (no training, no run folder): each option is
    accepted by everything that reads it before the simulation, or refused there."""
    from coordbench.budgets import get_budget
    from coordbench.envs.district import load_district
    from coordbench.runner import _make_env, env_options

    spec = registry.get(cfg.controller)
    controller_cfg = spec.make_config(cfg.options)
    get_budget(cfg.budget)
    district = load_district(cfg.district)
    opts = env_options(controller_cfg)
    key = (spec.central_agent, json.dumps(opts, sort_keys=True))
    if key not in _ENVS:
        _ENVS[key] = _make_env(district, "test", cfg, data_dir, spec.central_agent, opts)
    env = _ENVS[key]
    controller = spec.build(controller_cfg, env)
    obs, infos = env.reset()
    controller.reset(env)
    env.step(controller.act(obs, infos))
    zeros = dict.fromkeys(("nmbe", "cvrmse", "exceedance_pct", "discomfort_kh", "sv_med_kwh"), 0.0)
    return {"train": zeros, "test": zeros}


@st.composite
def _run_args(draw):
    controller = draw(st.sampled_from(["rbc", "midpoint", "isac", "mappo", "hybrid"]))
    names = sorted(f.name for f in dataclasses.fields(registry.get(controller).config_cls))
    argv = ["run", "--controller", controller, "--district", "vermont3", "--budget", "smoke"]
    for key, value in draw(st.lists(st.tuples(st.one_of(st.sampled_from(names), TEXT), st.one_of(JSON_VALUE, TEXT)),
                                    max_size=3)):
        argv += ["--option", f"{key}={value}" if draw(st.booleans()) or not value else value]
    seed = draw(st.one_of(st.none(), TEXT, st.integers(-3, 2**70).map(str)))
    return argv + ([] if seed is None else ["--seed", seed])


@FUZZ
@given(argv=_run_args())
def test_random_run_options_and_seeds_build_or_fail_in_one_line(argv, tmp_path, capsys, monkeypatch, data_dir):
    import coordbench.runner

    monkeypatch.setattr(coordbench.runner, "_run", _build_only)
    out = tmp_path / "fuzz-run"
    shutil.rmtree(out, ignore_errors=True)
    _cli(capsys, argv + ["--out", str(out)])
    assert not out.exists()  # nothing ran: _build_only writes no run folder


@pytest.fixture(scope="module")
def table_out(tmp_path_factory, finished_leaderboard):
    out = tmp_path_factory.mktemp("fuzz-table") / "lb"
    shutil.copytree(finished_leaderboard, out)
    return out


NUMBER_TEXT = st.one_of(TEXT, st.integers(-5, 2**70).map(str))


@FUZZ
@given(seeds=st.one_of(st.none(), NUMBER_TEXT), workers=st.one_of(st.none(), NUMBER_TEXT),
       controllers=st.one_of(st.none(), st.lists(st.sampled_from(["baseline", "rbc", "mpc", "rbcc", ""]), min_size=1,
                                                 max_size=3).map(",".join), TEXT),
       executor=st.sampled_from(["serial", "process", "nope"]))
def test_random_leaderboard_seeds_workers_and_controllers_tabulate_or_fail_in_one_line(
        seeds, workers, controllers, executor, table_out, capsys):
    argv = ["leaderboard", "--district", "vermont3", "--budget", "smoke", "--out", str(table_out), "--table-only",
            "--no-figures", "--executor", executor]
    for flag, value in (("--seeds", seeds), ("--workers", workers), ("--controllers", controllers)):
        if value is not None:
            argv += [f"{flag}={value}"]
    rc, out, _ = _cli(capsys, argv)
    if rc == 0:
        n = int(seeds) if seeds is not None else 1
        assert 1 <= n <= 1000 and (workers is None or int(workers) >= 1)
        table = json.loads((table_out / "results.json").read_text())
        assert all(1 <= row["seeds"] <= min(n, 2) for row in table["rows"])


def _paths(value, at=()):
    """Every place in a JSON value: (path, parent-is-a-dict-or-list) pairs, the root first."""
    yield at
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _paths(v, at + (k,))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _paths(v, at + (i,))


def _edit_json(path: Path, pick: int, value, delete: bool) -> None:
    data = json.loads(path.read_text())
    places = list(_paths(data))
    where = places[pick % len(places)]
    if not where:
        path.write_text(json.dumps(value))
        return
    parent = data
    for k in where[:-1]:
        parent = parent[k]
    if delete:
        del parent[where[-1]]
    else:
        parent[where[-1]] = value
    path.write_text(json.dumps(data))


CELLS = st.one_of(st.sampled_from(["nan", "inf", "-inf", "", "x", "1e309", "-0", "3", "0.5", "train", "test"]), TEXT)


def _edit_text(path: Path, how: str, pick: int, cell: str) -> None:
    raw = path.read_bytes()
    if how == "truncate":
        path.write_bytes(raw[:pick % (len(raw) + 1)])
    elif how == "bytes":
        i = pick % max(1, len(raw))
        path.write_bytes(raw[:i] + bytes([(raw[i] + 1 + pick) % 256 if raw else 0]) + raw[i + 1:])
    else:  # a CSV cell or a line
        lines = raw.decode().splitlines()
        row = pick % len(lines)
        if how == "line":
            del lines[row]
        else:
            cells = lines[row].split(",")
            cells[(pick // len(lines)) % len(cells)] = cell.replace(",", ";").replace("\n", " ")
            lines[row] = ",".join(cells)
        path.write_text("\n".join(lines) + "\n")


@st.composite
def _folder_edits(draw, files: list[str]):
    edits = []
    for _ in range(draw(st.integers(1, 3))):
        name = draw(st.sampled_from(files))
        pick = draw(st.integers(0, 10**6))
        if name.endswith(".json") and draw(st.integers(0, 4)):
            edits.append(("json", name, pick, draw(ODD), draw(st.booleans())))
        else:
            how = draw(st.sampled_from(["truncate", "bytes"] + (["cell", "cell", "line"] if name.endswith(".csv")
                                                                 else [])))
            edits.append(("text", name, pick, how, draw(CELLS)))
    return edits


def _apply_edits(folder: Path, edits) -> None:
    for kind, name, pick, a, b in edits:
        path = folder / name
        if kind == "json":
            try:
                _edit_json(path, pick, a, b)
            except (ValueError, UnicodeDecodeError):  # an earlier edit made it unreadable: replace it
                path.write_text(json.dumps(a))
        else:
            try:
                _edit_text(path, a, pick, b)
            except UnicodeDecodeError:
                path.write_bytes(path.read_bytes()[: pick % 100])


TABLE_FILES = [f"runs/{c}/seed_{s}/{f}" for c in ("baseline", "rbc") for s in (0, 1)
               for f in ("config.json", "metrics.json")]


@FUZZ
@given(edits=_folder_edits(TABLE_FILES))
def test_random_run_folder_files_give_a_table_or_one_line(edits, tmp_path, capsys, finished_leaderboard):
    out = tmp_path / "fuzz-lb"
    shutil.rmtree(out, ignore_errors=True)
    shutil.copytree(finished_leaderboard, out)
    _apply_edits(out, edits)
    rc, _, _ = _cli(capsys, ["leaderboard", "--district", "vermont3", "--seeds", "2", "--budget", "smoke", "--out",
                             str(out), "--table-only", "--no-figures"])
    if rc == 0:  # every row averages only finite runs, and says how many
        from coordbench.leaderboard import COLUMNS

        for row in json.loads((out / "results.json").read_text())["rows"]:
            assert 1 <= row["seeds"] <= 2
            # the SPEC's metrics always; a column a run may lack (its per-house lists, so its
            # equity) is n/a (null) for the row, never a number from fewer seeds than the row's
            assert all(math.isfinite(row[col]["mean"]) for col, *_ in COLUMNS)
            assert all(row[k]["mean"] is None or math.isfinite(row[k]["mean"]) for k in row if isinstance(row[k], dict))


EVALUATE_FILES = ["config.json", "metrics.json", "traces.csv", "controller/config.json", "controller/checkpoint.pt"]


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(edits=_folder_edits(EVALUATE_FILES))
def test_random_run_folder_files_evaluate_or_fail_in_one_line(edits, tmp_path, capsys, isac_run, data_dir):
    run = tmp_path / "fuzz-run"
    shutil.rmtree(run, ignore_errors=True)
    shutil.copytree(isac_run, run)
    _apply_edits(run, edits)
    _cli(capsys, ["evaluate", "--run", str(run)])
