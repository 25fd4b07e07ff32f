"""The yardsticks a learner must beat: every house's setpoint held at one constant, the constant
chosen on the training period only by the protocol's return.

- `constant_setpoint`: every house at the tuned setpoint (the `setpoint` meaning of the hvac
  action, envs/hvac.py, held by each house's setpoint loop, as `midpoint` holds 22 degC), batteries
  idle. The I-SAC and MAPPO rows' yardstick.
- `battery_mpc_constant`: the battery MPC as the `central` agent (every battery, as in
  `battery_mpc` and the hybrid) beside the same tuned setpoint in every house. The hybrid's
  yardstick.

The search (`search_setpoint`): a grid over the district's comfort band in `grid_step_k` steps
(both ends included), each point simulated over the training period with batteries idle (also
for `battery_mpc_constant`: the setpoint is chosen alone, the MPC then acts beside it), scored by
the protocol's return (coordbench/metrics.py `protocol_return`: the SPEC's shared reward at
RewardConfig's defaults, summed over the period's hours); the best point is held (the lowest
setpoint among equal returns). The grid points run as copies of one vector env (envs/vector.py;
at more than one copy its per-house LSTMs are stacked, CityLearn's numbers up to float rounding:
the run's own train metrics are the exact return of the chosen point). The search is cached per
district, period, reference, grid and dataset, as the MPC's identification run is, and recorded
in the run folder: `controller/setpoint_search.json` and the train metrics' `controller` entry.
"""

from __future__ import annotations

import json
import math
import random
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from coordbench.controller import Controller
from coordbench.envs.cache import cache_dir, cached, dataset_fingerprint, key
from coordbench.envs.reward import PROTOCOL_REWARD
from coordbench.groups import GroupedConfig
from coordbench.metrics import protocol_return
from coordbench.registry import register

from .midpoint import Midpoint, MidpointConfig

SEARCH_VERSION = 1
SEARCH_FILE = "setpoint_search.json"  # in RUN/controller/ (the battery_mpc_constant's: RUN/controller/building/)
MAX_COPIES = 32  # grid points simulated in one vector env


def setpoint_action(setpoint_c: float, band: tuple[float, float], mode: str = "heating") -> float:
    """The `setpoint` meaning's point x in [0, 1] of the hvac range (`DistrictConfig.hvac_action_at`)
    whose setpoint is `setpoint_c` [degC]: `T_sp = lo + x (hi - lo)` in heating and in both,
    `hi - x (hi - lo)` in cooling (envs/hvac.py)."""
    lo, hi = band
    if not lo <= setpoint_c <= hi:
        raise ValueError(f"setpoint {setpoint_c} degC is outside the comfort band [{lo}, {hi}] degC, which the "
                         "setpoint action spans")
    return (setpoint_c - lo) / (hi - lo) if mode == "heating" else (hi - setpoint_c) / (hi - lo)


def setpoint_grid(band: tuple[float, float], step_k: float) -> list[float]:
    """The comfort band from its low end in steps of `step_k` [K], both ends included (the high
    end added where the step does not land on it)."""
    lo, hi = band
    if not (isinstance(step_k, (int, float)) and math.isfinite(step_k) and 0 < step_k <= hi - lo):
        raise ValueError(f"grid_step_k must be a number of K in (0, {hi - lo}] (the band's width), got {step_k!r}")
    n = int(math.floor((hi - lo) / step_k + 1e-9))
    grid = [round(lo + j * step_k, 9) for j in range(n + 1)]
    return grid if math.isclose(grid[-1], hi, abs_tol=1e-9) else grid + [float(hi)]


def setpoint_returns(env, setpoints_c: list[float], reward=PROTOCOL_REWARD) -> list[dict]:
    """The return under `reward` (the protocol's by default; with its tracking and comfort parts)
    of every house held at each of `setpoints_c` [degC], batteries idle, over `env`'s period: each
    point one copy of a vector env of `env`'s district, period and reference (on the fast backend
    unless `env` steps `stacked`)."""
    import torch

    xs = [setpoint_action(t, env.comfort_band, env.district.hvac_mode) for t in setpoints_c]
    # Building CityLearn's houses draws the global generators (its LSTMs' initial weights, then
    # overwritten): the run's own streams are left as they were.
    py_state, np_state = random.getstate(), np.random.get_state()
    try:
        with torch.random.fork_rng(devices=[]):
            return [r for i in range(0, len(xs), MAX_COPIES) for r in _held(env, xs[i:i + MAX_COPIES], reward)]
    finally:
        random.setstate(py_state)
        np.random.set_state(np_state)


def _held(env, xs: list[float], reward) -> list[dict]:
    """`setpoint_returns` of one vector env, a copy per setpoint action x."""
    from coordbench.envs.vector import DistrictVectorEnv

    backend = env.backend if env.backend in ("fast", "stacked") else "fast"
    venv = DistrictVectorEnv(copies=len(xs), district=env.district, period=env.period, reference=env.reference,
                             reward=PROTOCOL_REWARD, data_dir=env.data_dir, hvac_action="setpoint", backend=backend)
    try:
        venv.reset()
        hvac = np.repeat(env.district.hvac_action_at(np.asarray(xs, dtype=float))[:, None], venv.n_buildings, axis=1)
        battery = np.zeros_like(hvac)
        loads, temps, done = [], [], False
        while not done:
            _, _, done, info = venv.step(hvac, battery)
            loads.append(np.asarray(info["net_load_kwh"], dtype=float).sum(axis=1))  # in float64, as the runner sums
            temps.append(np.array(info["indoor_temp_c"], dtype=float))
    finally:
        venv.close()
    loads, temps = np.stack(loads, axis=1), np.stack(temps, axis=1)  # (E, K), (E, K, N)
    return [protocol_return(district_load=loads[e], reference=venv.reference_kwh, temp_c=temps[e],
                            band=env.house_bands, reward=reward) for e in range(len(xs))]


def search_setpoint(env, grid_step_k: float = 0.25, reward=PROTOCOL_REWARD) -> dict:
    """The constant setpoint with the best protocol return over `env`'s period, which must be the
    training period; a grid over the comfort band (`setpoint_grid`). Returns `setpoint_c` [degC],
    `x` (its action), `grid` (each point's `setpoint_c`, `return`, `return_tracking`,
    `return_comfort`) and what the search ran on. Cached (see the module's docstring)."""
    if env.period != "train":
        raise ValueError(f"the constant setpoint is chosen on the train period only, not {env.period!r}")
    grid = setpoint_grid(env.comfort_band, grid_step_k)
    backend = env.backend if env.backend in ("fast", "stacked") else "fast"
    k = key(SEARCH_VERSION, env.district.to_dict(), env.period, np.asarray(env.reference_kwh).tolist(), grid,
            backend, asdict(reward), dataset_fingerprint(env.district, env.data_dir))

    def compute():
        returns = setpoint_returns(env, grid, reward)
        best = int(np.argmax([r["return"] for r in returns]))  # the first (lowest setpoint) of equal returns
        return {"setpoint_c": grid[best], "x": setpoint_action(grid[best], env.comfort_band, env.district.hvac_mode),
                "chosen_by": "search", "period": env.period, "steps": int(env.window.steps),
                "grid_step_k": grid_step_k, "backend": backend, "batteries": "idle",
                "reward": asdict(reward),
                "grid": [{"setpoint_c": t, **r} for t, r in zip(grid, returns)]}

    def read(path):
        value = json.loads(path.read_text())
        if [g["setpoint_c"] for g in value["grid"]] != grid or not math.isfinite(value["setpoint_c"]):
            raise ValueError("not this search's grid")  # a foreign entry: recomputed
        return value

    return cached(cache_dir() / f"setpoint_search_{env.district.name}_{env.period}_{k}.json", compute, read=read,
                  write=lambda path, v: path.write_text(json.dumps(v, indent=1)))


@register("constant_setpoint", learns=False, drives=("building", "central"))
@dataclass(frozen=True, kw_only=True)
class ConstantSetpointConfig:
    """Every house's setpoint at one constant chosen on the train period by the protocol's return, batteries idle."""

    hvac_action = "setpoint"  # not an option: the constant is a setpoint, held by each house's loop (envs/hvac.py)
    grid_step_k: float = 0.25  # K between the grid's setpoints across the comfort band
    setpoint_c: float | None = None  # degC: hold this setpoint instead of searching (within the comfort band)
    # the search's tracking weight instead of the protocol's 1/12 (a point of the tracking-comfort
    # frontier; the table's return is the protocol's either way)
    search_w_track: float | None = None

    def __post_init__(self):
        def number(v) -> bool:
            return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)

        if self.setpoint_c is not None and not number(self.setpoint_c):
            raise ValueError(f"setpoint_c must be a finite number of degC or null, got {self.setpoint_c!r}")
        if not (number(self.grid_step_k) and self.grid_step_k > 0):
            raise ValueError(f"grid_step_k must be a positive number of K, got {self.grid_step_k!r}")
        if self.search_w_track is not None and not (number(self.search_w_track) and self.search_w_track >= 0):
            raise ValueError(f"search_w_track must be a number >= 0 or null, got {self.search_w_track!r}")

    def build(self, env) -> "ConstantSetpoint":
        return ConstantSetpoint(self, env)


class ConstantSetpoint(Controller):
    """`midpoint` at the chosen setpoint's action, once `fit` (or `load`) has chosen it."""

    def __init__(self, cfg: ConstantSetpointConfig, env):
        self.cfg = cfg
        self.search = None
        if cfg.setpoint_c is not None:
            self._hold({"setpoint_c": float(cfg.setpoint_c), "chosen_by": "option",
                        "x": setpoint_action(float(cfg.setpoint_c), env.comfort_band, env.district.hvac_mode)}, env)
        self.env = env

    def _hold(self, search: dict, env) -> None:
        self.search = search
        self.hold = Midpoint(MidpointConfig(hvac_action="setpoint", x=float(search["x"])), env)

    def fit(self, env, budget=None, seed: int = 0, **kwargs) -> None:
        """The grid search on the train period (`search_setpoint`); nothing when `setpoint_c` is set.
        (`partner`, the battery MPC of `battery_mpc_constant`, is not used: batteries idle.)"""
        if self.cfg.setpoint_c is None:
            reward = PROTOCOL_REWARD if self.cfg.search_w_track is None else \
                replace(PROTOCOL_REWARD, w_track=float(self.cfg.search_w_track))
            self._hold(search_setpoint(env, self.cfg.grid_step_k, reward), env)

    def reset(self, env) -> None:
        if self.search is None:
            raise RuntimeError("constant_setpoint has no setpoint: call fit() on the train period or load() a "
                               "saved one")
        self.hold.reset(env)

    def act(self, observations, infos=None) -> dict:
        return self.hold.act(observations, infos)

    def save(self, folder: Path) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        (folder / SEARCH_FILE).write_text(json.dumps(self.search, indent=2))

    def load(self, folder: Path) -> None:
        self._hold(json.loads((Path(folder) / SEARCH_FILE).read_text()), self.env)

    def diagnostics(self, env, traces: dict) -> dict:
        """The held setpoint on both periods; on the train period also the search (every grid point's return)."""
        out = {"setpoint_c": self.search["setpoint_c"], "chosen_by": self.search["chosen_by"]}
        if env.period == "train" and "grid" in self.search:
            out["setpoint_search"] = self.search["grid"]
        return out


@register("battery_mpc_constant", learns=False, needs_state=True, drives=("building", "central"), central_agent=True)
@dataclass(frozen=True, kw_only=True)
class BatteryMPCConstantConfig(GroupedConfig):
    """Battery MPC as `central` (every battery) beside each house at the tuned constant setpoint: the hybrid's yardstick."""

    building: str = "constant_setpoint"
    central: str = "battery_mpc"
