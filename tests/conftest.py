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


# Under pytest-xdist (pyproject.toml runs the tests on a worker per core) the workers share the
# cores: each gets its share of torch threads, as leaderboard pool workers do.
if os.environ.get("PYTEST_XDIST_WORKER") and not os.environ.get("COORDBENCH_MAX_THREADS"):
    _workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    os.environ["COORDBENCH_MAX_THREADS"] = str(max(1, (os.cpu_count() or 1) // _workers))


# The longest tests (about 20-110 s each on 2 cores; names or their beginnings) go first, so the
# workers finish together. xdist's loadgroup still sends the xdist_group files first (most tests first).
_LONGEST = ("test_smoke_leaderboard_two_seeds", "test_local_pool_and_ray", "test_citylearn_shortcuts_change_nothing",
            "test_default_weights_rank", "test_killed_leaderboard_resumes", "test_every_seed_of_a_batched_run",
            "test_january_warmup_normaliser")


def _rank(item) -> int:
    """Where a test goes: the `_LONGEST` entry its name starts with, else after them all."""
    return next((i for i, prefix in enumerate(_LONGEST) if item.originalname.startswith(prefix)), len(_LONGEST))


def pytest_collection_modifyitems(items):
    items.sort(key=_rank)


@pytest.fixture(scope="session", autouse=True)
def _threads():
    cap = os.environ.get("COORDBENCH_MAX_THREADS")
    if cap:
        import torch

        torch.set_num_threads(int(cap))
    yield


@pytest.fixture(scope="session", autouse=True)
def _isolated_cache(tmp_path_factory):
    # A fresh cache per test session, so tests never read a stale cache of a user's. The xdist
    # workers of one session share it (entries are written atomically), so the vermont25
    # calibration and baselines are computed once, not once per worker.
    if os.environ.get("PYTEST_XDIST_WORKER"):
        path = tmp_path_factory.getbasetemp().parent / "cache"
        path.mkdir(exist_ok=True)
    else:
        path = tmp_path_factory.mktemp("cache")
    os.environ["COORDBENCH_CACHE_DIR"] = str(path)
    yield


@pytest.fixture()
def tiny_budget(monkeypatch):
    """`tiny_budget(episodes)`: registers the budget "tiny" of that many vermont3 episodes (48 h
    each) for this test and returns its name; this process only (pool workers do not see it)."""
    from coordbench import budgets
    from coordbench.budgets import Budget

    def register(episodes: int) -> str:
        monkeypatch.setitem(budgets.BUDGETS, "tiny", Budget(name="tiny", train_steps=episodes * 48,
                                                            description=f"{episodes} vermont3 episodes"))
        return "tiny"
    return register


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


# Finished run folders built once per session (per xdist worker), for the tests that read or break
# them: a test copies what it edits (`shutil.copytree`), never the fixture's own folder.
@pytest.fixture(scope="session")
def finished_leaderboard(tmp_path_factory, data_dir):
    """A leaderboard OUT of baseline and rbc over two seeds on vermont3 (smoke budget, no figures)."""
    from coordbench.leaderboard import leaderboard

    out = tmp_path_factory.mktemp("finished") / "lb"
    leaderboard(district="vermont3", controllers=["baseline", "rbc"], seeds=2, budget="smoke", out=out,
                progress=False, executor="serial", figures=False)
    return out


@pytest.fixture(scope="session")
def isac_run(tmp_path_factory, data_dir):
    """An I-SAC run folder on vermont3 trained for one 48-hour episode (checkpoint, traces, training)."""
    from coordbench import budgets
    from coordbench.budgets import Budget
    from coordbench.runner import RunConfig, run

    out = tmp_path_factory.mktemp("isac") / "run"
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(budgets.BUDGETS, "tiny", Budget(name="tiny", train_steps=48, description="1 vermont3 episode"))
        run(RunConfig(controller="isac", district="vermont3", budget="tiny"), out)
    return out
