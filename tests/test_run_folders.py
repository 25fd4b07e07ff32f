"""What coordbench reads and writes in a leaderboard's OUT and a run folder (issue 51): a folder it
did not write is never written into; a broken or non-finite record is refused, or listed as a
failed run, naming its file, never averaged away; `evaluate` certifies only a run folder that
agrees with itself; nothing is left in the temp dir. Every refusal is one line, exit 2."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from coordbench.cli import main

ROOT = Path(__file__).resolve().parents[1]


def _refused(capsys, argv) -> str:
    """Run the CLI, expect exit 2 with one `coordbench: error:` line; return that line."""
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("coordbench: error: ") and "\n" not in err and "Traceback" not in err, err
    return err


def _tree(folder: Path) -> dict:
    """Every path under `folder` with its bytes (None for a folder)."""
    return {str(p.relative_to(folder)): (None if p.is_dir() else p.read_bytes()) for p in sorted(folder.rglob("*"))}


def _table_only(out, *extra) -> list[str]:
    return ["leaderboard", "--district", "vermont3", "--seeds", "2", "--budget", "smoke", "--out", str(out),
            "--table-only", "--no-figures", *extra]


# -- group 1: the leaderboard's OUT ------------------------------------------------------------------


def test_leaderboard_out_holding_a_users_files_is_refused_and_left_byte_identical(tmp_path, capsys, data_dir):
    x = tmp_path / "x"
    x.mkdir()
    (x / "results.md").write_text("thesis")
    (x / "notes").mkdir()
    (x / "notes" / "a.txt").write_text("mine")
    before = _tree(x)
    for extra in ([], ["--replace"], ["--table-only"]):
        err = _refused(capsys, ["leaderboard", "--district", "vermont3", "--controllers", "baseline", "--budget",
                                "smoke", "--out", str(x), *extra])
        assert f"{x} is not a leaderboard folder" in err and "results.md" in err and "notes" in err
        assert _tree(x) == before  # not even a lock file or the marker
    # Onto a file, under a file, into a folder that cannot be written: one line each, nothing made.
    afile = tmp_path / "results.txt"
    afile.write_text("table")
    assert "is not a folder" in _refused(capsys, ["leaderboard", "--district", "vermont3", "--controllers",
                                                  "baseline", "--budget", "smoke", "--out", str(afile)])
    err = _refused(capsys, ["leaderboard", "--district", "vermont3", "--controllers", "baseline", "--budget", "smoke",
                            "--out", str(afile / "lb")])
    assert f"cannot write the leaderboard folder {afile / 'lb'}" in err
    assert afile.read_text() == "table" and sorted(p.name for p in tmp_path.iterdir()) == ["results.txt", "x"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder")
def test_leaderboard_out_in_a_read_only_folder_is_one_line(tmp_path, capsys, data_dir):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        err = _refused(capsys, ["leaderboard", "--district", "vermont3", "--controllers", "baseline", "--budget",
                                "smoke", "--out", str(ro / "lb")])
        assert "cannot write the leaderboard folder" in err
    finally:
        ro.chmod(0o700)


def test_leaderboard_out_on_a_read_only_filesystem_is_one_line(tmp_path, capsys, monkeypatch, data_dir):
    import errno
    import pathlib

    def read_only(self, *args, **kwargs):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(self))

    monkeypatch.setattr(pathlib.Path, "mkdir", read_only)
    err = _refused(capsys, ["leaderboard", "--district", "vermont3", "--controllers", "baseline", "--budget", "smoke",
                            "--out", str(tmp_path / "lb")])
    assert f"cannot write the leaderboard folder {tmp_path / 'lb'}: Read-only file system" in err


def test_a_refused_leaderboard_leaves_no_out(tmp_path, capsys, data_dir):
    out = tmp_path / "lb"
    cases = [(["--controllers", "rbcc"], "did you mean rbc"),
             (["--seeds", "0"], "--seeds must be a whole number in [1, 1000]"),
             (["--seeds", "-3"], "--seeds must be"),
             (["--workers", "0"], "--workers must be a whole number of at least 1"),
             (["--workers", "-2"], "--workers must be"),
             (["--table-only"], "no such folder")]
    for extra, message in cases:
        err = _refused(capsys, ["leaderboard", "--district", "vermont3", "--budget", "smoke", "--out", str(out),
                                "--controllers", "baseline", *extra])
        assert message in err, err
        assert not out.exists(), extra
    # Refused once the leaderboard holds OUT (its lock and marker written): a dataset that is not there.
    (tmp_path / "no-data").mkdir()
    err = _refused(capsys, ["leaderboard", "--district", "vermont3", "--budget", "smoke", "--out", str(out),
                            "--controllers", "rbc", "--data-dir", str(tmp_path / "no-data")])
    assert "not found" in err and not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["no-data"]


def _without_return_columns(md: str) -> tuple[str, list[str]]:
    """A results.md without its `Return ...` columns, and the cells of those columns' rows."""
    head = next(line for line in md.splitlines() if line.startswith("| Controller"))
    drop = {i for i, cell in enumerate(head[1:-1].split("|")) if cell.strip().startswith("Return ")}
    lines, dropped = [], []
    for line in md.splitlines(keepends=True):
        if line.startswith("|"):
            end = "\n" if line.endswith("\n") else ""
            cells = line.rstrip("\n")[1:-1].split("|")
            if not line.startswith(("| Controller", "|---")):
                dropped += [cells[i].strip() for i in sorted(drop)]
            line = "|" + "|".join(c for i, c in enumerate(cells) if i not in drop) + "|" + end
        lines.append(line)
    return "".join(lines), dropped


def test_a_leaderboard_folder_is_marked_and_a_committed_study_without_the_marker_is_accepted(
        tmp_path, capsys, finished_leaderboard):
    from coordbench.leaderboard import MARKER

    assert (finished_leaderboard / MARKER).is_file()
    # A committed study (written before the marker): only a leaderboard's own files. Its table is
    # rebuilt byte-identical (its runs written before runs recorded the return, without their
    # traces, read n/a; the later ones' returns come from their metrics), and the folder marked.
    study = tmp_path / "study"
    shutil.copytree(ROOT / "benchmarks" / "study" / "vermont25_full", study)
    assert not (study / MARKER).exists()
    table = (study / "results.md").read_text()
    assert main(["leaderboard", "--district", "vermont25", "--seeds", "3", "--budget", "full", "--out", str(study),
                 "--table-only", "--no-figures"]) == 0
    rebuilt = (study / "results.md").read_text()
    assert rebuilt == table and (study / MARKER).is_file()
    returns = _without_return_columns(rebuilt)[1]
    assert "n/a" in returns and "-104.80 ± 0.00 [-104.80, -104.80]" in returns  # constant_setpoint's January
    capsys.readouterr()
    # The same files, one of them a user's: refused.
    (study / MARKER).unlink()
    (study / "results.md").write_text("# my own results\n")
    assert "holds results.md" in _refused(capsys, ["leaderboard", "--district", "vermont25", "--seeds", "3",
                                                   "--budget", "full", "--out", str(study), "--table-only"])


def test_replace_moves_a_run_of_another_config_aside_and_runs_it_again(tmp_path, capsys, finished_leaderboard):
    out = tmp_path / "lb"
    shutil.copytree(finished_leaderboard, out)
    args = ["leaderboard", "--district", "vermont3", "--controllers", "baseline", "--budget", "quick", "--out", str(out),
            "--no-figures", "--executor", "serial"]
    err = _refused(capsys, args)
    assert "budget='smoke'" in err and "--replace" in err
    first = (out / "runs" / "baseline" / "seed_0" / "metrics.json").read_bytes()
    assert main(args + ["--replace"]) == 0
    capsys.readouterr()
    (aside,) = (out / "runs" / "baseline").glob("seed_0.replaced-*")
    assert (aside / "metrics.json").read_bytes() == first  # moved aside, never deleted
    assert json.loads((out / "runs" / "baseline" / "seed_0" / "config.json").read_text())["run"]["budget"] == "quick"
    # The folder moved aside is never read as a run of the table.
    from coordbench.leaderboard import build_table

    assert build_table(out, "vermont3", budget="smoke", seeds=2).seeds.tolist() == [1, 2]  # baseline seed_1, rbc


# -- group 2 and 7: a non-finite or unreadable record ------------------------------------------------


@pytest.mark.parametrize("value", ["NaN", "Infinity", '"12.5"', "null"])
def test_a_non_finite_metric_is_a_failed_run_never_averaged(tmp_path, capsys, finished_leaderboard, value):
    out = tmp_path / "lb"
    shutil.copytree(finished_leaderboard, out)
    bad = out / "runs" / "rbc" / "seed_1" / "metrics.json"
    metrics = json.loads(bad.read_text())
    good = json.loads((out / "runs" / "rbc" / "seed_0" / "metrics.json").read_text())
    text = json.dumps(metrics).replace(f'"nmbe": {json.dumps(metrics["test"]["nmbe"])}', f'"nmbe": {value}')
    assert text != json.dumps(metrics)
    bad.write_text(text)
    err = _refused(capsys, _table_only(out))
    assert str(bad) in err and ".nmbe is" in err and "failed run" in err
    # Everything else is written: the row says 1 seed, and its mean is that seed's alone.
    table = pd.read_csv(out / "results.csv").set_index("controller")
    assert table.loc["rbc", "seeds"] == 1 and table.loc["baseline", "seeds"] == 2
    assert table.loc["rbc", "train_nmbe_mean"] == pytest.approx(good["train"]["nmbe"])
    md = (out / "results.md").read_text()
    assert "| rbc | 1 |" in md and f"- `rbc/seed_1`: {bad}: " in md
    assert json.loads((out / "results.json").read_text())["rows"][1]["seeds"] == 1


@pytest.mark.parametrize("name", ["config.json", "metrics.json"])
def test_invalid_json_in_a_run_folder_names_the_file(tmp_path, capsys, finished_leaderboard, name):
    out = tmp_path / "lb"
    shutil.copytree(finished_leaderboard, out)
    bad = out / "runs" / "rbc" / "seed_1" / name
    for text in (b'{"run": ', b"\xff\xfe not utf-8", b"[1, 2]"):
        bad.write_bytes(text)
        err = _refused(capsys, _table_only(out))
        assert str(bad) in err, err
    # `run --out` onto that run folder names it too (it read the JSON unguarded).
    err = _refused(capsys, ["run", "--controller", "rbc", "--district", "vermont3", "--out", str(bad.parent)])
    assert str(bad.parent) in err


def test_figures_refuse_a_traces_file_with_a_non_finite_row(tmp_path, capsys, finished_leaderboard):
    out = tmp_path / "lb"
    shutil.copytree(finished_leaderboard, out)
    traces = out / "runs" / "rbc" / "seed_0" / "traces.csv"
    lines = traces.read_text().splitlines()
    cells = lines[150].split(",")
    cells[4] = "inf"  # indoor_temp_c
    lines[150] = ",".join(cells)
    traces.write_text("\n".join(lines) + "\n")
    err = _refused(capsys, _table_only(out)[:-1])  # with figures: they read traces.csv
    assert str(traces) in err and "data row 149 has indoor_temp_c = inf" in err


# -- groups 5 and 6: `evaluate` ----------------------------------------------------------------------


def _edit_config(folder: Path, edit) -> None:
    config = json.loads((folder / "config.json").read_text())
    edit(config)
    (folder / "config.json").write_text(json.dumps(config))


@pytest.fixture()
def isac_copy(tmp_path, isac_run):
    folder = tmp_path / "run"
    shutil.copytree(isac_run, folder)
    return folder


def test_evaluate_reproduces_an_untouched_run(isac_copy, capsys, data_dir):
    assert main(["evaluate", "--run", str(isac_copy)]) == 0
    assert capsys.readouterr().out.strip().endswith("identical")


@pytest.mark.parametrize("controller, message", [
    ("isac_own_comfort", "comfort_credit='shared' (now 'own')"),
    ("isac_auto_alpha", "auto_alpha=False (now True)"),
    ("mappo", "its capability flags differ (on_policy=False (now True)"),
])
def test_evaluate_refuses_a_record_whose_controller_was_changed(isac_copy, capsys, controller, message, data_dir):
    _edit_config(isac_copy, lambda c: c["run"].update(controller=controller))
    err = _refused(capsys, ["evaluate", "--run", str(isac_copy)])
    assert f"{isac_copy / 'config.json'}: run.controller {controller!r}" in err and message in err, err


def test_evaluate_refuses_a_saved_controller_of_another_config(isac_copy, capsys, data_dir):
    saved = isac_copy / "controller" / "config.json"
    saved.write_text(saved.read_text().replace('"comfort_credit": "shared"', '"comfort_credit": "own"'))
    err = _refused(capsys, ["evaluate", "--run", str(isac_copy)])
    assert f"{saved}: the saved controller's config differs" in err and "comfort_credit='own'" in err


def _wrong_shape(path: Path) -> None:
    import torch

    state = torch.load(path, weights_only=True)
    state["actor"][0] = state["actor"][0][..., :64]
    torch.save(state, path)


def _broadcastable(path: Path) -> None:  # copy_ would have broadcast it silently
    import torch

    state = torch.load(path, weights_only=True)
    state["log_alpha"] = torch.zeros(())
    torch.save(state, path)


@pytest.mark.parametrize("break_it, message", [
    (lambda p: p.write_bytes(b""), "not a saved network (EOFError"),
    (lambda p: p.write_bytes(p.read_bytes()[:1000]), "not a saved network (RuntimeError"),
    (_wrong_shape, "checkpoint['actor'][0] is (1, 3, "),
    (_broadcastable, "checkpoint['log_alpha'] is ()"),
    (lambda p: p.unlink(), "the saved controller cannot be loaded (FileNotFoundError"),
])
def test_evaluate_refuses_an_unusable_checkpoint_in_one_line(isac_copy, capsys, break_it, message, data_dir):
    checkpoint = isac_copy / "controller" / "checkpoint.pt"
    break_it(checkpoint)
    err = _refused(capsys, ["evaluate", "--run", str(isac_copy)])
    assert str(isac_copy / "controller") in err and message in err, err


def test_evaluate_refuses_a_record_with_an_extra_key_or_a_bad_option(isac_copy, capsys, data_dir):
    _edit_config(isac_copy, lambda c: c["run"].update(colour="red"))
    err = _refused(capsys, ["evaluate", "--run", str(isac_copy)])
    assert f"{isac_copy / 'config.json'}: run has unknown key(s) ['colour']" in err
    _edit_config(isac_copy, lambda c: (c["run"].pop("colour"), c["run"]["options"].update(batch_size=0)))
    assert "run.options: isac: batch_size must be a whole number in [1, 65536], got 0" in _refused(
        capsys, ["evaluate", "--run", str(isac_copy)])


def test_evaluate_refuses_traces_with_a_non_finite_row_and_non_finite_metrics(isac_copy, capsys, data_dir):
    traces = isac_copy / "traces.csv"
    lines = traces.read_text().splitlines()
    cells = lines[200].split(",")
    cells[3] = "nan"
    lines[200] = ",".join(cells)
    traces.write_text("\n".join(lines) + "\n")
    err = _refused(capsys, ["evaluate", "--run", str(isac_copy)])
    assert f"{traces}: data row 199 has net_load_kwh = nan" in err
    metrics = isac_copy / "metrics.json"
    metrics.write_text(metrics.read_text().replace('"cvrmse": ', '"cvrmse": NaN, "was": ', 1))
    assert f"{metrics}: train.cvrmse is nan" in _refused(capsys, ["evaluate", "--run", str(isac_copy)])
    metrics.write_text("{")
    assert f"{metrics}: not valid JSON" in _refused(capsys, ["evaluate", "--run", str(isac_copy)])


@pytest.mark.parametrize("controller, option, message", [
    ("isac", "batch_size=0", "isac: batch_size must be a whole number in [1, 65536], got 0"),
    ("isac", "update_threads=0", "isac: update_threads must be a whole number in [1, 256], got 0"),
    ("isac", 'hidden=["a"]', "isac: hidden must be a list of at most 8 layer widths"),
    ("isac", "hidden=[100000]", "each a whole number in [1, 4096], got [100000]"),
    ("isac", "gamma=1.5", "isac: gamma must be a finite number above 0 and at most 1, got 1.5"),
    ("mappo", "update_threads=0", "mappo: update_threads must be"),
    ("mappo", 'hidden=["a"]', "mappo: hidden must be a list"),
    ("mappo", "minibatch_steps=0", "mappo: minibatch_steps must be a whole number at least 1, got 0"),
    ("hybrid", 'building_options={"batch_size": 0}', "isac: batch_size must be"),
    ("isac", 'observe_loop="yes"', "option observe_loop='yes' is not a valid bool"),
    ("mappo", "observe_loop=1", "option observe_loop=1 is not a valid bool"),
    ("hybrid", 'building_options={"observe_loop": true, "hvac_action": "power"}',
     "isac: observe_loop observes the setpoint loop, which only hvac_action 'setpoint' runs, not 'power'"),
])
def test_learner_options_are_checked_in_one_line_before_any_simulation(tmp_path, capsys, monkeypatch, controller,
                                                                      option, message):
    import coordbench.runner

    def simulation(cfg, spec, controller_cfg, *args):
        coordbench.runner.env_options(controller_cfg)  # what it reads first (a grouped config's building options)
        raise AssertionError(f"{option} was not refused before the simulation")

    monkeypatch.setattr(coordbench.runner, "_derived_data", simulation)  # the first step after the config
    err = _refused(capsys, ["run", "--controller", controller, "--district", "vermont3", "--option", option,
                            "--out", str(tmp_path / "r")])
    assert message in err, err
    assert not (tmp_path / "r").exists()


# -- group 9: nothing left in the temp dir -----------------------------------------------------------


@pytest.fixture()
def short_tmp():
    """A temp dir with a short path: a Unix socket's path (the fork server's) must fit in 107 bytes."""
    import tempfile

    path = Path(tempfile.mkdtemp(prefix="cb-", dir="/tmp" if os.path.isdir("/tmp") else None))
    yield path
    shutil.rmtree(path, ignore_errors=True)


@pytest.mark.parametrize("where", ["short", "long"])
def test_no_multiprocessing_folder_is_left_in_the_temp_dir_after_a_sigkill(tmp_path, short_tmp, where):
    # "long": a temp dir too long for the server's socket path; its folder goes to /tmp instead.
    tmp = short_tmp if where == "short" else tmp_path / ("t" * 60)
    tmp.mkdir(exist_ok=True)
    script = tmp_path / "pool.py"
    script.write_text("import os, time\nfrom coordbench.executors import process_pool\n"
                      "if __name__ == '__main__':\n    with process_pool(1, 1) as pool:\n"
                      "        print(pool.submit(os.getpid).result(), flush=True)\n        time.sleep(300)\n")
    log = tmp_path / "stderr.txt"
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=log.open("w"),
                            env={**os.environ, "TMPDIR": str(tmp)}, cwd=ROOT)
    mine = [Path(d) for d in (tmp, "/tmp")]

    def folders():
        return [p for d in mine for p in d.glob(f"coordbench-mp-{proc.pid}-*")] + list(tmp.glob("pymp-*"))

    try:
        assert proc.stdout.readline().strip().isdigit()  # the pool's worker ran: the fork server is listening
        assert len(folders()) == 1  # its socket folder, named with the leaderboard's pid
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert "fork server failed" not in log.read_text()
    deadline = time.time() + 20
    while folders() and time.time() < deadline:
        time.sleep(0.2)
    assert not folders()


def test_stale_multiprocessing_folders_of_dead_processes_are_removed_at_the_next_start(tmp_path):
    from coordbench.executors import remove_stale_temp_dirs

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale, live, other = (tmp_path / f"coordbench-mp-{dead.pid}-abc", tmp_path / f"coordbench-mp-{os.getppid()}-abc",
                          tmp_path / "pymp-abc")
    for folder in (stale, live, other):
        (folder / "listener").mkdir(parents=True)
    assert remove_stale_temp_dirs(str(tmp_path)) == [str(stale)]
    assert not stale.exists() and live.exists() and other.exists()  # a live process's, or not coordbench's: kept


def test_hybrid_headroom_without_out_leaves_no_temp_folder(tmp_path, monkeypatch, capsys, finished_leaderboard):
    import importlib.util
    import tempfile

    import coordbench.runner

    spec = importlib.util.spec_from_file_location("hybrid_headroom", ROOT / "benchmarks" / "hybrid_headroom.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    done = finished_leaderboard / "runs" / "rbc" / "seed_0"
    monkeypatch.setattr(coordbench.runner, "run", lambda cfg, folder, data_dir=None: shutil.copytree(done, folder))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    monkeypatch.setattr(sys, "argv", ["hybrid_headroom.py", "--district", "vermont3", "--xs", "0.25"])
    script.main()
    assert "| mpc (all heat pumps and batteries) | test |" in capsys.readouterr().out
    assert list(tmp_path.iterdir()) == []


def test_the_checked_metrics_are_the_tables_columns():
    from coordbench.leaderboard import COLUMNS
    from coordbench.results import TABLE_METRICS

    assert {p: tuple(k for _, q, k, _ in COLUMNS if q == p) for p in ("train", "test")} == TABLE_METRICS
