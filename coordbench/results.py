"""The one results format: a run folder per (controller, district, seed).

    RUN/config.json    resolved config, seed, code version, package versions
    RUN/traces.csv     tidy per-step table: period, step, building, net_load_kwh, ...
    RUN/metrics.json   per period: nmbe, cvrmse, exceedance_pct, discomfort_kh, sv_med_kwh, the protocol's
                       return (return, return_tracking, return_comfort), per_building,
                       and `controller`: the controller's own diagnostics (e.g. MPC fallbacks, solve times)
    RUN/controller_log.csv  optional per-step controller record (e.g. MPC status, objective, solve time)
    RUN/controller/    optional saved controller (thermal models, checkpoints), reloadable
    RUN/training/      a learner's per-episode record: training.csv (return, its tracking and comfort
                       parts, losses, jan_* scores of the frozen policy every few episodes) and,
                       only with `--logger csv|tensorboard|wandb`, torchrl/ (the same scalars
                       through TorchRL's logger, at env steps)

A run folder appears only once complete (written beside it, then renamed into place), so an
interrupted run leaves nothing that a table would read.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import uuid
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import pandas as pd

from .metrics import RETURN_METRICS, protocol_return

TRACE_COLUMNS = ("period", "step", "building", "net_load_kwh", "indoor_temp_c", "hvac_kwh", "battery_kwh", "soc",
                 "pv_kwh", "reference_kwh", "baseline_net_load_kwh", "hvac_action", "battery_action")


# Committed results, not code: a leaderboard writing into the checkout's study folder rewrites
# its tables, which must not mark the next run's code as locally changed.
RESULTS_PATHSPEC = ":(exclude)benchmarks/study"


def code_version(root: Path | None = None) -> str:
    """Git commit of the coordbench checkout `root` (default: this one), with '-dirty' for local
    changes to tracked files outside the committed studies; else the package version."""
    here = root or Path(__file__).resolve().parent.parent
    try:
        rev = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        if rev.returncode == 0:
            dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no", "--",
                                    ".", RESULTS_PATHSPEC], capture_output=True, text=True, timeout=5).stdout.strip()
            return rev.stdout.strip() + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    from importlib.metadata import PackageNotFoundError, version

    try:
        return f"coordbench-{version('coordbench')}"
    except PackageNotFoundError:
        return "unknown"


def machine() -> dict:
    """What computed the run, beside the code: the CPU, the kernels torch dispatched to and the
    libraries' versions. A closed loop can amplify float rounding: the same code and data gave the
    MPC's February 64.50 K.h per house on one 2-core machine and 63.92 on another (docs/results.md)."""
    import platform

    import numpy as np
    import torch

    cpu = platform.processor() or platform.machine()
    try:
        names = [ln.split(":", 1)[1].strip() for ln in Path("/proc/cpuinfo").read_text().splitlines()
                 if ln.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    return {"cpu": cpu, "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(), "torch": torch.__version__,
            "numpy": np.__version__, "torch_threads": torch.get_num_threads()}


def is_complete(run_dir: str | Path) -> bool:
    return (Path(run_dir) / "metrics.json").is_file()


from .text import SHOWN, cut, shown  # noqa: E402,F401 - quoted values in errors (re-exported)


class RunFolderError(ValueError):
    """An output path coordbench will not write to (it holds something coordbench did not write)."""


class RunFileError(ValueError):
    """A file of a run folder that does not hold what coordbench writes there (named in the message)."""




def read_json(path: str | Path) -> dict:
    """A JSON object from `path`; RunFileError naming the file if it is unreadable, not UTF-8, not JSON or not
    an object."""
    path = Path(path)
    try:
        value = json.loads(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise RunFileError(f"{path}: cannot be read ({err.strerror or type(err).__name__})") from None
    except UnicodeDecodeError:
        raise RunFileError(f"{path}: not UTF-8 text, so not the JSON coordbench writes") from None
    except json.JSONDecodeError as err:
        raise RunFileError(f"{path}: not valid JSON ({err.msg} at line {err.lineno} column {err.colno})") from None
    except RecursionError:
        raise RunFileError(f"{path}: not the JSON coordbench writes (nested too deeply)") from None
    if not isinstance(value, dict):
        raise RunFileError(f"{path}: a JSON {type(value).__name__}, not the object coordbench writes")
    return value


def _number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _dict_at(record: dict, dotted: str):
    """record[a][b]... for dotted 'a.b'; None when some part is missing or not an object."""
    value = record
    for part in dotted.split("."):
        if not isinstance(value, dict) or part not in value:
            return None
        value = value[part]
    return value


# What the table and its report read from a run's files, each checked before anything reads it.
# The metrics of each period that the table (leaderboard.COLUMNS) and `evaluate` read.
TABLE_METRICS = {"train": ("nmbe", "cvrmse", "exceedance_pct", "discomfort_kh"),
                 "test": ("nmbe", "cvrmse", "exceedance_pct", "discomfort_kh", "sv_med_kwh")}
PER_BUILDING = ("cvrmse", "exceedance_pct", "discomfort_kh", "mean_load_kwh")
# The protocol's return and its parts (`RETURN_METRICS`, metrics.protocol_return), per period: recorded
# by every run since they joined the table; for an older run computed from its traces.csv (`Run.period_return`).


def _config_problem(config: dict) -> str | None:
    """What is wrong with config.json's selection keys (what says which table a run belongs to), or None."""
    run = config.get("run")
    if not isinstance(run, dict):
        return "run is missing or not an object"
    if not isinstance(run.get("controller"), str):
        return "run.controller is missing or not a string"
    seed = run.get("seed")
    if not isinstance(seed, int) or isinstance(seed, bool):
        return f"run.seed is missing or not an integer ({shown(seed)})"
    if "budget" in run and not isinstance(run["budget"], str):
        return f"run.budget is not a string ({shown(run['budget'])})"
    if not isinstance(_dict_at(config, "district.name"), str):
        return "district.name is missing or not a string"
    buildings = _dict_at(config, "district.buildings")
    if buildings is not None and not (isinstance(buildings, list) and buildings and
                                      all(isinstance(b, dict) for b in buildings)):
        return "district.buildings is not a list of objects"
    return None


def _report_problem(config: dict) -> str | None:
    """What is wrong with the config.json fields the report reads (provenance), or None."""
    checks = (("budget.name", lambda v: isinstance(v, str)), ("code_version", lambda v: isinstance(v, str)))
    for key, ok in checks:
        if not ok(_dict_at(config, key)):
            return f"{key} is missing or not a string"
    for key in ("env_options", "machine"):
        if config.get(key) is not None and not isinstance(config[key], dict):
            return f"{key} is not an object"
    hvac = _dict_at(config, "env_options.hvac_action")
    if hvac is not None and not isinstance(hvac, str):
        return "env_options.hvac_action is not a string"
    machine = config.get("machine")
    if machine and not all(isinstance(machine.get(k), str) for k in ("cpu", "torch_cpu_capability")):
        return "machine.cpu or machine.torch_cpu_capability is missing or not a string"
    for key in ("wall_time_s", "controller_flags", "budget"):
        if key in config and not isinstance(config[key], dict):
            return f"{key} is not an object"
    for key in ("fit_s", "test_episode_s"):
        value = _dict_at(config, f"wall_time_s.{key}")
        if value is not None and not _number(value):
            return f"wall_time_s.{key} is not a finite number ({shown(value)})"
    return None


def _metrics_problem(metrics: dict, n_buildings: int | None) -> str | None:
    """What is wrong with the metrics.json values the table and its report read, or None: the
    table's metrics of both periods, finite numbers; the per-building lists the report and figures
    read, where present, finite and one per building (when the record says how many buildings)."""
    for period in ("train", "test"):
        m = metrics.get(period)
        if not isinstance(m, dict):
            return f"{period} is missing or not an object"
        for key in TABLE_METRICS[period]:
            if key not in m:
                return f"{period}.{key} is missing"
            if not _number(m[key]):
                return f"{period}.{key} is {shown(m[key])}, not a finite number"
        per = m.get("per_building", {})
        if not isinstance(per, dict):
            return f"{period}.per_building is not an object"
        lengths = set()
        for key in PER_BUILDING:
            if key in per:
                values = per[key]
                if not (isinstance(values, list) and values and all(map(_number, values))):
                    return f"{period}.per_building.{key} is not a list of finite numbers"
                lengths.add(len(values))
        if len(lengths) > 1 or (lengths and n_buildings is not None and lengths != {n_buildings}):
            return f"{period}.per_building lists are not one value per building ({n_buildings or '?'})"
        for key in RETURN_METRICS:  # recorded since the protocol's return joined the table; older runs lack it
            if key in m and not _number(m[key]):
                return f"{period}.{key} is {shown(m[key])}, not a finite number"
        controller = m.get("controller", {})
        if not isinstance(controller, dict):
            return f"{period}.controller is not an object"
        for key in ("fallbacks", "hours"):
            if key in controller and not (_number(controller[key]) and controller[key] >= 0):
                return f"{period}.controller.{key} is {shown(controller[key])}, not a count"
        if m.get("inputs") is not None and not isinstance(m["inputs"], dict):
            return f"{period}.inputs is not an object"
    return None


def table_cell(row, col: str) -> str:
    """A table's cell (results.md, report.md) from a row of results.csv: `mean ± std [ci_lo, ci_hi]`
    of column `col` over the row's seeds (the mean alone for one seed; n/a where it is missing)."""
    m, s, lo, hi = (row[f"{col}_{k}"] for k in ("mean", "std", "ci_lo", "ci_hi"))
    if pd.isna(m):
        return "n/a"
    if row["seeds"] == 1:
        return f"{m:.2f}"
    return f"{m:.2f} ± {s:.2f}" + ("" if pd.isna(lo) else f" [{lo:.2f}, {hi:.2f}]")


def check_run_dir(run_dir: str | Path, run: dict, *, replace: bool = False) -> None:
    """Refuse, in one line and before any simulation, an output path that coordbench must not
    overwrite: a file, a folder that is not a coordbench run folder, or a run folder of another
    run config (unless `replace`: it is then moved aside when the new run is written, never
    deleted); also an output whose parent cannot be written."""
    run_dir = Path(run_dir)
    if run_dir.is_symlink() or (run_dir.exists() and not run_dir.is_dir()):
        raise RunFolderError(f"{run_dir} exists and is not a folder; coordbench writes run folders only, choose another --out")
    if run_dir.is_dir() and any(run_dir.iterdir()):
        if not (run_dir / "config.json").is_file() or not is_complete(run_dir):
            raise RunFolderError(f"{run_dir} exists and is not a coordbench run folder; refusing to replace it "
                                 "(choose another --out)")
        recorded = read_json(run_dir / "config.json").get("run")
        if recorded != json.loads(json.dumps(run, default=str)) and not replace:
            raise RunFolderError(f"{run_dir} holds a finished run of another config ({shown(recorded)}); pass --replace to "
                                 "move it aside, or choose another --out")
    parent = run_dir.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise RunFolderError(f"cannot create the folder {parent} for {run_dir.name}: {err.strerror}") from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise RunFolderError(f"cannot write into {parent} (permission denied)")


def write_run(run_dir: str | Path, *, config: dict, traces: pd.DataFrame, metrics: dict,
              controller_log: pd.DataFrame | None = None, save_controller=None, training_dir: Path | None = None) -> Path:
    """Write the run folder atomically; an existing complete folder is replaced.
    `save_controller(folder)` writes the controller's saved state into RUN/controller/;
    `training_dir` (a learner's per-episode record) is copied into RUN/training/."""
    run_dir = Path(run_dir)
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    for stale in run_dir.parent.glob(f".{run_dir.name}.tmp-*"):  # left by a killed writer of this run
        shutil.rmtree(stale, ignore_errors=True)
    tmp = run_dir.parent / f".{run_dir.name}.tmp-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    try:
        (tmp / "config.json").write_text(json.dumps(config, indent=2, default=str))
        traces.to_csv(tmp / "traces.csv", index=False, float_format="%.6g")
        if controller_log is not None:
            controller_log.to_csv(tmp / "controller_log.csv", index=False, float_format="%.6g")
        if save_controller is not None:
            save_controller(tmp / "controller")
        if training_dir is not None and Path(training_dir).is_dir():
            shutil.copytree(training_dir, tmp / "training")
        (tmp / "metrics.json").write_text(json.dumps(metrics, indent=2))
        if run_dir.exists():
            same = (run_dir / "config.json").is_file() and \
                json.loads((run_dir / "config.json").read_text()).get("run") == json.loads(
                    json.dumps(config.get("run"), default=str))
            # The same run's old folder is ours to replace; any other (allowed by --replace) is kept aside.
            old = run_dir.parent / (f".{run_dir.name}.old-{uuid.uuid4().hex[:8]}" if same else
                                    f"{run_dir.name}.replaced-{uuid.uuid4().hex[:8]}")
            os.replace(run_dir, old)
            if same:
                shutil.rmtree(old, ignore_errors=True)
        os.replace(tmp, run_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return run_dir


@dataclass(frozen=True)
class Run:
    path: Path

    @cached_property
    def config(self) -> dict:
        """config.json, its selection keys checked (RunFileError naming the file and key otherwise)."""
        config = read_json(self.path / "config.json")
        problem = _config_problem(config)
        if problem:
            raise RunFileError(f"{self.path / 'config.json'}: {problem}")
        return config

    @cached_property
    def metrics(self) -> dict:
        return read_json(self.path / "metrics.json")

    @cached_property
    def problem(self) -> str | None:
        """Why this finished run is a failed run (a file and what is wrong in it), or None: a metric of
        the table that is not a finite number, or a record the report reads that is not what
        coordbench writes. A failed run is never averaged into a table."""
        try:
            metrics = self.metrics
        except RunFileError as err:
            return str(err)
        buildings = self.config["district"].get("buildings")
        problem = _metrics_problem(metrics, None if buildings is None else len(buildings))
        if problem:
            return f"{self.path / 'metrics.json'}: {problem}"
        problem = _report_problem(self.config)
        return f"{self.path / 'config.json'}: {problem}" if problem else None

    @cached_property
    def traces(self) -> pd.DataFrame:
        """traces.csv, checked: every column, both periods' full grid of steps and buildings, finite values
        (hvac_action may be empty for a passive controller); RunFileError naming the file and row otherwise."""
        buildings = self.config["district"].get("buildings")
        return read_traces(self.path / "traces.csv", n_buildings=None if buildings is None else len(buildings),
                           passive=bool(_dict_at(self.config, "controller_flags.passive")))

    def period_return(self, period: str) -> dict | None:
        """The protocol's return of `period` with its parts (`RETURN_METRICS`): as metrics.json
        records it, or, for a run written before runs recorded it, computed from its traces.csv
        (district net load, reference and indoor temperatures of every hour); None where neither is
        here (a committed study's run keeps no traces): missing, never estimated."""
        m = self.metrics.get(period, {})
        if all(key in m for key in RETURN_METRICS):
            return {key: m[key] for key in RETURN_METRICS}
        return self._traced_returns.get(period)

    @cached_property
    def _traced_returns(self) -> dict:
        import numpy as np

        from coordbench.envs.reward import PROTOCOL_REWARD  # on use: the envs import CityLearn

        band = _dict_at(self.config, "district.comfort_band_c")
        if not self.has_traces or not (isinstance(band, list) and len(band) == 2 and all(map(_number, band))):
            return {}
        buildings = _dict_at(self.config, "district.buildings")
        own = [b.get("comfort_band_c") for b in buildings if isinstance(b, dict)] if isinstance(buildings, list) else []
        if any(o is not None for o in own):  # a band per house
            if not all(o is None or (isinstance(o, list) and len(o) == 2 and all(map(_number, o))) for o in own):
                return {}
            band = np.array([o if o is not None else band for o in own], dtype=float)
        try:
            frame = self.traces
        except RunFileError:
            return {}
        out = {}
        for period, part in frame.groupby("period"):
            part = part.sort_values(["step", "building"])
            steps, n = part["step"].nunique(), part["building"].nunique()
            temps = part["indoor_temp_c"].to_numpy(float).reshape(steps, n)
            load = part["net_load_kwh"].to_numpy(float).reshape(steps, n).sum(axis=1)
            reference = part["reference_kwh"].to_numpy(float).reshape(steps, n)[:, 0]
            out[period] = protocol_return(district_load=load, reference=reference, temp_c=temps,
                                          band=band if isinstance(band, np.ndarray) else tuple(band),
                                          reward=PROTOCOL_REWARD)
        return out

    @property
    def has_traces(self) -> bool:
        """Whether the per-step traces are here (a committed study keeps only a run's records:
        config, metrics, training; its traces.csv stays on the machine that ran it)."""
        return (self.path / "traces.csv").is_file()


def read_traces(path: str | Path, *, n_buildings: int | None, passive: bool = False) -> pd.DataFrame:
    """A run's traces.csv, checked (see `Run.traces`)."""
    import numpy as np

    path = Path(path)
    try:
        frame = pd.read_csv(path)
    except (OSError, UnicodeDecodeError, ValueError, pd.errors.ParserError) as err:  # EmptyDataError is a ValueError
        raise RunFileError(f"{path}: not the CSV coordbench writes ({cut(err)})") from None
    missing = [c for c in TRACE_COLUMNS if c not in frame.columns]
    if missing:
        raise RunFileError(f"{path}: no column(s) {shown(missing)}")
    if not frame["period"].isin(["train", "test"]).all():
        row = int(np.flatnonzero(~frame["period"].isin(["train", "test"]).to_numpy())[0])
        raise RunFileError(f"{path}: data row {row} has period {shown(str(frame['period'].iloc[row]))}, not train or test")
    for col in TRACE_COLUMNS[1:]:
        values = pd.to_numeric(frame[col], errors="coerce").to_numpy(float)
        bad = ~np.isfinite(values)
        if col == "hvac_action" and passive:
            bad &= frame[col].notna().to_numpy()  # a passive controller chooses no hvac action: empty cells
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise RunFileError(f"{path}: data row {row} has {col} = {cut(frame[col].iloc[row])}, not a finite number")
        if col in ("step", "building") and not np.array_equal(values, np.round(values)):
            row = int(np.flatnonzero(values != np.round(values))[0])
            raise RunFileError(f"{path}: data row {row} has {col} = {cut(frame[col].iloc[row])}, not an integer")
    if n_buildings is None:
        n_buildings = frame["building"].nunique()
    for period, part in frame.groupby("period"):
        steps = part["step"].nunique()
        grid = pd.MultiIndex.from_product([range(steps), range(n_buildings)])
        if len(part) != steps * n_buildings or not pd.MultiIndex.from_frame(
                part[["step", "building"]].astype(int)).sort_values().equals(grid):
            raise RunFileError(f"{path}: the {period} rows are not every step 0..{steps - 1} of each of the "
                               f"{n_buildings} buildings once")
    return frame


def read_run(run_dir: str | Path) -> Run:
    run_dir = Path(run_dir)
    if not is_complete(run_dir):
        raise FileNotFoundError(f"{run_dir} is not a complete run folder (no metrics.json)")
    return Run(run_dir)


def district_name(district: str | Path) -> str:
    """A district's name, from its name or the path of its YAML file."""
    if Path(str(district)).suffix in (".yaml", ".yml"):
        from coordbench.envs.district import load_district

        return load_district(district).name
    return str(district)


SEED_FOLDER = re.compile(r"seed_\d+")  # not `seed_0.replaced-*`, a run moved aside by --replace


def _all_runs(out: str | Path, district: str | Path, controller: str) -> list[Run]:
    paths = sorted(p for p in (Path(out) / "runs").glob(f"{controller}/seed_*") if SEED_FOLDER.fullmatch(p.name))
    name = district_name(district)
    return [r for r in (Run(p) for p in paths if is_complete(p)) if r.config["district"]["name"] == name]


def _selected(r: Run, budget: str | None, seeds: int | None) -> bool:
    run = r.config["run"]
    return (budget is None or run.get("budget") == budget) and (seeds is None or 0 <= run.get("seed", -1) < seeds)


def finished_runs(out: str | Path, district: str | Path, controller: str = "*", *, budget: str | None = None,
                  seeds: int | None = None) -> list[Run]:
    """The complete run folders OUT/runs/<controller>/seed_* of `district` (a name or a YAML path),
    in path order; with `budget` and `seeds`, only the runs of that budget and seeds 0..seeds-1.
    A failed run (`Run.problem`: a metric that is not a finite number) is not among them: `failed_runs`."""
    return [r for r in _all_runs(out, district, controller) if _selected(r, budget, seeds) and r.problem is None]


def failed_runs(out: str | Path, district: str | Path, controller: str = "*", *, budget: str | None = None,
                seeds: int | None = None) -> list[Run]:
    """The runs `finished_runs` leaves out as failed (each with its `problem`)."""
    return [r for r in _all_runs(out, district, controller) if _selected(r, budget, seeds) and r.problem is not None]


def other_runs(out: str | Path, district: str | Path, *, budget: str, seeds: int) -> list[Run]:
    """The district's complete runs under OUT that another budget or seed range wrote (listed, never averaged)."""
    return [r for r in _all_runs(out, district, "*") if not _selected(r, budget, seeds)]
