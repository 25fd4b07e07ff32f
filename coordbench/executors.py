"""Where the leaderboard's independent runs execute: in this process, on a local process pool
(the default), or on Ray (the optional `ray` extra). Each job writes its own run folder, so
the executor changes where the work happens, never what is written.

A job is a `RunConfig` and its run folder, or a list of configs and a list of folders: the seeds
of one learner trained together in one process (`runner.run_seeds`). Workers share the
machine's cores: each worker caps torch at `cores // workers` threads (at least one) through
`COORDBENCH_MAX_THREADS`.

Pool workers are forked from a fork server, a fresh interpreter that has imported coordbench,
torch, CityLearn and every built-in controller once per leaderboard process: a spawned worker
spent several seconds importing them before each pool's first run (most of a vermont3
leaderboard). Nothing in the server has started torch's thread pools, so forking it is as safe as
spawning. Where the platform has no fork server (Windows), workers are spawned.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import sys
import threading
import time
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict
from pathlib import Path

from . import logs, registry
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


# What the fork server imports before it forks a worker: all a run needs.
_PRELOAD = (__name__, *registry.BUILTIN_MODULES, "citylearn.citylearn")
_start_method: str | None = None  # per process: "forkserver" once checked, else "spawn"


def process_pool(workers: int, max_threads: int, start_method: str | None = None) -> ProcessPoolExecutor:
    """A local pool of `workers` processes, each capped at `max_threads` torch threads, that see
    this process's environment variables and exit when it does (even killed by SIGKILL).
    `start_method`: the fork server where it works (None), or the one named ("spawn": the
    benchmark's baseline; "forkserver": the probe that checks the server)."""
    ctx = multiprocessing.get_context(start_method or _pool_start_method())
    return ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker,
                               initargs=(max_threads, os.getpid(), dict(os.environ)))


def _pool_start_method() -> str:
    """The fork server where the platform has one and its workers run this process's coordbench,
    else spawn (not fork: this process may have started torch's thread pools); checked once."""
    global _start_method
    if _start_method is None:
        _start_method = "spawn"
        if "forkserver" in multiprocessing.get_all_start_methods():
            ctx = multiprocessing.get_context("forkserver")
            try:
                _start_fork_server(ctx)
                # Its worker exits with this process too: if this process is killed while the probe
                # runs (a leaderboard SIGKILLed in its first seconds), the worker would wait on its
                # queue for ever, holding the server's alive pipe, so the server would never exit.
                with process_pool(1, 1, start_method="forkserver") as probe:
                    origin = probe.submit(_origin).result()
            except Exception as err:  # noqa: BLE001 - any failure to start it: spawn, as before
                log.warning("the fork server failed (%s: %s): pool workers are spawned", type(err).__name__, err)
                return _start_method
            if os.path.realpath(origin) == os.path.realpath(__file__):
                _start_method = "forkserver"
            else:  # e.g. the working folder holds another coordbench, which the server found first
                log.warning("the fork server imports coordbench from %s, this process from %s: pool workers are "
                            "spawned", os.path.dirname(origin), os.path.dirname(__file__))
    return _start_method


def _origin() -> str:
    """Where this module was imported from (in a pool worker: where its fork server found it)."""
    return __file__


def _start_fork_server(ctx) -> None:
    from multiprocessing import forkserver

    ctx.set_forkserver_preload(list(_PRELOAD))
    # The server is a new interpreter: it gets this process's module path (Python 3.11's fork
    # server ignores sys.path), so it imports the coordbench a spawned worker would.
    before = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
    try:
        forkserver.ensure_running()
    finally:
        if before is None:
            del os.environ["PYTHONPATH"]
        else:
            os.environ["PYTHONPATH"] = before


def _init_worker(max_threads: int, driver: int, env: dict) -> None:
    # A forked worker holds the fork server's environment: take the leaderboard's, as a spawned
    # worker would (data and cache folders, the logger, CITYLEARN_OFFLINE).
    os.environ.clear()
    os.environ.update(env)
    os.environ["COORDBENCH_MAX_THREADS"] = str(max_threads)
    # A killed leaderboard (even SIGKILL) must not leave workers computing: each exits once it is
    # gone (a forked worker's parent, the fork server, exits with it). Their unfinished run folders
    # are hidden temporaries, removed when redone.
    threading.Thread(target=_exit_with_parent, args=(driver, os.getppid()), daemon=True).start()


def _exit_with_parent(driver: int, parent: int) -> None:
    while os.getppid() == parent and _alive(driver):
        time.sleep(0.5)
    os._exit(1)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except (ProcessLookupError, PermissionError):  # gone (or its number taken by another user's process)
        return False
    return True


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
        with process_pool(workers, max_threads) as pool:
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
