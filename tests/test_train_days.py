"""`train_days`: a controller that learns or identifies fits on the first D days of the train
period only; the whole period (D = its length, or no D) is bit for bit today's run."""

import json

import numpy as np
import pytest

from coordbench.results import read_json
from coordbench.runner import RunConfig, run, run_config_from_record


def _model(folder):
    return read_json(folder / "controller" / "thermal_model.json")


def test_the_mpc_identifies_on_the_first_days_only(tmp_path, data_dir):
    for name, days in (("all", None), ("two", 2), ("one", 1)):
        run(RunConfig(controller="mpc", district="vermont3", train_days=days), tmp_path / name, data_dir=data_dir)
    # vermont3's train period is two days: train_days 2 is the same run, bit for bit
    assert (tmp_path / "two" / "traces.csv").read_bytes() == (tmp_path / "all" / "traces.csv").read_bytes()
    assert _model(tmp_path / "two") == _model(tmp_path / "all")
    one, whole = _model(tmp_path / "one"), _model(tmp_path / "all")
    assert not np.allclose(one["c"], whole["c"])  # identified on 24 hours, not 48
    # the train metrics stay on the whole train period: 48 hours of 3 houses in the traces
    import pandas as pd

    traces = pd.read_csv(tmp_path / "one" / "traces.csv")
    assert (traces.period == "train").sum() == 48 * 3
    recorded = json.loads((tmp_path / "one" / "config.json").read_text())["run"]
    assert recorded["train_days"] == 1
    assert "train_days" not in json.loads((tmp_path / "all" / "config.json").read_text())["run"]


def test_the_yardsticks_search_reads_the_first_days_only(tmp_path, data_dir):
    run(RunConfig(controller="constant_setpoint", district="vermont3", train_days=1), tmp_path / "one",
        data_dir=data_dir)
    run(RunConfig(controller="constant_setpoint", district="vermont3"), tmp_path / "all", data_dir=data_dir)
    one, whole = (read_json(tmp_path / n / "controller" / "setpoint_search.json") for n in ("one", "all"))
    assert (one["steps"], whole["steps"]) == (24, 48)
    returns = [np.array([g["return"] for g in s["grid"]]) for s in (one, whole)]
    assert returns[0].shape == returns[1].shape and not np.allclose(returns[0], returns[1])


@pytest.mark.parametrize("days, match", [(0, r"train_days must be a whole number of days in \[1, 366\]"),
                                         (True, "train_days must be"), (3, "more than the 2 days")])
def test_bad_train_days_are_refused(tmp_path, data_dir, days, match):
    with pytest.raises(ValueError, match=match):
        run(RunConfig(controller="mpc", district="vermont3", train_days=days), tmp_path / "x", data_dir=data_dir)
    assert not (tmp_path / "x").exists()


def test_the_load_curve_calibration_reads_the_first_days_only(tmp_path, data_dir):
    """A setpoint or heating-curve learner's inputs are scaled by the calibrated design loads: with
    train_days they come from those days, in the fitting env and the evaluation envs alike."""
    import dataclasses

    from coordbench import registry
    from coordbench.envs.calibrate import design_load_kw
    from coordbench.runner import fit_district, run_district

    cfg = RunConfig(controller="constant_setpoint", district="vermont3", train_days=1)
    district = run_district(cfg)
    assert district.calibration_days == 1
    spec = registry.get("constant_setpoint")
    fit = fit_district(cfg, district, spec, {"hvac_action": "setpoint"})
    assert fit.period("train").days == 1 and district.period("train").days == 2
    one = design_load_kw(district, data_dir)
    assert np.array_equal(one, design_load_kw(fit, data_dir))  # one calibration for both
    whole = design_load_kw(dataclasses.replace(district, calibration_days=None), data_dir)
    assert not np.allclose(one, whole)
    assert np.array_equal(whole, design_load_kw(run_district(RunConfig(controller="rbc", district="vermont3")),
                                                data_dir))


def test_a_record_without_train_days_reads_as_the_whole_period():
    cfg = run_config_from_record({"controller": "mpc", "district": "vermont3", "seed": 0, "budget": "quick",
                                  "reference": "constant_mean", "options": {}, "backend": "fast"}, "x")
    assert cfg.train_days is None and "train_days" not in cfg.record()
    assert run_config_from_record({**cfg.record(), "train_days": 7}, "x").train_days == 7


def test_a_learner_trains_on_the_first_days_with_its_randomisations(tmp_path, data_dir, tiny_budget):
    """mappo_tuned (reference_spread: a per-hour factor on r_k each training episode) on one day:
    its training episodes are 24 hours long, its train metrics the whole 48."""
    import pandas as pd

    run(RunConfig(controller="mappo_tuned", district="vermont3", budget=tiny_budget(2), train_days=1),
        tmp_path / "m", data_dir=data_dir)
    training = pd.read_csv(tmp_path / "m" / "training" / "training.csv")
    assert len(training) == 4  # the budget's 96 steps in 24-hour episodes (48-hour ones: 2)
    traces = pd.read_csv(tmp_path / "m" / "traces.csv")
    assert (traces.period == "train").sum() == 48 * 3
