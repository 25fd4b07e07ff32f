"""Where the leaderboard's independent runs execute: in this process, on a local process pool
(the default), or on Ray (the optional `ray` extra). Each job writes its own run folder, so
the executor changes where the work happens, never what is written.

A job is a `RunConfig` and its run folder, or a list of configs and a list of folders: the seeds
of one learner trained together in one process (`runner.run_seeds`). Workers share the
machine's cores: each worker caps torch at `cores // workers` threads (at least one) through
`COORDBENCH_MAX_THREADS`.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict
from multiprocessing import get_context
from pathlib import Path

from . import logs
from .runner import RunConfig, run, run_seeds

EXECUTORS = ("process", "ray", "serial")
log = logging.getLogger(__name__)

# Environment a worker needs to find the same data and cache as the driver.
_FORWARDED_ENV = ("COORDBENCH_DATA_DIR", "COORDBENCH_CACHE_DIR", "CITYLEARN_OFFLINE")


class RunFailed(RuntimeError):
    """One or more runs raised; every other run still finished and was written."""


def _unit(cfgs: list[RunConfig], paths: list, data_dir) -> None:
    if len(cfgs) == 1:
        run(cfgs[0], paths[0], data_dir=data_dir)
    else:
        run_seeds(cfgs, paths, data_dir=data_dir)


def _job(cfgs: list[dict], paths: list[str], data_dir: str | None, log_level: int | None = None) -> list[str]:
    if log_level is not None:  # a pool worker logs like its parent (spawned: nothing is inherited)
        logs.configure(log_level)
    cap = os.environ.get("COORDBENCH_MAX_THREADS")
    if cap:  # a pool or Ray worker: its share of the cores, for everything it runs
        import torch

        torch.set_num_threads(int(cap))
    _unit([RunConfig(**c) for c in cfgs], paths, data_dir)
    return paths


def _init_worker(max_threads: int, parent: int) -> None:
    os.environ["COORDBENCH_MAX_THREADS"] = str(max_threads)
    # A killed leaderboard (even SIGKILL) must not leave workers computing: each exits once its
    # parent is gone. Their unfinished run folders are hidden temporaries, removed when redone.
    threading.Thread(target=_exit_with_parent, args=(parent,), daemon=True).start()


def _exit_with_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(1)


def default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))


def execute(jobs: Iterable[tuple[RunConfig, Path]], *, executor: str = "process", workers: int | None = None,
            data_dir=None, ray_address: str | None = None,
            on_done: Callable[[RunConfig], None] | None = None) -> None:
    """Run every job; `on_done(cfg)` after each finishes. A failing run does not stop the others:
    they all finish, then RunFailed names the failures."""
    jobs = [([c], [p]) if isinstance(c, RunConfig) else (list(c), list(p)) for c, p in jobs]
    if executor not in EXECUTORS:
        raise ValueError(f"unknown executor {executor!r} (known: {', '.join(EXECUTORS)})")
    if not jobs:
        return
    workers = max(1, min(workers or default_workers(), len(jobs)))
    max_threads = max(1, default_workers() // workers)
    data_dir = None if data_dir is None else str(data_dir)
    failures = []

    def finished(cfgs, error):
        for cfg in cfgs:
            if error is not None:
                log.error("run %s seed %d failed: %s", cfg.controller, cfg.seed, error)
                failures.append(f"{cfg.controller} seed {cfg.seed}: {type(error).__name__}: {error}")
            if on_done is not None:
                on_done(cfg)

    if executor == "serial" or (executor == "process" and workers == 1):
        for cfgs, paths in jobs:
            try:
                _unit(cfgs, paths, data_dir)
                finished(cfgs, None)
            except Exception as e:  # noqa: BLE001 - recorded and re-raised below, after the other runs
                finished(cfgs, e)
    elif executor == "process":
        # spawn, not fork: the parent has torch (and its thread pools) loaded.
        with ProcessPoolExecutor(workers, mp_context=get_context("spawn"), initializer=_init_worker,
                                 initargs=(max_threads, os.getpid())) as pool:
            pending = {pool.submit(_job, [asdict(c) for c in cfgs], [str(p) for p in paths], data_dir,
                                   logs.configured_level()): cfgs for cfgs, paths in jobs}
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    finished(pending.pop(fut), fut.exception())
    else:
        _execute_ray(jobs, workers, max_threads, data_dir, ray_address, finished)
    if failures:
        raise RunFailed(f"{len(failures)} of {sum(len(c) for c, _ in jobs)} runs failed ({'; '.join(failures)}); "
                        "every other run was written")


def _execute_ray(jobs, workers, max_threads, data_dir, address, finished) -> None:
    try:
        import ray
    except ImportError:
        raise ValueError("the ray executor needs Ray: pip install 'coordbench[ray]'") from None
    env_vars = {k: os.environ[k] for k in _FORWARDED_ENV if k in os.environ}
    env_vars["COORDBENCH_MAX_THREADS"] = str(max_threads)
    started = not ray.is_initialized()
    if started:
        local = address is None
        # A local cluster gets exactly `workers` CPUs; on a running cluster, Ray schedules by num_cpus=1.
        # Run folders are written by the workers: on several machines `out` must be a shared filesystem.
        ray.init(address=address, num_cpus=workers if local else None, include_dashboard=False,
                 runtime_env={"env_vars": env_vars}, log_to_driver=False,
                 **({"object_store_memory": 100 * 2**20} if local else {}))
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(_job)
        pending = {remote.remote([asdict(c) for c in cfgs], [str(p) for p in paths], data_dir): cfgs
                   for cfgs, paths in jobs}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                cfgs = pending.pop(ref)
                try:
                    ray.get(ref)
                    finished(cfgs, None)
                except ray.exceptions.RayTaskError as e:
                    finished(cfgs, e.cause if e.cause is not None else e)
    finally:
        if started:
            ray.shutdown()
