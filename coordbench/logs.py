"""Log lines of the command line and its pool workers, on stderr: training progress, resumes,
MPC fallbacks. A full-budget study trains for hours with no terminal to draw a progress bar
on (nohup, a pool worker), so each learner logs one line per episode; every line names the run
it comes from (`[isac seed 0]`), since parallel runs share one stream.
"""

from __future__ import annotations

import contextlib
import contextvars
import logging
import sys

PACKAGES = ("coordbench",)  # the loggers configured here (envs, agents and mpc live under it)
_RUN = contextvars.ContextVar("coordbench_run", default="")


class _RunLabel(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        label = _RUN.get()
        record.run = f"[{label}] " if label else ""
        return True


class _Stderr(logging.StreamHandler):
    """Writes to whatever `sys.stderr` is at the time of the record (pytest swaps it)."""

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, _):
        pass


def configure(level: int = logging.INFO) -> None:
    """Send the packages' records at `level` and above to stderr, and only there (idempotent)."""
    handler = _Stderr()
    handler.addFilter(_RunLabel())
    handler.setFormatter(logging.Formatter("%(asctime)s %(run)s%(message)s", "%Y-%m-%d %H:%M:%S"))
    handler.coordbench = True
    for name in PACKAGES:
        logger = logging.getLogger(name)
        for old in [h for h in logger.handlers if getattr(h, "coordbench", False)]:
            logger.removeHandler(old)
        logger.addHandler(handler)
        logger.setLevel(level)
        logger.propagate = False  # CityLearn's import configures the root logger: no second copy


def configured_level() -> int | None:
    """The level `configure` set in this process, or None (workers copy the parent's)."""
    logger = logging.getLogger(PACKAGES[0])
    return logger.level if any(getattr(h, "coordbench", False) for h in logger.handlers) else None


@contextlib.contextmanager
def run_label(label: str):
    """Prefix every log line of the block with `[label]`."""
    token = _RUN.set(label)
    try:
        yield
    finally:
        _RUN.reset(token)


# Where learners write their per-episode record while they train (set by the runner).
_TRAINING_LOG = contextvars.ContextVar("coordbench_training_log", default=None)
LOGGERS = ("csv", "tensorboard", "wandb", "none")  # TorchRL logger types a run can ask for


def logger_choice() -> str:
    """The TorchRL logger of this process's runs: `COORDBENCH_LOGGER` (set by the CLI's `--logger`,
    inherited by pool workers), default `none`: `training.csv` holds every scalar a logger would
    (one row per episode; a logger indexes the same rows by env steps taken), so a run keeps one
    curve file unless it asks for TensorBoard, Weights & Biases or TorchRL's csv files as well."""
    import os

    choice = os.environ.get("COORDBENCH_LOGGER", "none")
    if choice not in LOGGERS:
        raise ValueError(f"COORDBENCH_LOGGER={choice!r} is not one of {list(LOGGERS)}")
    return choice


@contextlib.contextmanager
def training_log(folder, logger: str = "none"):
    """Learners that train inside the block write `folder/training.csv` (one row per episode) and,
    unless `logger` is "none", the same scalars through TorchRL's logger of that type. For seeds
    trained together, `folder` is a list: seed i's record goes to the i-th."""
    from pathlib import Path

    folder = [Path(f) for f in folder] if isinstance(folder, (list, tuple)) else Path(folder)
    token = _TRAINING_LOG.set((folder, "" if logger == "none" else logger))
    try:
        yield
    finally:
        _TRAINING_LOG.reset(token)


def training_log_target():
    """(folder, TorchRL logger type or "") of the enclosing `training_log`, or None."""
    return _TRAINING_LOG.get()
