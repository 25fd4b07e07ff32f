"""The RBC's rules, and the runner's run folder and leaderboard built from disk."""

import json

import numpy as np
import pandas as pd
import pytest

from coordbench import metrics, registry
from coordbench.agents.rbc import RBCConfig, hour_label
from coordbench.envs import OBS_INDEX
from coordbench.leaderboard import build_table, leaderboard
from coordbench.results import read_run
from coordbench.runner import RunConfig, run


def test_hour_label_roundtrip():
    for h in range(1, 25):
        obs = np.zeros(len(OBS_INDEX), np.float32)
        obs[OBS_INDEX["hour_sin"]], obs[OBS_INDEX["hour_cos"]] = np.sin(2 * np.pi * h / 24), np.cos(2 * np.pi * h / 24)
        assert hour_label(obs) == h


def test_rbc_rules(env3):
    rbc = RBCConfig().build(env3)
    cap = env3.battery_capacity_kwh
    np.testing.assert_allclose(rbc.battery(24) * env3.battery_nominal_kw, cap / 10)  # 23:00-24:00 charges
    np.testing.assert_allclose(rbc.battery(8) * env3.battery_nominal_kw, cap / 10)
    np.testing.assert_allclose(rbc.battery(15) * env3.battery_nominal_kw, -cap / 7)
    assert np.all(rbc.battery(9) == 0) and np.all(rbc.battery(22) == 0)
    # a_ff = 0.7 * (20 - T_out) / 40: 0.35 at 0 C; ON x1.3, OFF x0.7; hysteresis in between
    t_out = np.zeros(3)
    np.testing.assert_allclose(rbc.hvac(np.array([19.0, 25.0, 21.0]), t_out), [0.455, 0.245, 0.455])
    np.testing.assert_allclose(rbc.hvac(np.array([21.0, 23.0, 23.5]), t_out), [0.455, 0.245, 0.455])
    np.testing.assert_allclose(rbc.hvac(np.array([24.5, 19.5, 24.5]), t_out), [0.245, 0.455, 0.245])
    assert RBCConfig().feed_forward(np.array([-40.0, 25.0])).tolist() == [1.0, 0.0]


def test_rbc_run_folder_and_metrics_recomputed_from_traces(tmp_path, data_dir):
    out = tmp_path / "rbc"
    m = run(RunConfig(controller="rbc", district="vermont3", seed=0), out)
    r = read_run(out)
    assert r.config["run"]["controller"] == "rbc" and r.config["run"]["seed"] == 0 and r.config["code_version"]
    import torch  # the run names the machine that computed it: CPU, torch's kernels, versions

    assert r.config["machine"]["torch_cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    assert r.config["machine"]["torch"] == torch.__version__ and r.config["machine"]["cpu"]
    tr = r.traces
    for col in ("period", "step", "building", "net_load_kwh", "indoor_temp_c", "hvac_kwh", "battery_kwh", "soc",
                "reference_kwh"):
        assert col in tr.columns
    assert len(tr) == 2 * 48 * 3
    test = tr[tr.period == "test"]
    load = test.pivot(index="step", columns="building", values="net_load_kwh").to_numpy()
    temp = test.pivot(index="step", columns="building", values="indoor_temp_c").to_numpy()
    ref = test.groupby("step").reference_kwh.first().to_numpy()
    assert m["test"]["cvrmse"] == pytest.approx(metrics.cvrmse_pct(load.sum(1), ref), rel=1e-4)
    assert m["test"]["exceedance_pct"] == pytest.approx(metrics.exceedance_pct(temp, (20, 24)).mean())
    assert m["test"]["sv_med_kwh"] == 0.0  # the RBC is its own spatial yardstick
    assert json.loads((out / "metrics.json").read_text())["train"]["nmbe"] == m["train"]["nmbe"]
    # The RBC keeps the houses far more comfortable than the baseline's 17-18 C thermostat.
    base = run(RunConfig(controller="baseline", district="vermont3"), tmp_path / "base")
    assert m["test"]["discomfort_kh"] < 0.5 * base["test"]["discomfort_kh"]
    assert base["test"]["nmbe"] == pytest.approx(0.0, abs=1e-4)  # r_k is the baseline's own mean


def test_leaderboard_resumes_from_disk(tmp_path, data_dir):
    out = tmp_path / "lb"
    table = leaderboard(district="vermont3", controllers=["baseline", "rbc"], seeds=1, out=out, progress=False)
    assert list(table.controller) == ["baseline", "rbc"]
    mtime = (out / "runs" / "rbc" / "seed_0" / "metrics.json").stat().st_mtime_ns
    again = leaderboard(district="vermont3", controllers=["baseline", "rbc"], seeds=1, out=out, progress=False)
    assert (out / "runs" / "rbc" / "seed_0" / "metrics.json").stat().st_mtime_ns == mtime  # not recomputed
    pd.testing.assert_frame_equal(table, again)
    md = (out / "results.md").read_text()
    assert "| rbc | 1 |" in md and "NMBE test [%]" in md
    csv = pd.read_csv(out / "results.csv")
    assert csv.loc[csv.controller == "rbc", "test_cvrmse_mean"].item() == pytest.approx(
        read_run(out / "runs" / "rbc" / "seed_0").metrics["test"]["cvrmse"])
    js = json.loads((out / "results.json").read_text())
    rbc_row = next(r for r in js["rows"] if r["controller"] == "rbc")
    assert rbc_row["test_cvrmse"]["mean"] == pytest.approx(csv.loc[csv.controller == "rbc", "test_cvrmse_mean"].item())
    # one seed: no sample std and no interval, rather than a std of 0 that claims a spread was measured
    assert rbc_row["test_cvrmse"]["std"] is None and rbc_row["test_cvrmse"]["ci95"] is None and rbc_row["seeds"] == 1
    # a half-written folder (no metrics.json) is never read into the table
    (out / "runs" / "rbc" / "seed_1").mkdir()
    assert len(build_table(out, "vermont3")) == 2


def test_registry_lists_flags_and_suggests_close_names():
    names = registry.controllers()
    assert {"baseline", "rbc"} <= set(names)
    assert names["baseline"].flags()["passive"] is True
    with pytest.raises(KeyError, match="did you mean rbc"):
        registry.get("rcb")
    with pytest.raises(ValueError, match="no option"):
        registry.get("rbc").make_config({"gian": 0.1})


def test_killed_leaderboard_resumes_without_recomputing_and_gives_the_same_table(tmp_path, data_dir):
    import os
    import signal
    import subprocess
    import sys
    import time

    names = "rbc,baseline,mpc"
    cmd = [sys.executable, "-m", "coordbench.cli", "leaderboard", "--district", "vermont3", "--controllers", names,
           "--budget", "smoke"]
    killed = tmp_path / "killed"
    # TMPDIR: the killed leaderboard cannot remove its fork server's socket folder; it goes here
    proc = subprocess.Popen(cmd + ["--out", str(killed)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env={**os.environ, "TMPDIR": str(tmp_path)})
    first = killed / "runs" / "rbc" / "seed_0" / "metrics.json"
    deadline = time.time() + 300
    while not first.exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)  # no chance to clean up: only atomic writes protect the folder
    proc.wait()
    assert first.exists() and not (killed / "results.md").exists()
    mtime = first.stat().st_mtime_ns
    resumed = leaderboard(district="vermont3", controllers=names.split(","), seeds=1, budget="smoke", out=killed,
                          progress=False, figures=False, workers=1)
    assert first.stat().st_mtime_ns == mtime  # the finished run was not recomputed
    whole = leaderboard(district="vermont3", controllers=names.split(","), seeds=1, budget="smoke",
                        out=tmp_path / "whole", progress=False, figures=False, workers=1)
    pd.testing.assert_frame_equal(resumed, whole)
    assert not list((killed / "runs").glob("*/.*tmp-*"))  # no half-written folder is left to be read


def test_code_version_is_dirty_for_code_changes_not_for_a_committed_studys_tables(tmp_path):
    import subprocess

    from coordbench.results import code_version

    def git(*args):
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True)

    (tmp_path / "coordbench").mkdir()
    (tmp_path / "coordbench" / "metrics.py").write_text("A = 1\n")
    (tmp_path / "benchmarks" / "study" / "v").mkdir(parents=True)
    (tmp_path / "benchmarks" / "study" / "v" / "results.md").write_text("| row |\n")
    git("init", "-q")
    git("add", "-A")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "1")
    head = code_version(tmp_path)
    assert len(head) == 40 and not head.endswith("-dirty")
    (tmp_path / "benchmarks" / "study" / "v" / "results.md").write_text("| row | rebuilt |\n")  # a leaderboard's table
    (tmp_path / "benchmarks" / "study" / "v" / "seed_1.json").write_text("{}")  # a new, untracked run record
    assert code_version(tmp_path) == head
    (tmp_path / "coordbench" / "metrics.py").write_text("A = 2\n")
    assert code_version(tmp_path) == head + "-dirty"
