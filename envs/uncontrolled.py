"""The uncontrolled run of a district and period (the SPEC's baseline y^base), computed once and cached.

Baseline = CityLearn's `BaselineAgent`: every action inactive, so each heat pump serves the
dataset's own heating demand (ResStock's thermostat), batteries idle, PV counts.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .cache import cache_dir, cached, dataset_fingerprint, key
from .district import DistrictConfig
from .simulation import STEP_FIELDS, make_citylearn_env, read_step, step_state, window
from .threads import torch_threads

BASELINE_VERSION = 1  # bump when what the baseline run records changes


@dataclass(frozen=True, kw_only=True)
class BaselineRun:
    """Per-step traces of the period proper (pre-roll excluded), each of shape (K, N)."""

    traces: dict[str, np.ndarray]

    @property
    def district_load_kwh(self) -> np.ndarray:
        """Aggregate net load y_k^base, kWh per step, shape (K,)."""
        return self.traces["net_load_kwh"].sum(axis=1)


def baseline_path(district: DistrictConfig, period: str, data_dir: str | Path | None = None) -> Path:
    """Where the baseline run of `district` and `period` is cached."""
    import citylearn

    k = key(BASELINE_VERSION, citylearn.__version__, district.to_dict(), period, dataset_fingerprint(district, data_dir))
    return cache_dir() / f"baseline_{district.name}_{period}_{k}.npz"


def run_baseline(district: DistrictConfig, period: str, data_dir: str | Path | None = None) -> BaselineRun:
    """The cached baseline run, simulated on first use (about 17 ms per step for 25 houses)."""

    def read(path):
        with np.load(path) as f:
            traces = {name: f[name] for name in STEP_FIELDS}
        if traces["net_load_kwh"].shape != (window(district, period).steps, district.n_buildings):
            raise ValueError(f"shape {traces['net_load_kwh'].shape} does not match the district and period")
        return traces

    traces = cached(baseline_path(district, period, data_dir), lambda: _simulate(district, period, data_dir), read=read,
                    write=lambda path, v: np.savez(path, **v))
    return BaselineRun(traces=traces)


def _simulate(district: DistrictConfig, period: str, data_dir) -> dict[str, np.ndarray]:
    from citylearn.agents.base import BaselineAgent

    env, win = make_citylearn_env(district, period, data_dir)
    agent = BaselineAgent(env)  # deactivates every action: the actions are empty lists
    rows = []
    with torch_threads(1):
        obs, _ = env.reset()
        actions = agent.predict(obs)
        # CityLearn's step without its reward and observations (bit for bit its env.step, 1.3x faster)
        for t in range(env.time_step, win.pre_roll + win.steps):
            step_state(env, actions)
            if t >= win.pre_roll:
                rows.append(read_step(env.buildings, t))
    traces = {k: np.stack([r[k] for r in rows]) for k in STEP_FIELDS}
    assert traces["net_load_kwh"].shape == (win.steps, district.n_buildings)
    return traces
