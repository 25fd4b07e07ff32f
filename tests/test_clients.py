"""The clients PettingZoo users already have: Stable-Baselines3 through SuperSuit (extra `clients`)."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("supersuit")
pytest.importorskip("stable_baselines3")


def _example():
    path = Path(__file__).resolve().parents[1] / "examples" / "sb3_shared_ppo.py"
    spec = importlib.util.spec_from_file_location("sb3_shared_ppo", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_sb3_shared_ppo_trains_and_acts_in_the_action_space(data_dir, tmp_path, monkeypatch):
    import tempfile

    from coordbench.envs import parallel_env

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where SB3's default logger makes its folder
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    ex = _example()
    model, venv = ex.train(district="vermont3", steps=384, seed=0)
    assert model.num_timesteps >= 384
    assert not list(tmp_path.glob("SB3-*"))  # training leaves nothing in the temp folder
    env = parallel_env(district="vermont3", period="test")
    space = env.action_space("building_0")
    obs, _ = env.reset()
    policy = ex.shared_policy(model, venv)
    seen = []
    while env.agents:
        act = policy(np.stack([obs[a] for a in env.building_agents]))
        assert act.shape == (3, 2)
        assert all(space.contains(a.astype(np.float32)) for a in act)
        seen.append(act)
        obs, *_ = env.step({a: act[i] for i, a in enumerate(env.building_agents)})
    assert np.ptp(np.concatenate(seen), axis=0).max() > 0  # the policy reacts to its observations
    metrics = ex.evaluate(policy, district="vermont3")
    assert np.isfinite(metrics["return"]) and metrics["violation_k"] >= 0
