"""`coordbench sweep`: axes parsed and checked, one table over the grid, and a killed sweep that
resumes without recomputing what finished."""

import json
import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest

from coordbench.sweep import grid, parse_axis, point_name, sweep


def test_axes_parse_json_values_and_names():
    a = parse_axis("forecast_errors.load_sigma=0,0.05,0.1")
    assert a.name == "forecast_errors.load_sigma" and a.values == (0, 0.05, 0.1) and a.is_option
    r = parse_axis("reference=constant_mean,event")
    assert r.values == ("constant_mean", "event") and not r.is_option
    assert parse_axis("train_days=3,null").values == (3, None)
    points = grid([r, parse_axis("train_days=1,2")])
    assert len(points) == 4 and point_name(points[1]) == "reference=constant_mean,train_days=2"


@pytest.mark.parametrize("text, match", [("reference", "expected NAME=V1"), ("a b=1", "not a field or option name"),
                                         ("x=1,,2", "an empty value"), ("x=1,1", "repeated"),
                                         ("district=1,2", "must be a name")])
def test_bad_axes_are_refused(text, match):
    with pytest.raises(ValueError, match=match):
        parse_axis(text)


def test_a_bad_point_is_refused_before_anything_runs(tmp_path, data_dir):
    with pytest.raises(ValueError, match="sweep point gian=0.5: controller 'rbc' has no option"):
        sweep(axes=[parse_axis("gian=0.5")], controllers=["rbc"], district="vermont3", out=tmp_path / "s")
    with pytest.raises(ValueError, match="sweep point reference=peak: .*unknown reference"):
        sweep(axes=[parse_axis("reference=event,peak")], controllers=["rbc"], district="vermont3", out=tmp_path / "s")
    assert not (tmp_path / "s").exists()
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="holds files a sweep did not write"):
        sweep(axes=[parse_axis("reference=event")], controllers=["rbc"], district="vermont3", out=tmp_path / "mine")
    assert [p.name for p in (tmp_path / "mine").iterdir()] == ["notes.txt"]


def test_a_killed_sweep_resumes_and_tabulates_every_point(tmp_path, data_dir):
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "coordbench.cli", "sweep", "--axis", "reference=constant_mean,event,ramp",
           "--controllers", "rbc,midpoint", "--district", "vermont3", "--budget", "smoke", "--executor", "serial",
           "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env={**os.environ, "TMPDIR": str(tmp_path)})
    first = out / "points" / "reference=constant_mean" / "results.csv"
    deadline = time.time() + 300
    while not first.exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert first.exists() and not (out / "sweep.csv").exists()
    done = out / "points" / "reference=constant_mean" / "runs" / "midpoint" / "seed_0" / "metrics.json"
    mtime = done.stat().st_mtime_ns
    again = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "TMPDIR": str(tmp_path)})
    assert again.returncode == 0, again.stderr[-2000:]
    assert done.stat().st_mtime_ns == mtime  # the finished point was not recomputed
    table = pd.read_csv(out / "sweep.csv")
    assert list(table.columns[:5]) == ["axis_reference", "point", "n_buildings", "dataset", "controller"]
    assert set(table["n_buildings"]) == {3} and set(table["dataset"]) == {"vt_chittenden_county_neighborhood"}
    assert len(table) == 6 and set(table["axis_reference"]) == {"constant_mean", "event", "ramp"}
    # each point's rows are its leaderboard's rows, and its runs followed its reference
    for ref in ("event", "ramp"):
        lb = pd.read_csv(out / "points" / f"reference={ref}" / "results.csv")
        mine = table[table["axis_reference"] == ref].drop(columns=["axis_reference", "point", "n_buildings", "dataset"]).reset_index(drop=True)
        pd.testing.assert_frame_equal(mine, lb, check_dtype=False)
        config = json.loads((out / "points" / f"reference={ref}" / "runs" / "rbc" / "seed_0" / "config.json").read_text())
        assert config["run"]["reference"] == ref
    # the baseline-following references ask less of an idle-battery controller: midpoint's NMBE moves
    nmbe = table[table.controller == "midpoint"].set_index("axis_reference")["test_nmbe_mean"]
    assert nmbe["event"] != nmbe["constant_mean"]
    assert {f"sweep_{m}.png" for m in ("nmbe", "cvrmse", "exceedance", "discomfort", "return")} <= \
        {p.name for p in (out / "figures").iterdir()}
    assert "| reference | controller | seeds |" in (out / "sweep.md").read_text()
    # a committed sweep (its hidden marker not in git) is still the sweep's own folder
    (out / ".coordbench-sweep").unlink()
    again = subprocess.run(cmd + ["--no-figures"], capture_output=True, text=True)
    assert again.returncode == 0, again.stderr[-2000:]
    assert done.stat().st_mtime_ns == mtime


def test_a_district_sweep_tabulates_each_districts_size_and_dataset(tmp_path, data_dir):
    # metrics against N: the table says each point's houses and dataset; the figures draw against N
    out = tmp_path / "size"
    table = sweep(axes=[parse_axis("district=vermont3,california3")], controllers=["midpoint"], out=out,
                  budget="smoke", executor="serial")
    assert table["n_buildings"].tolist() == [3, 3]
    assert table["dataset"].tolist() == ["vt_chittenden_county_neighborhood", "ca_alameda_county_neighborhood"]
    # two climates, two rows of their own: California's winter is milder than Vermont's
    nmbe = table.set_index("axis_district")["test_nmbe_mean"]
    assert nmbe["vermont3"] != nmbe["california3"]
    assert (out / "figures" / "sweep_discomfort.png").is_file()


def test_the_frontier_sweeps_a_tracking_weight_and_overlays_the_leaderboard(tmp_path, data_dir, finished_leaderboard):
    """The yardstick's search scores its grid with `search_w_track`; the frontier figure draws a
    sweep's curve, another sweep's and a leaderboard's points."""
    from coordbench.results import read_json

    const = sweep(axes=[parse_axis("search_w_track=0.0,2.0")], controllers=["constant_setpoint"], district="vermont3",
                  budget="smoke", out=tmp_path / "const", executor="serial", progress=False)
    searches = [read_json(tmp_path / "const" / "points" / f"search_w_track={w}" / "runs" / "constant_setpoint" /
                          "seed_0" / "controller" / "setpoint_search.json") for w in ("0.0", "2.0")]
    assert [s["reward"]["w_track"] for s in searches] == [0.0, 2.0]
    tracking = [[g["return_tracking"] for g in s["grid"]] for s in searches]
    assert all(t == 0.0 for t in tracking[0]) and all(t < 0 for t in tracking[1])
    # with no tracking weight, comfort alone chooses (a setpoint inside the band's comfortable part)
    assert searches[0]["setpoint_c"] >= searches[1]["setpoint_c"]
    # the table's return is the protocol's either way: a tracking part even where the search had none
    assert (const["train_return_tracking_mean"] < 0).all()
    with pytest.raises(FileNotFoundError, match="--overlay .*: no sweep.csv or results.csv"):
        sweep(axes=[parse_axis("weights.w_track=0.5")], controllers=["mpc"], district="vermont3",
              out=tmp_path / "mpc", overlays=[tmp_path / "nowhere"])
    sweep(axes=[parse_axis("weights.w_track=0.25,1.0")], controllers=["mpc"], district="vermont3", budget="smoke",
          out=tmp_path / "mpc", executor="serial", progress=False, overlays=[tmp_path / "const", finished_leaderboard])
    assert (tmp_path / "mpc" / "figures" / "sweep_frontier.png").stat().st_size > 10_000


def test_a_sweep_trains_a_learners_seeds_together(tmp_path, tiny_budget, data_dir):
    """`sweep --seeds-together` hands the flag to every point's leaderboard: each seed's run says it
    was trained with the other, and the two seeds are two trainings."""
    from coordbench.cli import main
    from coordbench.results import read_run

    tiny_budget(2)
    out = tmp_path / "s"
    assert main(["sweep", "--axis", "reference=constant_mean", "--controllers", "isac", "--seeds", "2",
                 "--seeds-together", "--district", "vermont3", "--budget", "tiny", "--executor", "serial",
                 "--no-figures", "--out", str(out)]) == 0
    runs = [read_run(out / "points" / "reference=constant_mean" / "runs" / "isac" / f"seed_{s}") for s in (0, 1)]
    assert [r.config["training"] for r in runs] == [{"trained_with_seeds": [0, 1]}] * 2
    assert runs[0].metrics["test"]["cvrmse"] != runs[1].metrics["test"]["cvrmse"]
