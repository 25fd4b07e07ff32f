"""The cache of what coordbench derives from a dataset (PV profiles, heat-pump sizes, baseline
runs, RBC loads, identification records, heating-curve calibrations): where it lives, how an
entry is keyed, and how it is read and written.

An entry's key covers everything it was computed from, including a fingerprint of the dataset
files it read (their location and content), so an edited or moved dataset never reads another
dataset's numbers, and of coordbench's own source, so one version never reads another's entries.
Entries are written atomically; one that cannot be read is recomputed with a warning. A missing
entry is computed by one process at a time (a file lock beside it): others that want it meanwhile
wait and read it.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
from pathlib import Path
from typing import Any, Callable

log = logging.getLogger(__name__)
CACHE_DIR_ENV = "COORDBENCH_CACHE_DIR"
_DIGESTS: dict[tuple[str, int, int], str] = {}  # (path, size, mtime_ns) -> content digest, per process


class CacheDirError(OSError):
    """A cache folder that cannot be made or written (a file, a read-only folder): one line that
    names `COORDBENCH_CACHE_DIR`."""


def _which_folder(folder: Path | str) -> str:
    """How an error names the cache folder: the variable that set it, or the default and the variable."""
    if os.environ.get(CACHE_DIR_ENV):
        return f"{CACHE_DIR_ENV}={os.environ[CACHE_DIR_ENV]}"
    return f"the cache folder {folder} (the default; set {CACHE_DIR_ENV} to use another)"


def _cache_error(folder: Path | str, err: OSError, doing: str) -> CacheDirError:
    why = err.strerror or type(err).__name__
    return CacheDirError(f"{_which_folder(folder)}: {doing} ({why}); point {CACHE_DIR_ENV} at a folder "
                         "coordbench can write")


def cache_dir() -> Path:
    """The cache folder: `COORDBENCH_CACHE_DIR`, else `~/.cache/coordbench`; never in the repo."""
    base = os.environ.get(CACHE_DIR_ENV) or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "coordbench"
    )
    path = Path(base)
    if path.exists() and not path.is_dir():
        raise CacheDirError(f"{_which_folder(path)} is a file, not a folder; point {CACHE_DIR_ENV} at a folder "
                            "coordbench can write")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise _cache_error(path, err, "cannot create the folder") from None
    return path


def atomic_write(path: Path, write) -> None:
    """Write a cache file through `write(tmp_path)` then rename it into place, so a reader
    never sees a half-written file. A folder that cannot be written is a `CacheDirError`."""
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")
    try:
        write(tmp)
        tmp.replace(path)
    except OSError as err:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise _cache_error(path.parent, err, f"cannot write {path.name} there") from None


def key(*parts: Any) -> str:
    """A short digest of `parts` (JSON-able, or made so with str) and of coordbench's own source
    (`source_fingerprint`): an entry computed by other code is never read, whether or not a
    `*_VERSION` constant was raised with the change."""
    blob = json.dumps([source_fingerprint(), *parts], sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


_SOURCE: list[str] = []  # this process's source_fingerprint(), computed once


def source_fingerprint(root: Path | None = None) -> str:
    """Content digest of coordbench's source files (.py and .yaml under coordbench/, envs/,
    agents/ and mpc/ as installed; `root`: another package folder, for tests). Any change to
    the code or its shipped data is a change of every cache key: an identification record kept
    from an older simulation once gave the MPC 2,863 K.h per house instead of 64."""
    if root is None and _SOURCE:
        return _SOURCE[0]
    import coordbench.agents
    import coordbench.envs
    import coordbench.mpc

    packages = (coordbench, coordbench.agents, coordbench.envs, coordbench.mpc)
    folders = [Path(root)] if root is not None else sorted({Path(m.__file__).resolve().parent for m in packages})
    h = hashlib.sha256()
    for folder in folders:
        for path in sorted(p for p in folder.rglob("*") if p.suffix in (".py", ".yaml") and p.is_file()):
            h.update(str(path.relative_to(folder)).encode())
            h.update(path.read_bytes())
    digest = h.hexdigest()[:16]
    if root is None:
        _SOURCE.append(digest)
    return digest


def file_digest(path: Path) -> str:
    """Content digest of a file, computed once per process for each (path, size, mtime)."""
    st = path.stat()
    memo = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    if memo not in _DIGESTS:
        h = hashlib.sha256()
        with open(path, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
        _DIGESTS[memo] = h.hexdigest()[:16]
    return _DIGESTS[memo]


def dataset_fingerprint(district, data_dir=None) -> list:
    """The dataset files `district` reads (schema, each building's CSVs and LSTM, weather files),
    as (name, content digest), with the dataset's resolved location."""
    from .dataset import resolve_dataset

    return folder_fingerprint(district, *resolve_dataset(district, data_dir))


def folder_fingerprint(district, folder: Path, schema: dict) -> list:
    """`dataset_fingerprint` of an already resolved dataset folder and its schema."""
    names = {"schema.json", district.weather_epw}
    for b in district.buildings:
        entry = schema["buildings"][district.building_key(b)]
        for field in ("energy_simulation", "weather", "carbon_intensity", "pricing"):
            if entry.get(field):
                names.add(entry[field])
        dyn = (entry.get("dynamics") or {}).get("attributes") or {}
        if dyn.get("filename"):
            names.add(dyn["filename"])
    return [str(folder.resolve())] + [(n, file_digest(folder / n)) for n in sorted(names) if (folder / n).is_file()]


_MISSING = object()


def _read_entry(path: Path, read: Callable[[Path], Any], warn: bool) -> Any:
    if path.is_file():
        try:
            return read(path)
        except Exception as err:  # noqa: BLE001 - truncated, corrupt or foreign: recompute, never trust
            if warn:
                log.warning("cache entry %s is unreadable (%s: %s); recomputing it", path, type(err).__name__,
                            str(err).splitlines()[0] if str(err) else "")
    return _MISSING


@contextlib.contextmanager
def _entry_lock(path: Path):
    """An exclusive lock on one entry (a `.<name>.lock` file beside it; none off POSIX), so
    processes sharing a cache (pool workers, test workers) compute an entry once: the others
    wait for it, then read it."""
    try:
        import fcntl
    except ImportError:  # Windows: every process computes what it misses, as before
        yield
        return
    try:
        f = open(path.with_name(f".{path.name}.lock"), "a")
    except OSError as err:
        raise _cache_error(path.parent, err, f"cannot write the lock of {path.name} there") from None
    with f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def cached(path: Path, compute: Callable[[], Any], *, read: Callable[[Path], Any],
           write: Callable[[Path, Any], None]) -> Any:
    """The entry at `path`, or `compute()` written there; an unreadable entry is recomputed.
    One process computes a missing entry while others that want it wait and read it."""
    value = _read_entry(path, read, warn=True)
    if value is not _MISSING:
        return value
    with _entry_lock(path):
        value = _read_entry(path, read, warn=False)  # written while this process waited
        if value is _MISSING:
            value = compute()
            atomic_write(path, lambda tmp: write(tmp, value))
    return value
