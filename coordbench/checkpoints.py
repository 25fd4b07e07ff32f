"""Mid-training checkpoints: a learner's training state, saved at episode ends, so a long run
(the full budget is hours per learner) interrupted by Ctrl-C, a kill or a session's end resumes
where it stopped instead of starting over.

The file sits beside the run folder (`.seed_0.training.pt` next to `seed_0/`), is written
atomically, is used only by the same run config and code version that wrote it, and is removed
once the run folder is written. A resumed training equals an uninterrupted one exactly (tested):
the state includes networks, optimisers, replay data, history and every RNG the training draws on.
"""

from __future__ import annotations

import logging
import os
import random
import time
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)
EVERY_S = 600.0  # wall-clock seconds between saves (an episode end is the earliest moment after)


def checkpoint_path(run_dir: str | Path) -> Path:
    run_dir = Path(run_dir)
    return run_dir.parent / f".{run_dir.name}.training.pt"


def accepts_checkpoint(controller) -> bool:
    """Whether `controller.fit` takes `checkpoint=` (learners opt in; fixed controllers need not)."""
    import inspect

    return "checkpoint" in inspect.signature(controller.fit).parameters


def rng_state() -> dict:
    import torch

    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}


def set_rng_state(state: dict) -> None:
    import torch

    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])


class TrainingCheckpoint:
    """`load()` the state a previous attempt saved (or None); `save(state)` when `due()`."""

    def __init__(self, path: str | Path, *, tag: dict, every_s: float | None = None):
        self.path, self.tag = Path(path), tag
        self.every_s = EVERY_S if every_s is None else every_s
        self._last = self._start = time.monotonic()
        self.prior_s = 0.0  # training seconds of earlier attempts, up to the save this one resumed from

    def elapsed_s(self) -> float:
        """Training wall time [s] of this run over every attempt (work redone after a kill counts once)."""
        return self.prior_s + time.monotonic() - self._start

    def load(self) -> dict | None:
        if not self.path.is_file():
            return None
        import torch

        saved = torch.load(self.path, weights_only=False)  # our own file: numpy RNG state, transitions
        if saved.get("tag") != self.tag:
            log.warning("not resuming from %s: it was written by another run config or code version", self.path)
            return None
        log.info("resuming training from %s (step %s)", self.path, saved["state"].get("done_steps", "?"))
        self.prior_s = float(saved.get("elapsed_s", 0.0))
        return saved["state"]

    def due(self) -> bool:
        return time.monotonic() - self._last >= self.every_s

    def save(self, state: dict) -> None:
        import torch

        # The first save can come before the run folder's parent exists (a fresh leaderboard OUT).
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + ".tmp")
        torch.save({"tag": self.tag, "state": state, "elapsed_s": self.elapsed_s()}, tmp)
        os.replace(tmp, self.path)
        self._last = time.monotonic()

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)
