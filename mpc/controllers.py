"""The model-based controllers: the centralized MPC (`mpc`: every heat pump and battery) and the
battery MPC (`battery_mpc`: the env's `central` agent, every battery; heat pumps left to others).

Both identify their thermal models on the train period only (`fit`), save them with the run and
reload them (`save`/`load`), never refit on test data. Every hour they re-solve the DPP QP of
`mpc.qp`; if a solve fails or is inaccurate (any status but `optimal`, or a solver error), that
hour takes the RBC's action instead (its thermostat and time-of-use battery, the documented safe
fallback), the event is counted in the run's results and the run goes on.
"""

from __future__ import annotations

import json
import logging
from collections import Counter
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from coordbench.agents.rbc import RBCConfig
from coordbench.controller import Controller
from coordbench.envs.cache import cache_dir, cached, dataset_fingerprint, key
from coordbench.envs.hvac import electric_kwh
from coordbench.envs.observations import OBS_INDEX, STATE_BUILDING_NAMES
from coordbench.envs.parallel_env import CENTRAL
from coordbench.registry import register

from . import identify
from .forecast import ForecastErrors, NoisyForecaster, PerfectForecaster
from .qp import DistrictQP, Weights

log = logging.getLogger(__name__)
IDENT_VERSION = 1
_T, _SOC = OBS_INDEX["indoor_temp_c"], OBS_INDEX["soc"]


@dataclass(frozen=True, kw_only=True)
class Excitation:
    """The identification experiment on the train period: the RBC's thermostat with a random
    step dither on every heat pump (uniform in +-`amplitude`, held `hold_h` hours). The RBC alone
    is not enough: its feed-forward follows the weather and its hysteresis follows the indoor
    temperature, so the heating gain c comes out collinear with them (measured on vermont25:
    c = 0.02 K/kWh for a house whose LSTM rises 13 K in one full-power hour)."""

    amplitude: float = 0.3  # heat-pump fraction
    hold_h: tuple[int, int] = (1, 5)  # each dither level lasts a uniform 1..5 hours
    seed: int = 0


class _Dithered(Controller):
    def __init__(self, rbc, excitation: Excitation, n: int):
        self.rbc, self.x = rbc, excitation
        self.rng = np.random.default_rng(excitation.seed)
        self.level, self.left = np.zeros(n), np.zeros(n, dtype=int)

    def reset(self, env):
        self.rbc.reset(env)
        # the dither pushes along the mode's sign (in `both` either way, across the sides)
        self.sign, self.bounds = env.hvac_sign or 1, env.district.hvac_bounds

    def act(self, observations, infos=None):
        out = self.rbc.act(observations, infos)
        new = self.left <= 0
        self.level[new] = self.rng.uniform(-self.x.amplitude, self.x.amplitude, new.sum())
        self.left[new] = self.rng.integers(self.x.hold_h[0], self.x.hold_h[1] + 1, new.sum())
        self.left -= 1
        for i, a in enumerate(self.rbc.agents):
            out[a][0] = np.clip(out[a][0] + self.sign * self.level[i], *self.bounds)
        return out


def _record(env, rbc: RBCConfig, excitation: Excitation) -> identify.ThermalData:
    """One train period under the excitation experiment; cached per district and experiment."""
    from coordbench.runner import simulate

    k = key(IDENT_VERSION, env.district.to_dict(), env.period, asdict(rbc), asdict(excitation),
            dataset_fingerprint(env.district, env.data_dir))

    def compute():
        obs, _ = env.reset()
        temp0 = np.array([obs[a][_T] for a in env.building_agents], dtype=float)
        traces = simulate(_Dithered(rbc.build(env), excitation, env.n_buildings), env)
        return {"temp_c": np.vstack([temp0, traces["indoor_temp_c"]]), "t_out_c": env.period_t_out_c,
                "hvac_kwh": electric_kwh(traces["hvac_action"], env.side_nominal_kw, env.hvac_mode)}

    def read(path):
        with np.load(path) as f:
            return {name: f[name] for name in ("temp_c", "t_out_c", "hvac_kwh")}

    arrays = cached(cache_dir() / f"ident_{env.district.name}_{env.period}_{k}.npz", compute, read=read,
                    write=lambda path, v: np.savez(path, **v))
    return identify.ThermalData(**arrays)  # checks the shapes: a foreign entry fails here, loudly


def _aimed_band(band, margin_k: float):
    """The band the MPC aims for: each house's shrunk by `margin_k` on each side (one band, or (N, 2))."""
    if isinstance(band, np.ndarray):
        return band + np.array([margin_k, -margin_k])
    return (band[0] + margin_k, band[1] - margin_k)


class _MPCBase(Controller):
    """Shared machinery: forecasts, the QP, the per-hour log and the fallback (identification: CentralMPC)."""

    hvac_decided: bool

    def __init__(self, cfg, env):
        self.cfg = cfg
        self.model: identify.ThermalModel | None = None
        self.train_fit: list[dict] = []
        self.qp: DistrictQP | None = None
        self.rbc = cfg.fallback.build(env)
        self.env = env

    # -- control -------------------------------------------------------------------------

    def reset(self, env) -> None:
        if self.model is None and self.hvac_decided:
            raise RuntimeError("the MPC has no thermal model: call fit() on the train period or load() a saved one")
        if env.n_buildings != self.rbc.charge.size:
            raise ValueError(f"controller built for {self.rbc.charge.size} buildings, env has {env.n_buildings}")
        self.env = env
        self.rbc.reset(env)
        self.forecaster = self.cfg.make_forecaster(env)
        both = env.hvac_mode == "both"
        self.qp = DistrictQP(hvac_kw=env.side_nominal_kw["heating"] if both else env.hvac_nominal_kw,
                             cool_kw=env.side_nominal_kw["cooling"] if both else None,
                             battery_kwh=env.battery_capacity_kwh,
                             battery_kw=env.battery_nominal_kw, horizon=self.cfg.horizon,
                             band=_aimed_band(env.house_bands, self.cfg.comfort_margin_k),
                             weights=self.cfg.weights, model=self.model, hvac=self.hvac_decided,
                             hvac_bounds=env.district.hvac_bounds,
                             solver=self.cfg.solver, solver_options=self.cfg.solver_options,
                             equity_weight=self.cfg.equity_weight)
        self.steps: list[dict] = []
        self.temp0 = None
        self.offset = np.zeros(env.n_buildings)
        self._predicted = None  # model's prediction of this hour's temperature, for the offset estimate
        self.hvac_prev = None  # heat-pump fractions applied last hour (the rate penalty's start)

    def _log(self, k: int, sol) -> None:
        self.steps.append({"step": k, "status": sol.status, "objective": sol.objective,
                           "solve_time_ms": sol.solve_time_ms, "fallback": not sol.ok})
        if not sol.ok:
            log.warning("MPC hour %d: solver status %s, using the RBC fallback", k, sol.status)

    def step_log(self) -> list[dict]:
        return list(self.steps)

    def diagnostics(self, env, traces: dict) -> dict:
        """Run summary: solve times (ms), statuses, fallback count; for the heat-pump MPC also the
        model's open-loop RMSE on this period's own closed-loop trajectory."""
        times = np.array([s["solve_time_ms"] for s in self.steps])
        out = {"fallbacks": int(sum(s["fallback"] for s in self.steps)), "hours": len(self.steps),
               "statuses": dict(Counter(s["status"] for s in self.steps)),
               "solve_time_ms_median": float(np.median(times)), "solve_time_ms_p90": float(np.percentile(times, 90)),
               "solve_time_ms_max": float(times.max())}
        if self.model is not None and self.temp0 is not None:
            data = identify.ThermalData(temp_c=np.vstack([self.temp0, traces["indoor_temp_c"]]),
                                        t_out_c=env.period_t_out_c,
                                        hvac_kwh=electric_kwh(traces["hvac_action"], env.side_nominal_kw, env.hvac_mode))
            h = min(self.cfg.horizon, data.t_out_c.size)
            out["model_rmse_1_k"] = identify.rmse_ahead(self.model, data, 1).tolist()
            out[f"model_rmse_{h}_k"] = identify.rmse_ahead(self.model, data, h).tolist()
        if isinstance(self.forecaster, NoisyForecaster):
            out["forecast_errors"] = self.forecaster.summary()
        if env.period == "train":
            out["identification_fit"] = self.train_fit
        return out


@dataclass(frozen=True, kw_only=True)
class _MPCOptions:
    hvac_action = "power"  # not an option: the models and the fallback RBC are in heat-pump power (envs/hvac.py)
    horizon: int = 12  # hours
    weights: Weights = field(default_factory=Weights)
    solver: str = "CLARABEL"  # any cvxpy QP solver; the original study used OSQP
    solver_options: dict = field(default_factory=dict)  # passed to the solver, e.g. {"max_iter": 50}
    forecaster: str = "perfect"  # the SPEC's perfect forecasts (an upper-bound benchmark)
    # seeded errors on those forecasts (mpc/forecast.py); None, or every sigma 0: perfect
    forecast_errors: ForecastErrors | None = None
    fallback: RBCConfig = field(default_factory=RBCConfig)  # safe action when a solve fails; also the identification run
    excitation: Excitation = field(default_factory=Excitation)  # the identification experiment (train period)
    offset_gain: float = 0.5  # offset-free MPC: weight of the newest one-step model error (0 = off)
    comfort_margin_k: float = 0.5  # K: the MPC aims for the band shrunk by this much on each side
    # per K.h of the worst house's comfort slack over the horizon: a min-max term, so that the
    # discomfort the district's tracking costs is not borne by a few houses (0: off; mpc only)
    equity_weight: float = 0.0

    def make_forecaster(self, env):
        if self.forecaster != "perfect":
            raise ValueError(f"unknown forecaster {self.forecaster!r} (known: perfect)")
        if self.forecast_errors is None or self.forecast_errors.perfect:
            return PerfectForecaster(env)
        return NoisyForecaster(env, self.forecast_errors)

    def __post_init__(self):
        import cvxpy as cp

        w = self.equity_weight
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not np.isfinite(w) or w < 0:
            raise ValueError(f"equity_weight must be a number >= 0, got {w!r}")

        if not isinstance(self.solver, str) or self.solver.upper() not in cp.installed_solvers():
            raise ValueError(f"solver {self.solver!r} is not an installed cvxpy solver "
                             f"(installed: {', '.join(sorted(cp.installed_solvers()))})")
        # YAML/CLI overrides arrive as plain dicts.
        if isinstance(self.weights, dict):
            object.__setattr__(self, "weights", Weights(**self.weights))
        if isinstance(self.fallback, dict):
            object.__setattr__(self, "fallback", RBCConfig(**self.fallback))
        if isinstance(self.excitation, dict):
            object.__setattr__(self, "excitation", Excitation(**self.excitation))
        if isinstance(self.forecast_errors, dict):
            known = {f.name for f in fields(ForecastErrors)}
            unknown = sorted(str(k) for k in self.forecast_errors if k not in known)
            if unknown:
                raise ValueError(f"forecast_errors has no key(s) {', '.join(unknown)[:200]} (its keys: "
                                 f"{', '.join(sorted(known))})")
            object.__setattr__(self, "forecast_errors", ForecastErrors(**self.forecast_errors))
        elif self.forecast_errors is not None and not isinstance(self.forecast_errors, ForecastErrors):
            raise ValueError(f"forecast_errors must be a mapping of ForecastErrors' fields or null, "
                             f"got {str(self.forecast_errors)[:100]!r}")


@register("mpc", needs_state=True, drives=("building",))
@dataclass(frozen=True, kw_only=True)
class MPCConfig(_MPCOptions):
    """Centralized MPC: one Clarabel QP over every heat pump and battery (perfect forecasts)."""

    def build(self, env) -> "CentralMPC":
        return CentralMPC(self, env)


class CentralMPC(_MPCBase):
    hvac_decided = True

    # -- identification (train period only) ----------------------------------------------

    def fit(self, env, budget=None, seed: int = 0) -> None:
        if env.period != "train":
            raise ValueError(f"thermal models are identified on the train period only, not {env.period!r}")
        data = _record(env, self.cfg.fallback, self.cfg.excitation)
        self.model = identify.fit(data, both=env.hvac_mode == "both")
        self.train_fit = identify.fit_table(self.model, data, self.cfg.horizon, "train")

    def save(self, folder: Path) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.model.save(folder / "thermal_model.json")
        (folder / "identification_fit.json").write_text(json.dumps(self.train_fit, indent=2))

    def load(self, folder: Path) -> None:
        self.model = identify.ThermalModel.load(Path(folder) / "thermal_model.json")
        self.train_fit = json.loads((Path(folder) / "identification_fit.json").read_text())

    def act(self, observations, infos=None) -> dict:
        env = self.env
        fallback = self.rbc.act(observations, infos)  # stepped every hour to keep its thermostat state
        obs = np.stack([observations[a] for a in env.building_agents]).astype(float)
        temp = obs[:, _T]
        rbc_hvac = np.array([fallback[a][0] for a in env.building_agents], dtype=float)
        if self.temp0 is None:
            self.temp0 = temp.copy()
            self.hvac_prev = rbc_hvac  # the rate penalty starts from where a thermostat would be
        if self._predicted is not None:  # offset-free MPC: low-pass the model's one-step error
            g = self.cfg.offset_gain
            self.offset = (1 - g) * self.offset + g * (temp - self._predicted + self.offset)
        k = env.step_index
        fc = self.forecaster.forecast(k, self.cfg.horizon)
        sol = self.qp.solve(soc0=obs[:, _SOC], other_load_kwh=fc.other_load_kwh, reference_kwh=fc.reference_kwh,
                            temp0_c=temp, t_out_c=fc.t_out_c, offset_k=self.offset, hvac_prev=self.hvac_prev)
        self._log(k, sol)
        if not sol.ok:
            out, hvac = fallback, rbc_hvac
        else:
            battery = np.clip(sol.battery_kwh / env.battery_nominal_kw, -1.0, 1.0)
            out, hvac = {a: np.array([sol.hvac[i], battery[i]], np.float32) for i, a in enumerate(env.building_agents)}, sol.hvac
        self._predicted = self.model.step(temp, fc.t_out_c[0], electric_kwh(hvac, env.side_nominal_kw, env.hvac_mode)) \
            + self.offset
        self.hvac_prev = hvac
        return out


@register("battery_mpc", needs_state=True, drives=("central",), central_agent=True)
@dataclass(frozen=True, kw_only=True)
class BatteryMPCConfig(_MPCOptions):
    """Battery MPC as the `central` agent: every battery from the district state; heat pumps by the RBC thermostat."""

    def build(self, env) -> "BatteryMPC":
        return BatteryMPC(self, env)


class BatteryMPC(_MPCBase):
    """The heat pumps are someone else's (here the RBC thermostat; in the hybrid, learned agents),
    so their consumption over the horizon is forecast by persistence of last hour's, from `state()`."""

    hvac_decided = False

    # No fit and no load: no thermal model, since the battery MPC does not decide heating. Its
    # saved config is for the reader; a rebuilt one needs nothing from it.
    def save(self, folder: Path) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "config.json").write_text(json.dumps(asdict(self.cfg), indent=2, default=str))

    def act(self, observations, infos=None) -> dict:
        env = self.env
        out = self.rbc.act(observations, infos)  # the thermostat for the buildings; its battery is the fallback
        state = np.asarray(observations[CENTRAL], dtype=float)
        per_building = state[: len(STATE_BUILDING_NAMES) * env.n_buildings].reshape(env.n_buildings, -1)
        soc = per_building[:, STATE_BUILDING_NAMES.index("soc")]
        hvac_now = per_building[:, STATE_BUILDING_NAMES.index("hvac_kwh")].sum()
        k = env.step_index
        fc = self.forecaster.forecast(k, self.cfg.horizon)
        sol = self.qp.solve(soc0=soc, other_load_kwh=fc.other_load_kwh + hvac_now, reference_kwh=fc.reference_kwh)
        self._log(k, sol)
        if sol.ok:
            out[CENTRAL] = np.clip(sol.battery_kwh / env.battery_nominal_kw, -1.0, 1.0).astype(np.float32)
        return out
