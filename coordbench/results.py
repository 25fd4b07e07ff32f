"""The one results format: a run folder per (controller, district, seed).

    RUN/config.json    resolved config, seed, code version, package versions
    RUN/traces.csv     tidy per-step table: period, step, building, net_load_kwh, ...
    RUN/metrics.json   per period: nmbe, cvrmse, exceedance_pct, discomfort_kh, sv_med_kwh, per_building,
                       and `controller`: the controller's own diagnostics (e.g. MPC fallbacks, solve times)
    RUN/controller_log.csv  optional per-step controller record (e.g. MPC status, objective, solve time)
    RUN/controller/    optional saved controller (thermal models, checkpoints), reloadable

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


def code_version() -> str:
    """Git commit of the coordbench checkout (with '-dirty' for local changes), else the package version."""
    here = Path(__file__).resolve().parent.parent
    try:
        rev = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        if rev.returncode == 0:
            dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
                                   capture_output=True, text=True, timeout=5).stdout.strip()
            return rev.stdout.strip() + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    from importlib.metadata import PackageNotFoundError, version

    try:
        return f"coordbench-{version('coordbench')}"
    except PackageNotFoundError:
        return "unknown"


def is_complete(run_dir: str | Path) -> bool:
    return (Path(run_dir) / "metrics.json").is_file()


def write_run(run_dir: str | Path, *, config: dict, traces: pd.DataFrame, metrics: dict,
              controller_log: pd.DataFrame | None = None, save_controller=None) -> Path:
    """Write the run folder atomically; an existing complete folder is replaced.
    `save_controller(folder)` writes the controller's saved state into RUN/controller/."""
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
        (tmp / "metrics.json").write_text(json.dumps(metrics, indent=2))
        if run_dir.exists():
            old = run_dir.parent / f".{run_dir.name}.old-{uuid.uuid4().hex[:8]}"
            os.replace(run_dir, old)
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


def read_run(run_dir: str | Path) -> Run:
    run_dir = Path(run_dir)
    if not is_complete(run_dir):
        raise FileNotFoundError(f"{run_dir} is not a complete run folder (no metrics.json)")
    return Run(run_dir)


def finished_runs(out: str | Path, district: str, controller: str = "*") -> list[Run]:
    """The complete run folders OUT/runs/<controller>/seed_* of `district`, in path order."""
    paths = sorted((Path(out) / "runs").glob(f"{controller}/seed_*"))
    runs = [Run(p) for p in paths if is_complete(p)]
    return [r for r in runs if r.config["district"]["name"] == district]
