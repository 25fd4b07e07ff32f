"""The arithmetic of the benchmark scripts that report numbers beside the study (benchmarks/)."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from coordbench.results import read_run
from coordbench.runner import RunConfig, run

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def _script(name: str):
    spec = importlib.util.spec_from_file_location(name, BENCHMARKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_hybrid_headroom_return_is_the_protocols_reward_summed_over_the_hours(tmp_path, data_dir):
    """The headroom's return parts, by hand from the traces: tracking -1/12 sum_k Huber_1(e_k / N),
    comfort minus the summed mean violation, which is the metrics' K.h per house at 1-hour steps."""
    headroom = _script("hybrid_headroom")
    run(RunConfig(controller="midpoint", district="vermont3", options={"x": 0.25}), tmp_path / "run")
    r = read_run(tmp_path / "run")
    for period in ("train", "test"):
        track, comfort = headroom._returns(r.traces, period, (20.0, 24.0))
        t = r.traces[r.traces.period == period]
        e = (t.groupby("step").net_load_kwh.sum() - t.groupby("step").reference_kwh.first()).to_numpy()
        x = np.abs(e / t.building.nunique())
        assert track == pytest.approx(-np.where(x <= 1.0, 0.5 * x * x, x - 0.5).sum() / 12, rel=1e-9)
        # traces.csv holds 6 significant digits: up to 5e-5 K per house-hour off the metrics' own temperatures
        assert comfort == pytest.approx(-r.metrics[period]["discomfort_kh"], abs=5e-5 * len(e))
        assert comfort < 0 and track < 0  # a setpoint at 21 degC leaves vermont3 both off its reference and out of band
