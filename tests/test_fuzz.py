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
