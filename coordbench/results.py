"""The one results format: a run folder per (controller, district, seed).

    RUN/config.json    resolved config, seed, code version, package versions
    RUN/traces.csv     tidy per-step table: period, step, building, net_load_kwh, ...
    RUN/metrics.json   per period: nmbe, cvrmse, exceedance_pct, discomfort_kh, sv_med_kwh, per_building,
                       and `controller`: the controller's own diagnostics (e.g. MPC fallbacks, solve times)
    RUN/controller_log.csv  optional per-step controller record (e.g. MPC status, objective, solve time)
    RUN/controller/    optional saved controller (thermal models, checkpoints), reloadable
    RUN/training/      a learner's per-episode record: training.csv (return, its tracking and comfort
                       parts, losses, jan_* scores of the frozen policy every few episodes) and
                       torchrl/ (the same scalars through TorchRL's logger)

A run folder appears only once complete (written beside it, then renamed into place), so an
interrupted run leaves nothing that a table would read.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import uuid
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import pandas as pd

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
    MPC's February 64.50 K.h per house on one 2-core machine and 63.92 on another (README)."""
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


class RunFolderError(ValueError):
    """An output path coordbench will not write to (it holds something coordbench did not write)."""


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
        recorded = json.loads((run_dir / "config.json").read_text()).get("run")
        if recorded != json.loads(json.dumps(run, default=str)) and not replace:
            raise RunFolderError(f"{run_dir} holds a finished run of another config ({recorded}); pass --replace to "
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
        return json.loads((self.path / "config.json").read_text())

    @cached_property
    def metrics(self) -> dict:
        return json.loads((self.path / "metrics.json").read_text())

    @cached_property
    def traces(self) -> pd.DataFrame:
        return pd.read_csv(self.path / "traces.csv")

    @property
    def has_traces(self) -> bool:
        """Whether the per-step traces are here (a committed study keeps only a run's records:
        config, metrics, training; its traces.csv stays on the machine that ran it)."""
        return (self.path / "traces.csv").is_file()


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


def _all_runs(out: str | Path, district: str | Path, controller: str) -> list[Run]:
    paths = sorted((Path(out) / "runs").glob(f"{controller}/seed_*"))
    name = district_name(district)
    return [r for r in (Run(p) for p in paths if is_complete(p)) if r.config["district"]["name"] == name]


def _selected(r: Run, budget: str | None, seeds: int | None) -> bool:
    run = r.config["run"]
    return (budget is None or run.get("budget") == budget) and (seeds is None or 0 <= run.get("seed", -1) < seeds)


def finished_runs(out: str | Path, district: str | Path, controller: str = "*", *, budget: str | None = None,
                  seeds: int | None = None) -> list[Run]:
    """The complete run folders OUT/runs/<controller>/seed_* of `district` (a name or a YAML path),
    in path order; with `budget` and `seeds`, only the runs of that budget and seeds 0..seeds-1."""
    return [r for r in _all_runs(out, district, controller) if _selected(r, budget, seeds)]


def other_runs(out: str | Path, district: str | Path, *, budget: str, seeds: int) -> list[Run]:
    """The district's complete runs under OUT that another budget or seed range wrote (listed, never averaged)."""
    return [r for r in _all_runs(out, district, "*") if not _selected(r, budget, seeds)]
