"""The six reference signals (envs/reference.py): each shape on a hand-worked baseline, their
parameters checked, and a district's `reference:` and `--reference` reaching the env and the run."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from coordbench.envs.district import DistrictConfigError, load_district
from coordbench.envs.parallel_env import DistrictParallelEnv
from coordbench.envs.reference import (REFERENCES, ConstantMeanReference, DailyMeanReference, EventReference,
                                       PeakShaveReference, RampReference, RegulationReference, describe,
                                       make_reference, reference_spec)
from coordbench.envs.uncontrolled import BaselineRun

# Two days of two houses: district load y_k = 10 + k on day 0, 100 + (k - 24) on day 1 (kWh).
K = 48
Y = np.concatenate([10.0 + np.arange(24), 100.0 + np.arange(24)])
BASELINE = BaselineRun(traces={"net_load_kwh": np.column_stack([0.25 * Y, 0.75 * Y])})


def test_constant_mean_is_the_period_mean():
    assert np.allclose(ConstantMeanReference().values(BASELINE), Y.mean())


def test_daily_mean_is_each_days_mean():
    r = DailyMeanReference().values(BASELINE)
    assert np.allclose(r[:24], 21.5) and np.allclose(r[24:], 111.5)  # 10..33 and 100..123
    part = BaselineRun(traces={"net_load_kwh": BASELINE.traces["net_load_kwh"][:30]})  # a last day of 6 steps
    assert np.allclose(DailyMeanReference().values(part)[24:], 102.5)


def test_peak_shave_caps_at_the_quantile():
    r = PeakShaveReference(quantile=0.5).values(BASELINE)
    cap = np.quantile(Y, 0.5)  # (33 + 100) / 2
    assert cap == 66.5 and np.allclose(r, np.minimum(Y, cap))


def test_event_sheds_depth_in_the_window_of_the_highest_load_days():
    ref = EventReference(depth=0.25, start_hour=17, end_hour=20, n_days=1)
    assert ref.event_days(BASELINE) == (1,)  # day 1's load is the higher
    r = ref.values(BASELINE)
    expected = Y.copy()
    expected[24 + 17:24 + 20] *= 0.75  # hours 17, 18 and 19 of day 1
    assert np.allclose(r, expected)
    explicit = EventReference(depth=1.0, start_hour=0, end_hour=2, days=[0]).values(BASELINE)
    assert np.allclose(explicit[:2], 0.0) and np.allclose(explicit[2:], Y[2:])
    with pytest.raises(ValueError, match="outside the period's 2 days"):
        EventReference(days=[5]).values(BASELINE)


def test_ramp_rises_holds_and_returns_every_day():
    r = RampReference(size=0.3, start_hour=6, duration_h=3, hold_h=2).values(BASELINE)
    step = 0.3 * Y.mean()
    up = np.zeros(24)
    up[6:9] = [1 / 3, 2 / 3, 1.0]  # the first ramp hour already one step up
    up[9:11] = 1.0  # held for two hours, back to the baseline from 11:00
    assert np.allclose(r, Y + step * np.tile(up, 2))
    down = RampReference(size=-0.1, start_hour=0, duration_h=1, hold_h=0).values(BASELINE)
    assert np.allclose(down - Y, np.tile(np.r_[-0.1 * Y.mean(), np.zeros(23)], 2))


def test_regulation_is_zero_mean_band_limited_seeded_and_peaks_at_its_amplitude():
    ref = RegulationReference(amplitude=0.1, min_period_h=6, max_period_h=12, seed=3)
    s = ref.values(BASELINE) - Y
    assert abs(s.mean()) < 1e-9 and np.isclose(np.abs(s).max(), 0.1 * Y.mean())
    # every component's period is at least 6 h, so neighbouring hours move together (each
    # sinusoid's lag-1 autocorrelation is cos(2 pi / P) >= 0.5)
    assert np.corrcoef(s[:-1], s[1:])[0, 1] > 0.4
    fast = RegulationReference(amplitude=0.1, min_period_h=2, max_period_h=2.2, seed=3).values(BASELINE) - Y
    assert np.corrcoef(fast[:-1], fast[1:])[0, 1] < -0.5  # a 2-hour period alternates hour to hour
    assert np.array_equal(ref.values(BASELINE), ref.values(BASELINE))
    assert not np.allclose(RegulationReference(seed=4).values(BASELINE), RegulationReference(seed=3).values(BASELINE))


@pytest.mark.parametrize("spec, match", [
    ("daily", "unknown reference 'daily'"),
    ({"name": "event", "dept": 0.2}, "has no parameter.*dept.*its parameters: depth"),
    ({"name": "event", "depth": 1.5}, r"depth must be a number in \[0, 1\]"),
    ({"name": "event", "start_hour": 20, "end_hour": 17}, "end_hour .* must be after start_hour"),
    ({"name": "ramp", "start_hour": 20, "duration_h": 3, "hold_h": 3}, "at most 24"),
    ({"name": "regulation", "min_period_h": 8, "max_period_h": 4}, "max_period_h must be at least"),
    ({"name": "peak_shave", "quantile": True}, "quantile must be a number"),
    ({"depth": 0.2}, "a name or a mapping with 'name'"),
])
def test_bad_references_are_refused_in_one_line(spec, match):
    with pytest.raises(ValueError, match=match) as err:
        reference_spec(spec)
    assert "\n" not in str(err.value)


def test_every_reference_is_described_with_its_parameters():
    assert set(REFERENCES) == {"constant_mean", "daily_mean", "peak_shave", "event", "ramp", "regulation"}
    for name, cls in REFERENCES.items():
        d = describe(cls())
        assert d["name"] == name and make_reference(d).values(BASELINE).shape == (K,)


def _district_with(tmp_path, reference) -> Path:
    data = yaml.safe_load((Path(__file__).parents[1] / "envs" / "districts" / "vermont3.yaml").read_text())
    data["reference"] = reference
    path = tmp_path / "vermont3_ref.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_a_districts_reference_reaches_the_env_and_a_bare_name_keeps_its_parameters(tmp_path, data_dir):
    path = _district_with(tmp_path, {"name": "event", "depth": 0.5, "start_hour": 0, "end_hour": 6, "days": [1]})
    district = load_district(path)
    assert district.reference_name == "event" and district.to_dict()["reference"]["days"] == [1]
    assert "reference" not in load_district("vermont3").to_dict()  # a district without one records as before
    env = DistrictParallelEnv(district=path, period="train", data_dir=data_dir)
    y = env.baseline.district_load_kwh
    expected = y.copy()
    expected[24:30] *= 0.5
    assert np.allclose(env.reference_kwh, expected)
    same = DistrictParallelEnv(district=path, period="train", data_dir=data_dir, reference="event")
    assert np.array_equal(same.reference_kwh, env.reference_kwh)
    other = DistrictParallelEnv(district=path, period="train", data_dir=data_dir, reference="constant_mean")
    assert np.allclose(other.reference_kwh, y.mean())
    with pytest.raises(DistrictConfigError, match="reference: reference event has no parameter"):
        load_district(_district_with(tmp_path, {"name": "event", "size": 1}))


def test_reference_flag_reaches_run_leaderboard_and_report(tmp_path, data_dir):
    """`--reference ramp` on the leaderboard: every run follows and records it, its traces hold
    the ramp, and the report is written from them."""
    out = tmp_path / "lb"
    cmd = [sys.executable, "-m", "coordbench.cli", "leaderboard", "--district", "vermont3", "--budget", "smoke",
           "--controllers", "rbc,midpoint", "--executor", "serial", "--reference", "ramp", "--out", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    config = json.loads((out / "runs" / "midpoint" / "seed_0" / "config.json").read_text())
    assert config["run"]["reference"] == "ramp" and config["reference"] == describe(RampReference())
    import pandas as pd

    traces = pd.read_csv(out / "runs" / "midpoint" / "seed_0" / "traces.csv")
    test = traces[(traces.period == "test") & (traces.building == 0)]
    baseline = traces[traces.period == "test"].groupby("step")["baseline_net_load_kwh"].sum().to_numpy()
    assert np.allclose(test["reference_kwh"].to_numpy(), RampReference().values(
        BaselineRun(traces={"net_load_kwh": baseline[:, None]})), rtol=1e-5)
    assert (out / "figures" / "district_load.png").is_file()
    assert "| ramp (size 0.3, start_hour 6.0, duration_h 3.0, hold_h 3.0) |" in (out / "report.md").read_text()
    # the same folder with another reference is another run: refused, not reused
    again = subprocess.run(cmd[:-4] + ["--reference", "event", "--out", str(out)], capture_output=True, text=True)
    assert again.returncode == 2 and "reference='ramp'" in again.stderr
