"""The one runner: simulate a controller on a district's train and test periods, record traces,
compute metrics, write the run folder."""

from __future__ import annotations

import dataclasses
import json
import logging
import random
import shutil
import sys
import time
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path

import numpy as np
import pandas as pd

from coordbench.envs.cache import atomic_write, cache_dir, cached, dataset_fingerprint, key
from coordbench.envs.calibrate import design_load_kw
from coordbench.envs.district import load_district
from coordbench.envs.hvac import DEFAULT_HVAC_ACTION, needs_design_load
from coordbench.envs.parallel_env import DistrictParallelEnv
from coordbench.envs.reward import PROTOCOL_REWARD, RewardConfig, margins
from coordbench.envs.reference import describe, make_reference
from coordbench.envs.simulation import STEP_FIELDS, window
from coordbench.envs.uncontrolled import run_baseline

from . import registry
from .budgets import get_budget
from .checkpoints import TrainingCheckpoint, checkpoint_path, live_training_dir
from .controller import check_contract
from .inputs import coverage
from .logs import logger_choice, run_label, training_log
from .metrics import YARDSTICK, period_metrics
from .results import TRACE_COLUMNS, check_run_dir, code_version, machine, write_run

log = logging.getLogger(__name__)
PERIODS = ("train", "test")
RBC_CACHE_VERSION = 1


@dataclass(frozen=True, kw_only=True)
class RunConfig:
    """One run: a controller on a district for one seed."""

    controller: str
    district: str = "vermont25"
    seed: int = 0
    budget: str = "quick"
    reference: str = "constant_mean"
    options: dict = field(default_factory=dict)  # overrides of the controller's config dataclass
    backend: str = "fast"  # who steps the period: "fast" (envs/fast.py), "stacked" or "citylearn" (envs/parallel_env.py)
    # Training data: a controller that learns or identifies fits on the first `train_days` days of
    # the train period only (that stretch's own baseline and reference, as a deployment with D days
    # of data would have); train metrics stay on the whole period. None: all of it.
    train_days: int | None = None

    def __post_init__(self):
        from .results import shown

        seed = self.seed
        if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed <= MAX_SEED:
            raise ValueError(f"seed must be a whole number in [0, 2**32 - 1] (numpy's seed range), got {shown(seed)}")
        days = self.train_days
        if days is not None and (not isinstance(days, int) or isinstance(days, bool) or not 1 <= days <= 366):
            raise ValueError(f"train_days must be a whole number of days in [1, 366], got {shown(days)}")

    def record(self) -> dict:
        """The run as its folder records it (config.json `run`): a field added since, at its
        default, is left out, so the run folders written before it read as the same run."""
        out = asdict(self)
        if out["train_days"] is None:
            del out["train_days"]
        return out


MAX_SEED = 2**32 - 1


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    if "torch" in sys.modules:
        sys.modules["torch"].manual_seed(seed)


def simulate(controller, env: DistrictParallelEnv, progress=None) -> dict[str, np.ndarray]:
    """Run one episode; returns (K, N) arrays of STEP_FIELDS plus the actions the env applied
    (after clipping to the action boxes, in the controller's units), `observations` (K, N, O), the
    building agents' observations each action was chosen on, and `clipped_actions`, the number of
    action values the env had to clip."""
    obs, infos = env.reset()
    controller.reset(env)
    rows = {f: [] for f in STEP_FIELDS + ("hvac_action", "battery_action", "observations")}
    while env.agents:
        rows["observations"].append([obs[a] for a in env.building_agents])
        actions = controller.act(obs, infos)
        obs, _, _, _, infos = env.step(actions)
        for f in STEP_FIELDS:
            rows[f].append([infos[a][f] for a in env.building_agents])
        hvac, battery = env.applied_actions
        rows["hvac_action"].append(hvac)
        rows["battery_action"].append(battery)
        if progress is not None:
            progress.update(1)
    out = {k: np.asarray(v, dtype=float) for k, v in rows.items()}
    out["clipped_actions"] = sum(info["clipped_actions"] for info in infos.values())
    return out


def env_options(controller_cfg) -> dict:
    """The env a controller acts in, from its config's `hvac_action` (what the hvac action means,
    envs/hvac.py; an option of the learners, a constant of the RBC and the MPCs) and
    `comfort_credit`, `tracking_credit` and `w_track` (envs/reward.py; "shared", "shared" and 1/12
    unless a variant or an option says otherwise), and `observe_loop` (envs/observations.py: the
    setpoint loop's state in the observations) and a learner's `comfort_margin_k` (envs/reward.py:
    the agents' comfort margin), recorded only where they are on, so a run's record from before
    the option reads as it did."""
    opts = {"hvac_action": getattr(controller_cfg, "hvac_action", None) or DEFAULT_HVAC_ACTION,
            "comfort_credit": getattr(controller_cfg, "comfort_credit", "shared"),
            "tracking_credit": getattr(controller_cfg, "tracking_credit", "shared"),
            "w_track": float(getattr(controller_cfg, "w_track", RewardConfig.w_track))}
    if getattr(controller_cfg, "observe_loop", False):
        opts["observe_loop"] = True
    # the learners' reward margin; the MPC's own `comfort_margin_k` narrows its QP's band, not the reward
    margin = getattr(controller_cfg, "comfort_margin_k", 0.0) if registry.learns(controller_cfg) else 0.0
    if margins(margin) != (0.0, 0.0):
        opts["comfort_margin_k"] = margin
    return opts


def _make_env(district, period, cfg: RunConfig, data_dir, central: bool, opts: dict) -> DistrictParallelEnv:
    return DistrictParallelEnv(district=district, period=period, central_agent=central, reference=cfg.reference,
                               run_seed=cfg.seed,
                               data_dir=data_dir, hvac_action=opts["hvac_action"],
                               reward=reward_config(opts), backend=cfg.backend,
                               observe_loop=opts.get("observe_loop", False))


def reward_config(opts: dict) -> RewardConfig:
    """The reward of the env options `env_options` gives."""
    return RewardConfig(comfort_credit=opts["comfort_credit"], tracking_credit=opts["tracking_credit"],
                        w_track=opts["w_track"],
                        comfort_margin_k=tuple(m) if isinstance(m := opts.get("comfort_margin_k", 0.0), list) else m)


def run_district(cfg: RunConfig):
    """The district a run simulates: `cfg.district`, and with `cfg.train_days` its load-curve
    calibration (envs/calibrate.py) on those first days only, so that no input the controller
    was fitted with has seen the rest of the train period."""
    district = load_district(cfg.district)
    if cfg.train_days is None:
        return district
    train = district.period("train")
    if cfg.train_days > train.days:
        raise ValueError(f"train_days {cfg.train_days} is more than the {train.days} days of {district.name}'s train period")
    return dataclasses.replace(district, calibration_days=cfg.train_days)


def fit_district(cfg: RunConfig, district, spec, opts: dict):
    """The district a controller fits on: `district` itself, or with `cfg.train_days` its train
    period cut to that many days from its start (one-line ValueError if longer than the period)."""
    if cfg.train_days is None:
        return district
    train = district.period("train")
    if cfg.train_days > train.days:
        raise ValueError(f"train_days {cfg.train_days} is more than the {train.days} days of {district.name}'s train period")
    periods = dict(district.periods)
    periods["train"] = dataclasses.replace(train, days=cfg.train_days)
    return dataclasses.replace(district, periods=periods)


def _rbc_cache_path(district, period: str, reference: str, data_dir) -> Path:
    k = key(RBC_CACHE_VERSION, district.to_dict(), period, reference, asdict(registry.get(YARDSTICK).make_config()),
            dataset_fingerprint(district, data_dir))
    return cache_dir() / f"rbc_{district.name}_{period}_{k}.npy"


def rbc_loads(district, period: str, data_dir=None, reference: str = "constant_mean") -> np.ndarray:
    """Per-building net load of the default RBC, (K, N): the spatial-variability yardstick; cached."""
    district = load_district(district)

    def compute():
        env = DistrictParallelEnv(district=district, period=period, reference=reference, data_dir=data_dir,
                                  hvac_action="power")
        return simulate(registry.get(YARDSTICK).make_config().build(env), env)["net_load_kwh"]

    def read(path):
        loads = np.load(path)
        if loads.shape != (window(district, period).steps, district.n_buildings):
            raise ValueError(f"shape {loads.shape} does not match the district and period")
        return loads

    return cached(_rbc_cache_path(district, period, reference, data_dir), compute, read=read, write=np.save)


def _tidy(period: str, traces: dict[str, np.ndarray], reference: np.ndarray, baseline_load: np.ndarray) -> pd.DataFrame:
    k, n = traces["net_load_kwh"].shape
    cols = {"period": np.repeat(period, k * n), "step": np.repeat(np.arange(k), n), "building": np.tile(np.arange(n), k)}
    for f in TRACE_COLUMNS[3:]:
        if f == "reference_kwh":
            cols[f] = np.repeat(reference, n)
        elif f == "baseline_net_load_kwh":
            cols[f] = baseline_load.ravel()
        else:
            cols[f] = traces[f].ravel()
    return pd.DataFrame(cols, columns=list(TRACE_COLUMNS))


def _is_yardstick(cfg: RunConfig) -> bool:
    """The default RBC: its own loads are the spatial-variability yardstick."""
    return cfg.controller == YARDSTICK and not cfg.options


def _period_metrics(district, period: str, cfg: RunConfig, traces: dict, reference, baseline, data_dir) -> dict:
    if _is_yardstick(cfg):
        rbc = traces["net_load_kwh"]  # the default RBC is its own yardstick: keep it for the others
        atomic_write(_rbc_cache_path(district, period, cfg.reference, data_dir), lambda tmp: np.save(tmp, rbc))
    else:
        rbc = rbc_loads(district, period, data_dir, cfg.reference)
    return period_metrics(load=traces["net_load_kwh"], temp_c=traces["indoor_temp_c"], reference=reference,
                          baseline_load=baseline.traces["net_load_kwh"], rbc_load=rbc, band=district.house_bands,
                          dt_h=district.seconds_per_step / 3600, reward=PROTOCOL_REWARD)


_RUN_KINDS = {"controller": (str, "a string"), "district": (str, "a string"), "seed": (int, "an integer"),
              "budget": (str, "a string"), "reference": (str, "a string"), "options": (dict, "a mapping"),
              "backend": (str, "a string"), "train_days": (int, "a whole number of days")}


def run_config_from_record(run, where: Path, *, prefix: str = "run.") -> RunConfig:
    """The RunConfig that `run` (a run folder's config.json `run`, or a run file: `prefix` "")
    holds, its keys, value types and values checked (RunFileError naming `where` and the key)."""
    from coordbench.envs.backends import BACKENDS
    from coordbench.envs.reference import REFERENCES

    from .results import RunFileError, shown

    if not isinstance(run, dict):
        raise RunFileError(f"{where}: {prefix.rstrip('.') or 'the file'} is not an object")
    known = [f.name for f in fields(RunConfig)]
    unknown = sorted(k for k in run if k not in known)
    if unknown:
        raise RunFileError(f"{where}: {prefix.rstrip('.') or 'the file'} has unknown key(s) {shown(unknown)} "
                           f"(known: {', '.join(known)})")
    for f in fields(RunConfig):
        if f.name not in run:
            if f.default is MISSING and f.default_factory is MISSING:
                raise RunFileError(f"{where}: {prefix}{f.name} is missing")
            continue
        value, (kind, said) = run[f.name], _RUN_KINDS[f.name]
        if value is None and f.default is None:  # an optional field left at its default (train_days)
            continue
        if not isinstance(value, kind) or isinstance(value, bool):
            raise RunFileError(f"{where}: {prefix}{f.name} must be {said}, not {shown(value)}")
    for key, allowed in (("reference", REFERENCES), ("backend", BACKENDS)):
        if key in run and run[key] not in allowed:
            raise RunFileError(f"{where}: {prefix}{key} is {shown(run[key])}, not one of {', '.join(allowed)}")
    if "reference" not in run and isinstance(run.get("district", "vermont25"), str):  # a run file: the district's
        try:
            run = {**run, "reference": load_district(run.get("district", "vermont25")).reference_name}
        except (ValueError, OSError):
            pass  # the district's own error comes when the run builds it
    try:
        return RunConfig(**run)
    except ValueError as err:
        raise RunFileError(f"{where}: {prefix}{err}") from None


# The flags that say what a controller is (what it drives and sees), compared between a run's record and
# the controller its config names today; `seeds_together` says only how seeds may be trained.
IDENTITY_FLAGS = ("learns", "on_policy", "needs_state", "drives", "central_agent", "passive")


def setting_differences(record: dict, cfg: RunConfig, where: Path, *, exact: bool = False) -> list[str]:
    """The settings of the run `record` (config.json: its controller config and env options) that
    differ from what `cfg`'s controller resolves to today, as `key=recorded (now value)`. A setting
    added since and absent from the record counts at its default (what the code did before the
    setting existed). With `exact`, also the recorded settings that today's controller has not."""
    from .results import RunFileError, shown

    parts = {}
    for key in ("controller_config", "env_options"):
        value = record.get(key)
        if value is not None and not isinstance(value, dict):
            raise RunFileError(f"{where}: {key} is not an object")
        parts[key] = value or {}
    spec = registry.get(cfg.controller)
    controller_cfg = spec.make_config(cfg.options)
    now = json.loads(json.dumps({**asdict(controller_cfg), **({} if spec.passive else env_options(controller_cfg))}))
    then = {**parts["controller_config"], **parts["env_options"]}
    added = {f.name: f.default for f in fields(controller_cfg) if f.default is not MISSING}
    added.update({k: v for k, v in spec.preset_options.items() if k in added})  # a preset's own values
    added = json.loads(json.dumps({**added, "tracking_credit": RewardConfig.tracking_credit}))
    differ = [f"{k}={shown(then.get(k))} (now {shown(v)})" for k, v in now.items()
              if _as_now(then[k] if k in then else added.get(k, _ABSENT), v, _nested_defaults(controller_cfg, k)) != v]
    if exact:
        differ += [f"{k}={shown(then[k])} (not a setting of {cfg.controller})" for k in then if k not in now]
    return differ


_ABSENT = object()  # a setting neither recorded nor added since with a default


def _nested_defaults(controller_cfg, name: str) -> dict | None:
    """The defaults of a setting that is itself a config (the MPC's `fallback` RBC, its `weights`),
    as plain data; None for any other setting."""
    value = getattr(controller_cfg, name, None)
    if not dataclasses.is_dataclass(value) or isinstance(value, type):
        return None
    try:
        return json.loads(json.dumps(asdict(type(value)()), default=str))
    except TypeError:  # a config without defaults for every field
        return None


def _as_now(recorded, now, defaults: dict | None):
    """A recorded nested config read as today's keys, as a top-level setting is: a key added since
    counts at its default, a key that no longer exists is not compared."""
    if defaults is None or not isinstance(recorded, dict) or not isinstance(now, dict):
        return recorded
    return {k: recorded[k] if k in recorded else defaults.get(k, _ABSENT) for k in now}


def _structure_difference(saved, fresh, at: str) -> str | None:
    """Where the saved state (nested dicts, lists, tensors) differs in structure or shape from the freshly built
    controller's, or None."""
    import torch

    if isinstance(fresh, torch.Tensor):
        if not isinstance(saved, torch.Tensor):
            return f"{at} is not a tensor"
        if saved.shape != fresh.shape or saved.dtype != fresh.dtype:
            return f"{at} is {tuple(saved.shape)} {saved.dtype}, this config's network {tuple(fresh.shape)} {fresh.dtype}"
        return None
    if isinstance(fresh, dict):
        if not isinstance(saved, dict) or sorted(map(str, saved)) != sorted(map(str, fresh)):
            return f"{at} does not hold {sorted(map(str, fresh))[:8]}"
        return next((d for k in fresh if (d := _structure_difference(saved[k], fresh[k], f"{at}[{k!r}]"))), None)
    if isinstance(fresh, (list, tuple)):
        if not isinstance(saved, (list, tuple)) or len(saved) != len(fresh):
            return f"{at} does not hold {len(fresh)} entries"
        return next((d for i, (a, b) in enumerate(zip(saved, fresh))
                     if (d := _structure_difference(a, b, f"{at}[{i}]"))), None)
    return None


def _load_saved(controller, folder: Path) -> None:
    """`controller.load(folder)`, after checking that a saved network (checkpoint.pt) has the shapes of the
    one the recorded config builds; a one-line RunFileError naming the file otherwise."""
    from .results import RunFileError, cut

    checkpoint = folder / "checkpoint.pt"
    if hasattr(controller, "module_states") and checkpoint.is_file():
        import torch

        try:
            saved = torch.load(checkpoint, weights_only=True)  # tensors and plain values only: never code
        except Exception as err:  # noqa: BLE001 - truncated, empty or not a torch file: all unusable
            raise RunFileError(f"{checkpoint}: not a saved network ({type(err).__name__}: "
                               f"{cut(str(err).splitlines()[0] if str(err) else '')})") from None
        difference = _structure_difference(saved, controller.module_states(), "checkpoint")
        if difference:
            raise RunFileError(f"{checkpoint}: not the network of this run's config: {difference}")
    try:
        controller.load(folder)
    except Exception as err:  # noqa: BLE001 - the controller's own reader met a file it cannot use
        first = str(err).splitlines()[0] if str(err) else ""
        raise RunFileError(f"{folder}: the saved controller cannot be loaded ({type(err).__name__}: "
                           f"{cut(first)})") from None


def _check_record(recorded, cfg: RunConfig, spec, where: Path) -> None:
    """That the run folder's record agrees with itself and with today's controller of its name: its capability
    flags, its controller config and env options, and the controller config its saved controller holds."""
    from .results import RunFileError, cut, read_json, shown

    record = recorded.config
    flags = record.get("controller_flags")
    if flags is not None:
        if not isinstance(flags, dict):
            raise RunFileError(f"{where}: controller_flags is not an object")
        now = json.loads(json.dumps(spec.flags()))
        differ = [f"{k}={shown(flags[k])} (now {shown(now[k])})" for k in IDENTITY_FLAGS
                  if k in flags and k in now and flags[k] != now[k]]
        if differ:
            raise RunFileError(f"{where}: run.controller {cfg.controller!r} is not the controller this run recorded: "
                               f"its capability flags differ ({', '.join(differ)})")
    differ = setting_differences(record, cfg, where, exact=True)
    if differ:
        raise RunFileError(f"{where}: run.controller {cfg.controller!r} with run.options resolves to other settings "
                           f"than the run recorded: {cut(', '.join(differ))}")
    saved = recorded.path / "controller" / "config.json"
    if saved.is_file() and isinstance(record.get("controller_config"), dict):
        kept = read_json(saved)
        keys = sorted(set(kept) | set(record["controller_config"]))
        def value(d, k):
            return shown(d[k]) if k in d else "missing"

        differ = [f"{k}={value(kept, k)} (config.json: {value(record['controller_config'], k)})" for k in keys
                  if kept.get(k, _ABSENT) != record["controller_config"].get(k, _ABSENT)]
        if differ:
            raise RunFileError(f"{saved}: the saved controller's config differs from the run's record: "
                               f"{cut(', '.join(differ))}")


def evaluate(run_dir: str | Path, data_dir: str | Path | None = None, inputs: bool = False) -> dict:
    """Reload a run's saved controller (checkpoint, thermal models) and simulate the test period
    again, without any training or identification; returns the test metrics. With `inputs`, the
    train period too, and the metrics get the input check (`inputs`, as a learner's run records
    it: coordbench/inputs.py), also for run folders written before runs recorded it.

    Before simulating, the run folder must agree with itself (RunFileError naming the file and
    what differs otherwise): its recorded controller, capability flags, settings and saved
    controller; its metrics finite; its traces.csv, if kept, complete and finite."""
    from .results import RunFileError, read_run

    run_dir = Path(run_dir)
    recorded = read_run(run_dir)
    where = run_dir / "config.json"
    cfg = run_config_from_record(recorded.config["run"], where)
    spec = registry.get(cfg.controller)
    if spec.passive:
        raise ValueError(f"{cfg.controller!r} is passive: there is nothing to reload")
    district = run_district(cfg)
    if json.loads(json.dumps(district.to_dict(), default=str)) != recorded.config["district"]:
        raise ValueError(f"district {district.name!r} differs from the one recorded in {run_dir}")
    try:
        controller_cfg = spec.make_config(cfg.options)
    except ValueError as err:
        raise RunFileError(f"{where}: run.options: {err}") from None
    _check_record(recorded, cfg, spec, where)
    if recorded.problem:
        raise RunFileError(recorded.problem)
    if recorded.has_traces:
        recorded.traces  # noqa: B018 - read, and so checked: complete and finite
    seed_everything(cfg.seed)
    env = _make_env(district, "test", cfg, data_dir, spec.central_agent, env_options(controller_cfg))
    controller = spec.build(controller_cfg, env)
    _load_saved(controller, run_dir / "controller")
    traces = simulate(controller, env)
    out = _period_metrics(district, "test", cfg, traces, env.reference_kwh, run_baseline(district, "test", data_dir),
                          data_dir)
    if inputs:
        train_env = _make_env(district, "train", cfg, data_dir, spec.central_agent, env_options(controller_cfg))
        train = simulate(controller, train_env)["observations"]
        out["inputs"] = coverage(train, traces["observations"], list(env.observation_names),
                                 controller.input_normalizer())
    return out


def run(cfg: RunConfig, out: str | Path, data_dir: str | Path | None = None, progress: bool = False,
        replace: bool = False) -> dict:
    """Run `cfg`, write the run folder `out`, return its metrics. `out` may be new, empty, or a
    finished run folder of the same config; `replace` allows one of another config (moved aside)."""
    check_run_dir(out, cfg.record(), replace=replace)  # before hours of training, not after
    with run_label(f"{cfg.controller} seed {cfg.seed}"):
        t0 = time.perf_counter()
        metrics = _run(cfg, out, data_dir, progress)
        log.info("wrote %s (%.0f s)", out, time.perf_counter() - t0)
        return metrics


def run_seeds(cfgs: list[RunConfig], outs: list, data_dir: str | Path | None = None, progress: bool = False,
              replace: bool = False) -> list[dict]:
    """Train the seeds of one learner together, then write each seed's run folder as `run` would.

    One process, one district copy per seed stepped in turn, the seeds' networks stacked into one
    update (the controller's `seeds_together` flag: `build_seeds`, `fit_seeds`, `seed_view`); each
    seed keeps its own random streams, so it learns what it would learn alone. Each run folder
    records the seeds it was trained with (`training.trained_with_seeds` in config.json)."""
    if len(cfgs) != len(outs) or not cfgs:
        raise ValueError("run_seeds needs one run folder per config")
    first = cfgs[0]
    if any(c.record() | {"seed": 0} != first.record() | {"seed": 0} for c in cfgs) or len({c.seed for c in cfgs}) < len(cfgs):
        raise ValueError("seeds trained together must share every run option but the seed, and differ in the seed")
    spec = registry.get(first.controller)
    if not spec.seeds_together:
        raise ValueError(f"controller {first.controller!r} cannot train seeds together (its seeds_together flag is off)")
    for cfg, out in zip(cfgs, outs):
        check_run_dir(out, cfg.record(), replace=replace)
    seeds = [c.seed for c in cfgs]
    with run_label(f"{first.controller} seeds {','.join(map(str, seeds))}"):
        t0 = time.perf_counter()
        controller_cfg = spec.make_config(first.options)
        district = run_district(first)
        version = code_version()
        opts = _derived_data(first, spec, controller_cfg, district, data_dir)
        seed_everything(first.seed)
        fit_on = fit_district(first, district, spec, opts)
        envs = [_make_env(fit_on, "train", c, data_dir, spec.central_agent, opts) for c in cfgs]
        group = controller_cfg.build_seeds(envs)
        budget = get_budget(first.budget)
        log.info("training seeds %s together for %d steps of the %s budget", seeds, budget.train_steps, budget.name)
        wall, checkpoint = _train(
            lambda ck: group.fit_seeds(envs, budget=budget, seeds=seeds, checkpoint=ck), outs,
            Path(outs[0]).parent / f"seeds_{'-'.join(map(str, seeds))}",
            {"runs": [c.record() for c in cfgs], "code_version": version}, resumable=True)
        metrics = []
        for i, (cfg, out) in enumerate(zip(cfgs, outs)):
            with run_label(f"{cfg.controller} seed {cfg.seed}"):
                metrics.append(_run(cfg, out, data_dir, progress,
                                    trained=(group.seed_view(i, envs[i]), wall, seeds, version)))
                log.info("wrote %s", out)
        checkpoint.remove()
        log.info("seeds %s of %s written (%.0f s)", seeds, first.controller, time.perf_counter() - t0)
        return metrics


def _train(fit, outs: list, base: Path, tag: dict, resumable: bool) -> tuple[dict, TrainingCheckpoint | None]:
    """`fit(checkpoint)` with the per-episode record going to each run folder's live training
    folder and, when `resumable`, a checkpoint beside `base` (resumed if it names `tag`).
    Returns the wall times (`fit_s`, summed over resumed attempts, and `fit_resumed_s`) and the
    checkpoint, to remove once the run folders are written."""
    checkpoint = TrainingCheckpoint(checkpoint_path(base), tag=tag) if resumable else None
    if not checkpoint_path(base).is_file():  # a fresh training: no stale record of another attempt
        for out in outs:
            shutil.rmtree(live_training_dir(out), ignore_errors=True)
    live = [live_training_dir(o) for o in outs]
    t0 = time.perf_counter()
    with training_log(live if len(live) > 1 else live[0], logger_choice()):
        fit(checkpoint)
    wall = {"fit_s": time.perf_counter() - t0}
    if checkpoint is not None and checkpoint.prior_s:  # a resumed training: count every attempt
        wall["fit_resumed_s"] = checkpoint.prior_s
        wall["fit_s"] += checkpoint.prior_s
    return wall, checkpoint


def _derived_data(cfg: RunConfig, spec, controller_cfg, district, data_dir) -> dict:
    """The cached data a run needs, computed before seeding; returns the env options."""
    # Computing it (CityLearn's sizing and baseline runs draw on Python's and torch's RNGs) after
    # seeding would make a run on a cold cache differ from one on a warm cache.
    opts = env_options(controller_cfg)
    for period in PERIODS:
        run_baseline(district, period, data_dir)
        if not _is_yardstick(cfg):
            rbc_loads(district, period, data_dir, cfg.reference)
    if cfg.train_days is not None and not spec.passive:
        run_baseline(fit_district(cfg, district, spec, opts), "train", data_dir)
    if needs_design_load(opts["hvac_action"], district.hvac_mode) and not spec.passive:
        design_load_kw(district, data_dir)  # the per-house calibration on the train period
    return opts


def _run(cfg: RunConfig, out, data_dir, progress: bool, trained=None) -> dict:
    """`trained`: (controller, wall times, seeds, code version at the training's start) of a
    controller already trained with other seeds (run_seeds)."""
    spec = registry.get(cfg.controller)
    controller_cfg = spec.make_config(cfg.options)
    budget = get_budget(cfg.budget)
    district = run_district(cfg)
    wall = {}  # seconds: training/identification, and each period's frozen episode
    controller, checkpoint, trained_with = None, None, [cfg.seed]
    # `version`: the code at the start (of the training, for seeds trained together), the code that
    # produced the numbers, since a running process keeps the modules it imported.
    if trained is None:
        version = code_version()
    else:
        controller, fit_wall, trained_with, version = trained
        check_contract(controller, cfg.controller)
        wall.update(fit_wall)
    opts = _derived_data(cfg, spec, controller_cfg, district, data_dir)
    seed_everything(cfg.seed)
    metrics, frames, diagnostics, step_logs, observations = {}, [], {}, [], {}
    central = spec.central_agent
    for period in PERIODS:
        baseline = run_baseline(district, period, data_dir)
        if spec.passive:
            env = None
            traces = {**baseline.traces, "hvac_action": np.full_like(baseline.traces["net_load_kwh"], np.nan),
                      "battery_action": np.zeros_like(baseline.traces["net_load_kwh"])}
            reference = make_reference(cfg.reference, district).values(baseline)
        else:
            env = _make_env(district, period, cfg, data_dir, central, opts)
            if controller is None:
                # built on the env it fits on: a learner sizes its training randomisations to its period
                fit_env = env if cfg.train_days is None else \
                    _make_env(fit_district(cfg, district, spec, opts), period, cfg, data_dir, central, opts)
                controller = spec.build(controller_cfg, fit_env)
                if controller.overrides("fit"):  # training, or the MPC's model identification: train period only
                    if spec.learns:
                        log.info("training for %d steps of the %s budget", budget.train_steps, budget.name)
                    fit_wall, checkpoint = _train(
                        lambda ck: controller.fit(fit_env, budget=budget, seed=cfg.seed,
                                                  **({"checkpoint": ck} if ck is not None else {})),
                        [out], Path(out), {"run": cfg.record(), "code_version": version}, controller.resumable)
                    wall.update(fit_wall)
            bar = None
            if progress:
                from tqdm import tqdm

                bar = tqdm(total=env.window.steps, desc=f"{cfg.controller} {period}", leave=False, disable=None)
            t0 = time.perf_counter()
            traces = simulate(controller, env, bar)
            wall[f"{period}_episode_s"] = time.perf_counter() - t0
            if bar is not None:
                bar.close()
            reference = env.reference_kwh
            summary = controller.diagnostics(env, traces)
            if summary:
                diagnostics[period] = summary
            rows = controller.step_log()
            if rows:
                step_logs.append(pd.DataFrame(rows).assign(period=period))
        metrics[period] = _period_metrics(district, period, cfg, traces, reference, baseline, data_dir)
        metrics[period]["clipped_actions"] = int(traces.get("clipped_actions", 0))
        if period in diagnostics:
            metrics[period]["controller"] = diagnostics[period]
        frames.append(_tidy(period, traces, reference, baseline.traces["net_load_kwh"]))
        if spec.learns:
            observations[period] = traces["observations"]
    if spec.learns:  # the test period's inputs against the training's (coordbench/inputs.py)
        metrics["test"]["inputs"] = coverage(observations["train"], observations["test"], list(env.observation_names),
                                             controller.input_normalizer())
    import citylearn

    config = {
        "run": cfg.record(),
        "reference": describe(make_reference(cfg.reference, district)),
        "controller_config": asdict(controller_cfg),
        "controller_flags": spec.flags(),
        "env_options": None if spec.passive else opts,
        "district": district.to_dict(),
        "budget": asdict(budget),
        "code_version": version,
        "wall_time_s": wall,
        "training": {"trained_with_seeds": list(trained_with)},  # several: trained together (fit_s is the group's)
        "citylearn_version": citylearn.__version__,
        "machine": machine(),
    }
    now = code_version()
    if now != version:  # the checkout changed while this ran: both are recorded, the start's is the run's
        log.warning("the checkout changed during the run: it started at %s and is now at %s; the run records "
                    "the first (code_version) and the second (code_version_at_write)", version, now)
        config["code_version_at_write"] = now
    write_run(out, config=config, traces=pd.concat(frames, ignore_index=True), metrics=metrics,
              controller_log=pd.concat(step_logs, ignore_index=True) if step_logs else None,
              save_controller=controller.save if controller is not None and controller.overrides("save") else None,
              training_dir=live_training_dir(out))
    if checkpoint is not None:
        checkpoint.remove()  # the run folder holds everything now
    shutil.rmtree(live_training_dir(out), ignore_errors=True)
    return metrics
