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
