"""Mid-training checkpoints: a learner's training state, saved at episode ends, so a long run
(the full budget is hours per learner) interrupted by Ctrl-C, a kill or a session's end resumes
where it stopped instead of starting over.

The file sits beside the run folder (`.seed_0.training.pt` next to `seed_0/`), is written
atomically, is used only by the same run config and code version that wrote it, and is removed
once the run folder is written. A results folder is data, not code: the run config and code
version are checked from a plain-JSON sidecar (`.seed_0.training.json`) before the file is
opened, and it is read with `torch.load(weights_only=True)` (tensors, numbers, strings and
containers only), so a planted file cannot run anything. A resumed training equals an uninterrupted one exactly (tested):
the state includes networks, optimisers, replay data, history and every RNG the training draws on.
"""

from __future__ import annotations

import json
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


def live_training_dir(run_dir: str | Path) -> Path:
    """Where a learner's per-episode record is written while it trains (`.seed_0.training/`
    next to `seed_0/`); moved into the run folder's `training/` when the run is written."""
    run_dir = Path(run_dir)
    return run_dir.parent / f".{run_dir.name}.training"


def rng_state() -> dict:
    """Every RNG a training draws on, as tensors and plain values (loadable with weights_only)."""
    import torch

    name, keys, pos, has_gauss, gauss = np.random.get_state()
    return {"torch": torch.get_rng_state(),
            "numpy": [name, torch.from_numpy(keys.astype(np.int64)), int(pos), int(has_gauss), float(gauss)],
            "python": random.getstate()}


def set_rng_state(state: dict) -> None:
    import torch

    torch.set_rng_state(state["torch"])
    name, keys, pos, has_gauss, gauss = state["numpy"]
    np.random.set_state((name, keys.numpy().astype(np.uint32), pos, has_gauss, gauss))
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

    @property
    def sidecar(self) -> Path:
        return self.path.with_suffix(".json")

    def load(self) -> dict | None:
        if not self.path.is_file():
            return None
        import torch

        try:
            side = json.loads(self.sidecar.read_text())
        except (OSError, ValueError):
            side = None
        if not isinstance(side, dict) or side.get("tag") != json.loads(json.dumps(self.tag, default=str)):
            log.warning("not resuming from %s: its sidecar %s is missing or names another run config or code "
                        "version", self.path, self.sidecar.name)
            return None
        try:
            saved = torch.load(self.path, weights_only=True)  # tensors and plain values only: never code
        except Exception as err:  # noqa: BLE001 - any unreadable or unsafe file is ignored, not trusted
            log.warning("not resuming from %s: unreadable with weights_only (%s)", self.path, str(err).splitlines()[0])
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
        side = self.sidecar.with_name(self.sidecar.name + ".tmp")
        side.write_text(json.dumps({"tag": self.tag}, default=str))
        os.replace(tmp, self.path)
        os.replace(side, self.sidecar)
        self._last = time.monotonic()

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)
        self.sidecar.unlink(missing_ok=True)
