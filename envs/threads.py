"""Torch thread counts, scoped: the simulation runs its LSTM steps on one thread and gradient
steps use the cores, and neither changes the count its caller set (building or stepping an env
leaves `torch.get_num_threads()` as it was)."""

from __future__ import annotations

import contextlib
import os


@contextlib.contextmanager
def torch_threads(n: int):
    """Run the block on `n` torch threads, then restore the caller's count. The simulation asks
    for 1: its LSTM steps are tiny, and two threads on two busy cores made CityLearn steps up to
    10x slower. `COORDBENCH_MAX_THREADS` caps `n`: parallel leaderboard workers set it to share
    the cores."""
    import torch

    cap = os.environ.get("COORDBENCH_MAX_THREADS")
    want = max(1, min(n, int(cap))) if cap else n
    before = torch.get_num_threads()
    if want != before:
        torch.set_num_threads(want)
    try:
        yield
    finally:
        if want != before:
            torch.set_num_threads(before)
