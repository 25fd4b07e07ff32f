"""The derived-data cache: keyed on the dataset's location and content, self-repairing."""

import logging
import shutil
from pathlib import Path

import numpy as np
import pandas as pd

from coordbench.envs import load_district
from coordbench.envs.cache import cache_dir
from coordbench.envs.uncontrolled import run_baseline


def _edited_copy(data_dir, tmp_path) -> Path:
    """A copy of the dataset with house 112208's non-shiftable load x10 on 1-2 February."""
    src = Path(data_dir) / "vt_chittenden_county_neighborhood"
    root = tmp_path / "datasets"
    shutil.copytree(src, root / src.name)
    csv = root / src.name / "resstock-amy2018-2021-release-1-112208.csv"
    frame = pd.read_csv(csv)
    feb = slice(31 * 24, 33 * 24)  # rows of 1-2 February (row 0 is 1 January 00:00-01:00)
    frame.loc[frame.index[feb], "non_shiftable_load"] *= 10
    frame.to_csv(csv, index=False)
    return root


def test_an_edited_dataset_copy_never_reads_the_originals_cache(tmp_path, data_dir):
    d = load_district("vermont3")
    original = run_baseline(d, "test", data_dir).traces["net_load_kwh"]  # warm cache for the original
    edited = run_baseline(d, "test", _edited_copy(data_dir, tmp_path)).traces["net_load_kwh"]
    # House 0 draws about 10x its non-shiftable load more; the other houses are untouched.
    assert edited[:, 0].sum() > original[:, 0].sum() + 20.0
    np.testing.assert_array_equal(edited[:, 1:], original[:, 1:])
    np.testing.assert_array_equal(run_baseline(d, "test", data_dir).traces["net_load_kwh"], original)


def test_an_unreadable_cache_entry_is_recomputed_with_a_warning(data_dir, caplog, monkeypatch, tmp_path):
    monkeypatch.setenv("COORDBENCH_CACHE_DIR", str(tmp_path / "cache"))
    d = load_district("vermont3")
    good = run_baseline(d, "test", data_dir).traces["net_load_kwh"]
    (entry,) = cache_dir().glob("baseline_vermont3_test_*.npz")
    entry.write_bytes(entry.read_bytes()[:100])  # truncated, as by a full disk or a killed copy
    monkeypatch.setattr(logging.getLogger("coordbench"), "propagate", True)
    with caplog.at_level(logging.WARNING):
        again = run_baseline(d, "test", data_dir).traces["net_load_kwh"]
    np.testing.assert_array_equal(again, good)
    assert "is unreadable" in caplog.text and "recomputing" in caplog.text
    np.testing.assert_array_equal(run_baseline(d, "test", data_dir).traces["net_load_kwh"], good)  # repaired


def test_a_missing_entry_is_computed_once_while_the_others_wait_for_it(tmp_path):
    # Pool and test workers share a cache: four wanting the same missing entry at once compute it
    # once (without the entry lock, each of the four computed it and got its own value).
    import json
    import threading
    import time
    from concurrent.futures import ThreadPoolExecutor

    from coordbench.envs.cache import cached

    calls, guard = [], threading.Lock()

    def compute():
        with guard:
            calls.append(1)
            n = len(calls)
        time.sleep(0.3)  # a baseline run, shortened
        return n

    path = tmp_path / "entry.json"
    io = {"read": lambda p: json.loads(p.read_text()), "write": lambda p, v: p.write_text(json.dumps(v))}
    with ThreadPoolExecutor(4) as pool:
        got = list(pool.map(lambda _: cached(path, compute, **io), range(4)))
    assert got == [1, 1, 1, 1] and len(calls) == 1
    assert cached(path, compute, **io) == 1 and len(calls) == 1


def test_an_entry_computed_by_other_code_is_never_read(tmp_path, data_dir, monkeypatch):
    """Every key covers coordbench's source: a baseline cached by other code (another source
    fingerprint) is recomputed, not read; a stale identification record once wrecked the MPC."""
    from coordbench.envs import cache

    monkeypatch.setenv("COORDBENCH_CACHE_DIR", str(tmp_path / "cache"))
    d = load_district("vermont3")
    monkeypatch.setattr(cache, "_SOURCE", ["0" * 16])  # as if written by another version
    run_baseline(d, "test", data_dir)
    (old,) = cache_dir().glob("baseline_vermont3_test_*.npz")
    monkeypatch.setattr(cache, "_SOURCE", [])  # this code's fingerprint again
    run_baseline(d, "test", data_dir)
    entries = sorted(cache_dir().glob("baseline_vermont3_test_*.npz"))
    assert len(entries) == 2 and old in entries


def test_the_source_fingerprint_follows_code_and_data_files_only(tmp_path):
    from coordbench.envs.cache import source_fingerprint

    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "sub" / "d.yaml").write_text("houses: 3\n")
    first = source_fingerprint(pkg)
    (pkg / "notes.md").write_text("not code")
    assert source_fingerprint(pkg) == first
    (pkg / "sub" / "d.yaml").write_text("houses: 4\n")
    second = source_fingerprint(pkg)
    (pkg / "a.py").write_text("x = 2\n")
    assert len({first, second, source_fingerprint(pkg)}) == 3
