"""Shared fixtures. Tests run the real CityLearn simulation on the tiny `vermont3` district.

The dataset is found through COORDBENCH_DATA_DIR (set by .ci/run); when it is unset and the
workspace's `../shared/datasets` exists, that is used.
"""

import os
from pathlib import Path

import pytest

_SHARED = Path(__file__).resolve().parents[2] / "shared" / "datasets"
if not os.environ.get("COORDBENCH_DATA_DIR") and _SHARED.is_dir():
    os.environ["COORDBENCH_DATA_DIR"] = str(_SHARED)


@pytest.fixture(scope="session", autouse=True)
def _isolated_cache(tmp_path_factory):
    # A fresh cache per test session, so tests never read a stale cache of a user's.
    os.environ["COORDBENCH_CACHE_DIR"] = str(tmp_path_factory.mktemp("cache"))
    yield


@pytest.fixture(scope="session")
def data_dir():
    value = os.environ.get("COORDBENCH_DATA_DIR")
    if not value or not Path(value, "vt_chittenden_county_neighborhood", "schema.json").is_file():
        pytest.fail("the Vermont dataset is needed: set COORDBENCH_DATA_DIR to a folder holding "
                    "vt_chittenden_county_neighborhood/")
    return value


# The physics-level fixtures act in CityLearn's own meaning of hvac (a power fraction), and
# CityLearn steps them (its objects then hold every hour), so their actions and results can be
# checked against the CityLearn package directly.
@pytest.fixture()
def env3(data_dir):
    from coordbench.envs import parallel_env

    return parallel_env(district="vermont3", period="train", hvac_action="power", backend="citylearn")


@pytest.fixture()
def central_env3(data_dir):
    from coordbench.envs import parallel_env

    return parallel_env(district="vermont3", period="train", central_agent=True, hvac_action="power",
                        backend="citylearn")
