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

The fork server listens on a socket in a temporary folder, which multiprocessing names `pymp-*`
and removes only when this process exits normally: a SIGKILLed leaderboard left one in the temp
dir each time. Here the folder is `coordbench-mp-<pid>-*` (this process's id in its name), and it
is removed (1) at a normal exit, as multiprocessing does; (2) by the fork server itself when this
process dies (the server exits then, and removes it on its way out); (3) failing both (the server
killed too), by the next pool of any coordbench process, which removes every such folder of this
user whose process is gone. A live process's folder is never touched.
"""

from __future__ import annotations

import atexit
import logging
import multiprocessing
import os
import re
import shutil
import sys
import tempfile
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
_FORWARDED_ENV = ("COORDBENCH_DATA_DIR", "COORDBENCH_CACHE_DIR", "CITYLEARN_OFFLINE", "COORDBENCH_PRESETS")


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


_MP_PREFIX = "coordbench-mp-"
_MP_FOLDER = re.compile(re.escape(_MP_PREFIX) + r"(\d+)-\w+")
_SERVER_TEMPDIR = "COORDBENCH_FORKSERVER_TEMPDIR"  # set for the fork server only: the folder it removes at its exit


_SOCKET_PATH_MAX = 100  # bytes of a Unix socket's path (107 on Linux, 103 on macOS), with a margin
_SHORT_TEMP = ("/tmp", "/var/tmp")  # where the socket folder goes when the temp dir's path is too long for one


def _temp_bases() -> list[str]:
    return list(dict.fromkeys([tempfile.gettempdir(), *(d for d in _SHORT_TEMP if os.path.isdir(d))]))


def remove_stale_temp_dirs(base: str | None = None) -> list[str]:
    """Remove the `coordbench-mp-<pid>-*` folders of this user under the temp dir (`base`; default:
    it and /tmp, /var/tmp) whose process is gone (a SIGKILLed leaderboard's fork-server socket
    folder); returns those removed."""
    removed = []
    for folder in [base] if base else _temp_bases():
        removed += _remove_stale_in(folder)
    return removed


def _remove_stale_in(base: str) -> list[str]:
    removed = []
    try:
        entries = list(os.scandir(base))
    except OSError:
        return removed
    for entry in entries:
        m = _MP_FOLDER.fullmatch(entry.name)
        if not m or int(m.group(1)) == os.getpid():
            continue
        try:
            if not entry.is_dir(follow_symlinks=False) or entry.stat(follow_symlinks=False).st_uid != os.getuid():
                continue
        except OSError:
            continue
        if not _alive(int(m.group(1))):
            shutil.rmtree(entry.path, ignore_errors=True)
            removed.append(entry.path)
    return removed


def _mp_temp_dir() -> str:
    """This process's multiprocessing temp folder (the fork server's socket goes there), named with
    its pid, removed at a normal exit (as multiprocessing removes its own `pymp-*`)."""
    from multiprocessing import process, util

    config = process.current_process()._config  # where multiprocessing.util.get_temp_dir keeps it
    if config.get("tempdir") is None:
        base, prefix = tempfile.gettempdir(), f"{_MP_PREFIX}{os.getpid()}-"
        if len(os.path.join(base, prefix + "x" * 8, "listener-" + "x" * 8).encode()) > _SOCKET_PATH_MAX:
            # The server's socket would not bind there ("AF_UNIX path too long"): a short temp dir instead.
            base = next((d for d in _SHORT_TEMP if os.access(d, os.W_OK | os.X_OK)), base)
        path = tempfile.mkdtemp(prefix=prefix, dir=base)
        util.Finalize(None, shutil.rmtree, args=(path,), kwargs={"ignore_errors": True}, exitpriority=-100)
        config["tempdir"] = path
    return config["tempdir"]


def _start_fork_server(ctx) -> None:
    from multiprocessing import forkserver

    remove_stale_temp_dirs()
    ctx.set_forkserver_preload(list(_PRELOAD))
    # The server is a new interpreter: it gets this process's module path (Python 3.11's fork
    # server ignores sys.path), so it imports the coordbench a spawned worker would; and the
    # socket folder, which it removes when it exits (this process gone, even SIGKILLed).
    saved = {k: os.environ.get(k) for k in ("PYTHONPATH", _SERVER_TEMPDIR)}
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
    os.environ[_SERVER_TEMPDIR] = _mp_temp_dir()
    try:
        forkserver.ensure_running()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _in_fork_server() -> None:
    """In the fork server (which imports this module before it forks a worker): remove this
    leaderboard's socket folder when the server exits. Its workers exit without running it (os._exit)."""
    path = os.environ.pop(_SERVER_TEMPDIR, None)
    if path and _MP_FOLDER.fullmatch(os.path.basename(path)):
        atexit.register(shutil.rmtree, path, ignore_errors=True)


_in_fork_server()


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
