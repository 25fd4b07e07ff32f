"""Input coverage (coordbench/inputs.py): the test period's observations against the training's,
on a hand-worked example and in a learner's run folder."""

import json

import numpy as np
import pytest

from coordbench.inputs import coverage, flags
from coordbench.report import _inputs


def _example():
    """Two houses, features a and b; 4 train hours, 2 test hours. Train a: house 0 [0, 1, 2, 3]
    (mean 1.5, std sqrt(1.25)), house 1 [0, 0, 1, 1] (mean 0.5, std 0.5); b is 5 in every train
    hour of both houses. Test: a house 0 [3, 10] (10 is outside [0, 3], z = 8.5 / 1.118 = 7.60),
    house 1 [0.5, 1] (inside, z <= 1); b house 0 [5, 4] (4 differs from its constant), house 1 [5, 5]."""
    train = np.zeros((4, 2, 2))
    train[:, 0, 0], train[:, 1, 0], train[:, :, 1] = [0, 1, 2, 3], [0, 0, 1, 1], 5.0
    test = np.zeros((2, 2, 2))
    test[:, 0, 0], test[:, 1, 0], test[:, 0, 1], test[:, 1, 1] = [3, 10], [0.5, 1], [5, 4], [5, 5]
    return train, test


def test_coverage_on_the_train_episode_statistics():
    cov = coverage(*_example(), ["a", "b"])
    a, b = cov["features"]["a"], cov["features"]["b"]
    assert cov["z_basis"] == "train episode"
    assert a["max_abs_z_test"] == pytest.approx(8.5 / np.sqrt(1.25), abs=1e-3)
    assert a["max_abs_z_train"] == pytest.approx(1.5 / np.sqrt(1.25), abs=1e-3)
    assert (a["outside_train_range_pct_worst"], a["outside_train_range_pct_mean"], a["worst_house"]) == (50.0, 25.0, 0)
    assert not a["constant_in_train"] and b["constant_in_train"]
    assert b["max_abs_z_test"] == 0.0  # a constant gets no standard score: it is flagged as a constant
    assert (b["outside_train_range_pct_worst"], b["outside_train_range_pct_mean"]) == (50.0, 25.0)
    lines = flags(cov)
    assert len(lines) == 2
    assert lines[0].startswith("a: |z| up to 7.6 at test (train 1.3; train episode); outside its train range in 50 %")
    assert lines[1] == "b: constant in training, different at test in 50 % of a house's hours"


def test_coverage_on_the_policy_normaliser_flags_only_what_the_policy_reads():
    """b has gain 0 (the policy does not read it): reported, not flagged; a is scored on the
    policy's own loc and scale, here 2 and 4: house 0's 10 reads z = 2, inside the limit, but it
    is outside the train range in 1 of 2 hours, over the 25 % limit."""
    loc, scale, gain = np.full((2, 2), 2.0), np.full((2, 2), 4.0), np.array([[1.0, 0.0], [1.0, 0.0]])
    cov = coverage(*_example(), ["a", "b"], normalizer=(loc, scale, gain))
    a, b = cov["features"]["a"], cov["features"]["b"]
    assert cov["z_basis"] == "policy normaliser"
    assert a["read"] and not b["read"]
    assert a["max_abs_z_test"] == 2.0 and a["max_abs_z_train"] == 0.5
    assert flags(cov) == ["a: outside its train range in 50 % of the test hours of B0"]


def test_the_range_training_fed_the_policy_widens_the_train_range():
    """A normaliser that records the range training fed the policy (a randomised training): house
    0's a was seen on [-1, 12], so its test 10 is inside; b's [4, 5] holds house 0's test 4. An
    unknown range (NaN, models saved before ranges were kept) leaves the episode's."""
    loc, scale, gain = np.full((2, 2), 2.0), np.full((2, 2), 4.0), np.ones((2, 2))
    lo, hi = np.array([[-1.0, 4.0], [np.nan, np.nan]]), np.array([[12.0, 5.0], [np.nan, np.nan]])
    cov = coverage(*_example(), ["a", "b"], normalizer=(loc, scale, gain, lo, hi))
    assert [cov["features"][k]["outside_train_range_pct_worst"] for k in "ab"] == [0.0, 0.0]
    assert flags(cov) == []
    unknown = coverage(*_example(), ["a", "b"], normalizer=(loc, scale, gain, lo + np.nan, hi + np.nan))
    assert unknown == coverage(*_example(), ["a", "b"], normalizer=(loc, scale, gain))
    assert unknown["features"]["a"]["outside_train_range_pct_worst"] == 50.0


def test_a_test_score_within_the_train_episodes_is_not_flagged():
    """Beyond the clip at test but no further than in the frozen January (the hybrid's net load at
    the quick budget: 6.7 against 7.2): the policy met such inputs in training."""
    seen = {"read": True, "constant_in_train": False, "max_abs_z_train": 7.2, "max_abs_z_test": 6.7,
            "outside_train_range_pct_worst": 0.0, "outside_train_range_pct_mean": 0.0, "worst_house": 0}
    assert flags({"z_basis": "policy normaliser", "features": {"net_load_kwh": seen}}) == []
    beyond = seen | {"max_abs_z_test": 7.3}
    assert flags({"z_basis": "policy normaliser", "features": {"net_load_kwh": beyond}}) == [
        "net_load_kwh: |z| up to 7.3 at test (train 7.2; policy normaliser)"]


def test_coverage_refuses_observations_that_do_not_fit():
    train, test = _example()
    with pytest.raises(ValueError, match="do not fit 3 features"):
        coverage(train, test, ["a", "b", "c"])


def test_a_learner_run_records_its_inputs_at_test(tmp_path, data_dir, tiny_budget):
    """I-SAC on vermont3 (2 episodes): the constant reference (January's r_k, not February's) and
    the hvac mode (+1 in both months) have gain 0 in its normaliser, so neither is flagged; the
    calendar features take the same values in both months; the report lists what was flagged."""
    from coordbench.results import read_run
    from coordbench.runner import RunConfig, evaluate, run

    tiny_budget(2)
    out = tmp_path / "runs" / "isac" / "seed_0"
    run(RunConfig(controller="isac", district="vermont3", budget="tiny"), out)
    recorded = read_run(out)
    cov = recorded.metrics["test"]["inputs"]
    assert json.loads(json.dumps(cov)) == cov
    f = cov["features"]
    assert cov["z_basis"] == "policy normaliser" and len(f) == 14
    assert f["reference_kwh"] | {"max_abs_z_test": 0} == {
        "read": False, "constant_in_train": True, "max_abs_z_train": 0.0, "max_abs_z_test": 0,
        "outside_train_range_pct_worst": 100.0, "outside_train_range_pct_mean": 100.0, "worst_house": 0}
    assert not f["hvac_mode"]["read"] and f["hvac_mode"]["outside_train_range_pct_worst"] == 0.0
    assert f["hour_sin"]["read"] and f["hour_sin"]["outside_train_range_pct_worst"] == 0.0
    assert "reference_kwh" not in "".join(flags(cov)) and "hvac_mode" not in "".join(flags(cov))
    lines = _inputs(tmp_path, "vermont3", ["isac"])
    assert "(1 learner run(s) checked)" in lines[0]
    assert lines[2:] == ([f"- **isac seed 0**: {line}" for line in flags(cov)] or ["none."])
    assert "inputs" not in recorded.metrics["train"]
    # `coordbench evaluate --inputs` reloads the saved policy and finds the same (for older folders too).
    assert evaluate(out, inputs=True)["inputs"] == cov
