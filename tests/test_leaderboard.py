"""The leaderboard end to end: every registered controller over two seeds with table, figures and
report; local pool vs Ray; failures; a pip-installed example plugin joining the table."""

import json
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from coordbench import registry
from coordbench.executors import RunFailed, execute
from coordbench.figures import FIGURES, load_traces
from coordbench.leaderboard import leaderboard, run_dir
from coordbench.results import read_run
from coordbench.runner import RunConfig, evaluate

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "cem_plugin"


def test_smoke_leaderboard_two_seeds_writes_table_every_figure_and_report(tmp_path, data_dir, tiny_budget):
    # The table, figures and report of every controller over two seeds. The learners train 4
    # vermont3 episodes, in this process: their learning is checked at the smoke budget in
    # test_learners.py, and the pool's runs equal the serial ones (test_local_pool_and_ray...).
    out = tmp_path / "lb"
    table = leaderboard(district="vermont3", seeds=2, budget=tiny_budget(4), out=out, progress=False, executor="serial")
    expected = {n for n, s in registry.controllers().items() if s.in_leaderboard}
    assert set(table.controller) == expected and (table.seeds == 2).all()
    # Every cell is the mean over the seeds' recorded metrics; fixed controllers repeat exactly.
    for _, row in table.iterrows():
        runs = [read_run(run_dir(out, row.controller, s)) for s in (0, 1)]
        assert [r.config["run"]["seed"] for r in runs] == [0, 1]
        cvrmse = [r.metrics["test"]["cvrmse"] for r in runs]
        assert row.test_cvrmse_mean == pytest.approx(np.mean(cvrmse), rel=1e-12)
        if not registry.get(row.controller).learns:
            assert row.test_cvrmse_std == 0.0
    assert table.set_index("controller").loc["rbc", "test_sv_med_mean"] == 0.0
    saved = json.loads((out / "results.json").read_text())
    assert {r["controller"] for r in saved["rows"]} == expected
    assert pd.read_csv(out / "results.csv").shape[0] == len(expected)
    for key in FIGURES:
        png = out / "figures" / f"{key}.png"
        assert png.read_bytes()[:8] == PNG_MAGIC and png.stat().st_size > 10_000, key
    report = (out / "report.md").read_text()
    assert (out / "results.md").read_text().split("\n", 2)[2].strip() in report
    assert all(f"(figures/{key}.png)" in report for key in FIGURES)
    # The plotted district load is the seed mean of the recorded traces.
    mpc = {t.name: t for t in load_traces(out, "vermont3", ["mpc"])}["mpc"]
    loads = [read_run(run_dir(out, "mpc", s)).traces.query("period == 'test'").groupby("step").net_load_kwh.sum()
             for s in (0, 1)]
    np.testing.assert_allclose(mpc.net.sum(axis=1), np.mean(loads, axis=0), rtol=1e-9)


def test_local_pool_and_ray_give_identical_tables(tmp_path, data_dir):
    names = ["baseline", "rbc", "battery_mpc"]  # fixed, and a model-based one
    tables = {ex: leaderboard(district="vermont3", controllers=names, seeds=2, budget="smoke", out=tmp_path / ex,
                              progress=False, executor=ex, workers=2, figures=False)
              for ex in ("process", "ray", "serial")}
    for ex in ("ray", "serial"):
        pd.testing.assert_frame_equal(tables["process"], tables[ex], check_exact=True)
        assert (tmp_path / ex / "results.csv").read_text() == (tmp_path / "process" / "results.csv").read_text()
    # Not just equal tables: the same per-step traces.
    for name in ("rbc", "battery_mpc"):
        pd.testing.assert_frame_equal(read_run(run_dir(tmp_path / "process", name, 1)).traces,
                                      read_run(run_dir(tmp_path / "ray", name, 1)).traces, check_exact=True)


def test_pool_workers_see_the_environment_the_pool_started_in(monkeypatch):
    # Workers fork from one fork server per process, started with the first pool's environment;
    # each pool's workers still see the variables (data and cache folders) of its own start.
    import os

    from coordbench.executors import process_pool

    for value in ("first", "second"):
        monkeypatch.setenv("COORDBENCH_CACHE_DIR", value)
        with process_pool(1, 1) as pool:
            assert pool.submit(os.getenv, "COORDBENCH_CACHE_DIR").result() == value
            assert pool.submit(os.getenv, "COORDBENCH_MAX_THREADS").result() == "1"


def test_a_fork_server_that_found_another_coordbench_is_not_used(monkeypatch, caplog):
    # The fork server imports coordbench before it forks; if it found another copy than this
    # process runs (a folder of that name where it started), the pool's workers are spawned.
    import os

    import coordbench.executors as executors

    monkeypatch.setattr(executors, "_start_method", None)
    monkeypatch.setattr(executors, "__file__", "/elsewhere/coordbench/executors.py")
    with executors.process_pool(1, 1) as pool:
        assert pool._mp_context.get_start_method() == "spawn"
        assert pool.submit(os.getenv, "COORDBENCH_MAX_THREADS").result() == "1"
    assert "pool workers are spawned" in caplog.text
    monkeypatch.undo()  # this coordbench again: the fork server's workers run it
    assert executors._pool_start_method() == "forkserver"


def test_a_failing_run_does_not_stop_the_others(tmp_path, data_dir):
    good = (RunConfig(controller="rbc", district="vermont3"), tmp_path / "good")
    bad = (RunConfig(controller="rbc", district="vermont3", options={"gain": float("nan")}), tmp_path / "bad")
    with pytest.raises(RunFailed, match=r"1 of 2 runs failed \(rbc seed 0"):
        execute([bad, good], executor="process", workers=2)
    assert read_run(tmp_path / "good").metrics["test"]["steps"] == 48
    assert not (tmp_path / "bad").exists()


def test_finished_runs_are_not_reused_for_another_budget(tmp_path, data_dir):
    leaderboard(district="vermont3", controllers=["baseline"], budget="smoke", out=tmp_path, progress=False,
                figures=False)
    with pytest.raises(ValueError, match="budget='smoke'.*use another --out"):
        leaderboard(district="vermont3", controllers=["baseline"], budget="quick", out=tmp_path, progress=False,
                    figures=False)


def test_example_plugin_installs_and_joins_the_leaderboard(tmp_path, monkeypatch, data_dir):
    src = tmp_path / "src"
    shutil.copytree(EXAMPLE, src, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                    "--target", str(site), str(src)], check=True)
    monkeypatch.syspath_prepend(str(site))  # what installing into the environment does
    spec = registry.get("cem")
    assert spec.learns and spec.in_leaderboard
    out = tmp_path / "lb"
    table = leaderboard(district="vermont3", controllers=["rbc", "cem"], seeds=1, budget="smoke", out=out,
                        progress=False, workers=2)  # the pool's spawned workers find the plugin too
    assert sorted(table.controller) == ["cem", "rbc"]
    run = run_dir(out, "cem", 0)
    # It trained through coordbench's shared loop: one record per episode, with the frozen policy's
    # scores every 10 episodes and CEM's own generation statistics as its "losses".
    history = json.loads((run / "controller" / "training.json").read_text())
    assert [h["episode"] for h in history] == list(range(20))
    assert [h["episode"] for h in history if "jan_exceedance_pct" in h] == [9, 19]
    generations = json.loads((run / "controller" / "generations.json").read_text())
    assert len(generations) == 20 * 2 // 8  # 20 two-day episodes, 8 days a generation
    assert history[-1]["best_day_return"] == generations[-1]["best_day_return"]
    assert (run / "training" / "training.csv").is_file()
    # The frozen policy is what was saved: reloading it reproduces the test metrics.
    again = evaluate(run)
    assert again["cvrmse"] == pytest.approx(read_run(run).metrics["test"]["cvrmse"], rel=1e-9)


def _children(pid: int) -> list[int]:
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_text()
    except OSError:
        return ""


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_pool_workers_exit_when_the_leaderboard_is_killed(tmp_path, data_dir):
    import os
    import signal
    import time

    cmd = [sys.executable, "-m", "coordbench.cli", "leaderboard", "--district", "vermont3", "--controllers",
           "mpc,battery_mpc", "--seeds", "2", "--workers", "2", "--out", str(tmp_path / "lb")]
    # TMPDIR: the killed leaderboard cannot remove its fork server's socket folder; it goes here
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env={**os.environ, "TMPDIR": str(tmp_path)})
    deadline, servers, workers = time.time() + 120, [], []
    while len(workers) < 2 and proc.poll() is None and time.time() < deadline:
        time.sleep(0.2)
        # the pool's workers, forked by the leaderboard's fork server (beside it, a resource tracker)
        servers = [p for p in _children(proc.pid) if "forkserver" in _cmdline(p)]
        workers = [w for s in servers for w in _children(s)]
    assert len(servers) == 1 and len(workers) >= 2, "the pool never started"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.time() + 10
    while any(_alive(p) for p in workers + servers) and time.time() < deadline:
        time.sleep(0.2)
    assert not any(_alive(p) for p in workers + servers)


def test_table_holds_only_the_leaderboards_seeds_and_budget_and_lists_the_rest(tmp_path, data_dir):
    out = tmp_path / "lb"
    leaderboard(district="vermont3", controllers=["baseline"], seeds=2, budget="smoke", out=out, progress=False,
                executor="serial", figures=False)
    table = leaderboard(district="vermont3", controllers=["baseline"], seeds=1, budget="smoke", out=out,
                        progress=False, executor="serial", figures=False)
    assert table.seeds.tolist() == [1]  # seed_1 is on disk, but outside --seeds 1
    md = (out / "results.md").read_text()
    assert "| baseline | 1 |" in md and "- `baseline/seed_1`: budget smoke, seed 1" in md
    # A quick-budget run put among the smoke ones is not averaged into a smoke table either.
    leaderboard(district="vermont3", controllers=["baseline"], seeds=2, budget="quick", out=tmp_path / "q",
                progress=False, executor="serial", figures=False)
    shutil.rmtree(out / "runs" / "baseline" / "seed_1")
    shutil.copytree(tmp_path / "q" / "runs" / "baseline" / "seed_1", out / "runs" / "baseline" / "seed_1")
    from coordbench.leaderboard import build_table

    assert build_table(out, "vermont3", budget="smoke", seeds=2).seeds.tolist() == [1]
    assert build_table(out, "vermont3", budget="quick", seeds=2).seeds.tolist() == [1]


def _runs_row(out, controller: str) -> str:
    """The controller's row of report.md's Runs table (provenance: budget, hvac, code, machine)."""
    lines = (out / "report.md").read_text().splitlines()
    return next(ln for ln in lines if ln.startswith(f"| {controller} | 1 | smoke"))


def test_table_only_runs_nothing_and_counts_each_rows_finished_seeds(tmp_path, data_dir):
    # A study finished across sessions: its table is built from what is on disk, each row saying how
    # many of the seeds asked for it holds, and no missing run is started.
    out = tmp_path / "lb"
    leaderboard(district="vermont3", controllers=["baseline", "rbc"], seeds=2, budget="smoke", out=out,
                progress=False, executor="serial")
    drawn = (out / "figures" / "district_load.png").read_bytes()
    shutil.rmtree(out / "runs" / "rbc" / "seed_1")
    # A committed study's run keeps its records but not its traces: the table still counts it.
    (out / "runs" / "baseline" / "seed_1" / "traces.csv").unlink()
    table = leaderboard(district="vermont3", controllers=["baseline", "rbc", "midpoint"], seeds=3, budget="smoke",
                        out=out, progress=False, executor="serial", table_only=True)
    assert dict(zip(table.controller, table.seeds)) == {"baseline": 2, "rbc": 1}
    assert sorted(p.parent.name + "/" + p.name for p in (out / "runs").glob("*/seed_*")) == [
        "baseline/seed_0", "baseline/seed_1", "rbc/seed_0"]
    assert "| rbc | 1 |" in (out / "results.md").read_text()
    # Figures of some seeds under a table of others are not drawn: the earlier build's stay, and say so.
    assert (out / "figures" / "district_load.png").read_bytes() == drawn
    report = (out / "report.md").read_text()
    assert "not redrawn: 1 run(s) of the table hold no `traces.csv` here (baseline seed 1;" in report
    assert "(an earlier build: its title says its seeds)](figures/district_load.png)" in report
    with pytest.raises(FileNotFoundError, match="no finished vermont3 runs of midpoint under"):
        leaderboard(district="vermont3", controllers=["midpoint"], seeds=1, budget="smoke", out=out,
                    progress=False, executor="serial", figures=False, table_only=True)
    # A variant (registered, not a leaderboard row) finished beside them: naming no controllers,
    # the table is of every controller finished under out.
    @dataclass(frozen=True, kw_only=True)
    class Variant(registry.get("midpoint").config_cls):
        """The midpoint controller, registered as a variant for this test."""

    registry.register("midpoint_variant_test", learns=False, drives=("building", "central"), in_leaderboard=False)(
        Variant)
    try:
        leaderboard(district="vermont3", controllers=["midpoint_variant_test"], seeds=1, budget="smoke", out=out,
                    progress=False, executor="serial", figures=False)
        table = leaderboard(district="vermont3", seeds=3, budget="smoke", out=out, progress=False,
                            executor="serial", table_only=True)
        assert dict(zip(table.controller, table.seeds)) == {"baseline": 2, "rbc": 1, "midpoint_variant_test": 1}
        row = _runs_row(out, "midpoint_variant_test")
        assert row.startswith("| midpoint_variant_test | 1 | smoke (960) | setpoint |")
        assert row.endswith(f" ({torch.backends.cpu.get_cpu_capability()}) |")  # the machine it ran on
        # A finished run recorded under another default (here the hvac meaning before it changed) is
        # stale: never reused as this code's run, still tabulated as recorded, and the report says how.
        record = out / "runs" / "midpoint_variant_test" / "seed_0" / "config.json"
        config = json.loads(record.read_text())
        # A setting added to the code since (here the reward's tracking credit) is absent from an
        # older record: at its default the run is still this code's, and reused.
        del config["env_options"]["tracking_credit"]
        record.write_text(json.dumps(config))
        metrics = (record.parent / "metrics.json").read_text()
        leaderboard(district="vermont3", controllers=["midpoint_variant_test"], seeds=1, budget="smoke", out=out,
                    progress=False, executor="serial", figures=False)
        assert (record.parent / "metrics.json").read_text() == metrics and "tracking_credit" not in record.read_text()
        config["env_options"]["hvac_action"] = "heating_curve"
        del config["machine"]  # as recorded before runs named their machine
        record.write_text(json.dumps(config))
        with pytest.raises(ValueError, match=r"recorded with hvac_action='heating_curve' \(now 'setpoint'\)"):
            leaderboard(district="vermont3", controllers=["midpoint_variant_test"], seeds=1, budget="smoke", out=out,
                        progress=False, executor="serial", figures=False)
        leaderboard(district="vermont3", seeds=3, budget="smoke", out=out, progress=False, executor="serial",
                    table_only=True)
        row = _runs_row(out, "midpoint_variant_test")
        assert row.startswith("| midpoint_variant_test | 1 | smoke (960) | heating_curve |") and row.endswith(" | - |")
    finally:
        registry._REGISTRY.pop("midpoint_variant_test")


def test_leaderboard_takes_a_district_file_path(tmp_path, data_dir):
    from coordbench.envs.district import DISTRICTS_DIR

    path = tmp_path / "my_district.yaml"
    path.write_text((DISTRICTS_DIR / "vermont3.yaml").read_text())
    table = leaderboard(district=str(path), controllers=["baseline", "rbc"], seeds=1, budget="smoke",
                        out=tmp_path / "lb", progress=False, executor="serial")
    assert sorted(table.controller) == ["baseline", "rbc"]
    assert (tmp_path / "lb" / "report.md").read_text().startswith("# coordbench report: vermont3")


def test_a_failed_yardstick_says_what_it_stopped(tmp_path, monkeypatch, data_dir):
    from coordbench.agents import rbc

    def broken(self, observations, infos=None):
        raise RuntimeError("sensor fault")

    monkeypatch.setattr(rbc.RBC, "act", broken)
    with pytest.raises(RunFailed, match=r"the RBC yardstick run failed \(rbc seed 0: RuntimeError: sensor fault\); "
                                        r"1 other run\(s\) were not started"):
        leaderboard(district="vermont3", controllers=["rbc", "baseline"], budget="smoke", out=tmp_path / "lb",
                    progress=False, executor="serial", figures=False)
    assert not list((tmp_path / "lb").rglob("metrics.json"))  # no run folder written


def test_one_leaderboard_at_a_time_per_out(tmp_path, data_dir):
    import fcntl

    out = tmp_path / "lb"
    out.mkdir()
    with open(out / ".leaderboard.lock", "a+") as held:  # as another live leaderboard holds it
        fcntl.flock(held, fcntl.LOCK_EX)
        held.write("12345")
        held.flush()
        with pytest.raises(ValueError, match=r"another leaderboard \(pid 12345\) is writing"):
            leaderboard(district="vermont3", controllers=["baseline"], budget="smoke", out=out, progress=False,
                        figures=False)
        assert not (out / "runs").exists()
    table = leaderboard(district="vermont3", controllers=["baseline"], budget="smoke", out=out, progress=False,
                        figures=False)  # released: the next one runs
    assert table.controller.tolist() == ["baseline"]


def test_pool_gets_learners_first_then_model_based_then_model_free(tmp_path, data_dir, monkeypatch):
    # The order decides the wall time: the long runs must not wait behind the short ones.
    import coordbench.leaderboard as lb

    batches = []
    monkeypatch.setattr(lb, "execute", lambda jobs, **kw: batches.append([job[0].controller for job in jobs]))
    with pytest.raises(FileNotFoundError, match="no finished vermont3 runs"):  # nothing ran
        leaderboard(district="vermont3", controllers=["midpoint", "mpc", "baseline", "isac", "rbc", "battery_mpc",
                                                      "mappo"], budget="smoke", out=tmp_path, data_dir=data_dir,
                    figures=False, executor="serial")
    assert batches == [["rbc"], ["isac", "mappo", "mpc", "battery_mpc", "midpoint", "baseline"]]


def test_cold_caches_filled_side_by_side_hold_what_a_serial_leaderboard_computes(tmp_path, monkeypatch, data_dir):
    """On a cold cache a local pool computes the baselines and the heating-curve calibration in
    processes of their own, beside the RBC yardstick: the cache entries and the table are those
    of a leaderboard that computes them one after the other."""
    import json

    import numpy as np

    import coordbench.executors as executors

    executors._pool_start_method()  # the once-per-process fork-server probe (a pool of 1), if not done yet
    pools = []

    class Recorded(executors.ProcessPoolExecutor):
        def __init__(self, workers, **kw):
            pools.append(workers)
            super().__init__(workers, **kw)

    monkeypatch.setattr(executors, "ProcessPoolExecutor", Recorded)
    tables = {}
    for ex in ("process", "serial"):
        monkeypatch.setenv("COORDBENCH_CACHE_DIR", str(tmp_path / f"cache-{ex}"))
        tables[ex] = leaderboard(district="vermont3", controllers=["rbc", "midpoint"], budget="smoke",
                                 out=tmp_path / ex, progress=False, executor=ex, workers=2, figures=False)
    assert pools == [3]  # both baselines and the calibration, a process each; the serial one made none
    pd.testing.assert_frame_equal(tables["process"], tables["serial"], check_exact=True)
    entries = {ex: sorted(p.name for p in (tmp_path / f"cache-{ex}").iterdir()) for ex in tables}
    assert entries["process"] == entries["serial"]
    assert sum(n.startswith(("baseline_", "design_load_")) for n in entries["serial"]) == 3
    for name in entries["serial"]:
        a, b = (tmp_path / f"cache-{ex}" / name for ex in ("process", "serial"))
        if name.endswith(".lock"):  # an entry's (empty) lock file, made where it was computed
            assert a.stat().st_size == b.stat().st_size == 0
        elif name.endswith(".npz"):
            with np.load(a) as fa, np.load(b) as fb:
                assert sorted(fa) == sorted(fb) and all(np.array_equal(fa[k], fb[k]) for k in fa), name
        elif name.endswith(".json"):
            assert json.loads(a.read_text()) == json.loads(b.read_text()), name
        else:
            assert np.array_equal(np.load(a), np.load(b)), name
