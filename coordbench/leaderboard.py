"""The leaderboard: run controllers x seeds on a district, then build the SPEC's results table
from the run folders on disk (never from memory), so a rerun resumes and skips finished runs."""

from __future__ import annotations

import contextlib
import json
import logging
import os
import uuid
from concurrent.futures import wait
from pathlib import Path

import numpy as np
import pandas as pd

from coordbench.envs.hvac import needs_design_load

from . import registry
from .budgets import get_budget
from .executors import EXECUTORS, RunFailed, default_workers, execute, process_pool
from .metrics import EQUITY_METRICS, YARDSTICK, equity
from .results import (RunFolderError, district_name, failed_runs, finished_runs, is_complete, other_runs, read_run,
                      cut, shown, table_cell)
from .runner import PERIODS, RunConfig, env_options, setting_differences

log = logging.getLogger(__name__)

# (column, period, metric key, header)
COLUMNS = (
    ("train_nmbe", "train", "nmbe", "NMBE train [%]"),
    ("train_cvrmse", "train", "cvrmse", "CVRMSE train [%]"),
    ("train_exceedance", "train", "exceedance_pct", "Exceedance train [%]"),
    ("train_discomfort", "train", "discomfort_kh", "Discomfort train [K.h]"),
    ("test_nmbe", "test", "nmbe", "NMBE test [%]"),
    ("test_cvrmse", "test", "cvrmse", "CVRMSE test [%]"),
    ("test_exceedance", "test", "exceedance_pct", "Exceedance test [%]"),
    ("test_discomfort", "test", "discomfort_kh", "Discomfort test [K.h]"),
    ("test_sv_med", "test", "sv_med_kwh", "SV_med test [kWh]"),
)
# The protocol's return (metrics.protocol_return: the SPEC's shared reward summed over the period)
# and its parts, per period: results.csv and results.json carry them all, results.md the totals
# (`in_markdown`). Read through `Run.period_return`: a run from before runs recorded it gets it
# from its traces.csv, or none (the cell reads n/a).
RETURN_COLUMNS = tuple((f"{period}_{key}", period, key, f"{head} {period}", in_markdown)
                       for period in ("train", "test")
                       for key, head, in_markdown in (("return", "Return", True),
                                                      ("return_tracking", "Return tracking", False),
                                                      ("return_comfort", "Return comfort", False)))


# Equity (metrics.equity) of each period's per-house K.h, which every run's metrics.json holds:
# results.csv and results.json carry both periods', results.md the test period's.
EQUITY_COLUMNS = tuple((f"{period}_{key}", period, key, f"{head} {period}{unit}", period == "test")
                       for period in ("train", "test")
                       for key, head, unit in (("gini_kh", "Gini K.h", ""), ("worst_kh", "Worst house", " [K.h]"),
                                               ("worst20_share", "Worst 20 % share", "")))


def _table_columns(markdown: bool = False) -> list[tuple[str, str]]:
    """(column, header) of the table's columns: the SPEC's metrics, then the protocol's return
    (with its parts, unless for results.md), then equity (the test period's only in results.md)."""
    return [(col, head) for col, _, _, head in COLUMNS] + \
        [(col, head) for col, _, _, head, md in RETURN_COLUMNS if md or not markdown] + \
        [(col, head) for col, _, _, head, md in EQUITY_COLUMNS if md or not markdown]


def _equity(period_metrics: dict) -> dict:
    """metrics.equity of a period's per-house K.h; missing (NaN) for a record without them."""
    kh = period_metrics.get("per_building", {}).get("discomfort_kh")
    return equity(kh) if kh else {key: np.nan for key in EQUITY_METRICS}


def run_dir(out: Path, controller: str, seed: int) -> Path:
    return Path(out) / "runs" / controller / f"seed_{seed}"


def build_table(out: str | Path, district: str, *, budget: str | None = None, seeds: int | None = None) -> pd.DataFrame:
    """Mean and std over seeds per controller, from the complete run folders under `out` (of
    `budget` and seeds 0..seeds-1 when given: a run of another budget or seed is never averaged in).
    A failed run (a metric that is not a finite number: `results.failed_runs`) is never averaged
    either: each row's `seeds` is the number of runs its means are over."""
    rows = []
    for r in finished_runs(out, district, budget=budget, seeds=seeds):
        # Hours where a model-based controller's solve failed and its documented fallback acted.
        fallbacks = [r.metrics[p].get("controller", {}).get("fallbacks") for p in ("train", "test")]
        share = fallback_pct(r.metrics)
        returns = {p: r.period_return(p) or {} for p in PERIODS}
        fair = {p: _equity(r.metrics[p]) for p in PERIODS}
        rows.append({"controller": r.config["run"]["controller"], "seed": r.config["run"]["seed"],
                     **{col: r.metrics[p][key] for col, p, key, _ in COLUMNS},
                     **{col: returns[p].get(key, np.nan) for col, p, key, *_ in RETURN_COLUMNS},
                     **{col: fair[p][key] for col, p, key, *_ in EQUITY_COLUMNS},
                     "fallbacks": np.nan if None in fallbacks else sum(fallbacks),
                     "fallback_pct": np.nan if share is None else share})
    if not rows:
        return pd.DataFrame()
    df = pd.DataFrame(rows)
    agg = df.groupby("controller", sort=False)
    table = pd.DataFrame({"seeds": agg.size()})
    for col, _ in _table_columns():
        # A run without the value (an old run without traces) leaves its row's cell missing: a
        # mean over fewer seeds than the row's would read as the row's.
        complete = ~agg[col].apply(lambda v: v.isna().any())
        table[f"{col}_mean"] = agg[col].mean().where(complete)
        table[f"{col}_std"] = agg[col].std(ddof=1).where(complete)  # sample std over seeds (NaN for one seed)
        ci = agg[col].apply(lambda v: bootstrap_ci(v.to_numpy(float)))
        table[f"{col}_ci_lo"], table[f"{col}_ci_hi"] = ci.str[0], ci.str[1]
    table["fallbacks"] = agg["fallbacks"].sum(min_count=1)  # over seeds, train + test
    table["fallback_pct"] = agg["fallback_pct"].mean()
    return table.reset_index()


CI_MIN_SEEDS = 3  # fewer seeds give no interval worth printing


def bootstrap_ci(values: np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean over seeds (fixed resampling seed, so a table is
    reproducible); NaN with fewer than CI_MIN_SEEDS values."""
    if len(values) < CI_MIN_SEEDS or not np.all(np.isfinite(values)):  # a missing value: no interval
        return (np.nan, np.nan)
    if np.ptp(values) == 0:
        return (float(values[0]), float(values[0]))
    from scipy.stats import bootstrap

    res = bootstrap((values,), np.mean, confidence_level=level, n_resamples=4999, method="percentile",
                    random_state=np.random.default_rng(0))
    return (float(res.confidence_interval.low), float(res.confidence_interval.high))


def to_markdown(table: pd.DataFrame, district: str) -> str:
    columns = _table_columns(markdown=True)
    heads = ["Controller", "Seeds"] + [h for _, h in columns] + ["Solver fallbacks [h]"]
    lines = [f"# coordbench results: {district}", "",
             f"Mean ± sample std over seeds; with {CI_MIN_SEEDS} or more seeds, [95 % bootstrap interval of the mean].",
             "", "| " + " | ".join(heads) + " |", "|" + "|".join("---" for _ in heads) + "|"]
    for _, row in table.iterrows():
        cells = [row["controller"], str(int(row["seeds"]))]
        for col, _ in columns:
            cells.append(table_cell(row, col))
        fb = "" if pd.isna(row["fallbacks"]) else str(int(row["fallbacks"]))
        if not pd.isna(row.get("fallback_pct", np.nan)) and row["fallback_pct"] > FALLBACK_LIMIT_PCT:
            fb += f" (**{row['fallback_pct']:.0f} % of hours: mostly the fallback's row**)"
        cells.append(fb)
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _failed_note(failed: list) -> str:
    """The failed runs under OUT of this table's budget and seeds, one line each (never averaged)."""
    if not failed:
        return ""
    lines = ["", "Failed runs, not in this table (a row's seeds are the runs it averages):", ""]
    lines += [f"- `{r.path.parent.name}/{r.path.name}`: {r.problem}" for r in failed]
    return "\n".join(lines) + "\n"


def _others_note(others: list, budget: str, seeds: int) -> str:
    """The runs under OUT that this table leaves out, one line each (never averaged in)."""
    if not others:
        return ""
    lines = ["", f"Not in this table (budget `{budget}`, seeds 0-{seeds - 1}): other runs found under this folder:", ""]
    for r in others:
        run = r.config["run"]
        lines.append(f"- `{r.path.parent.name}/{r.path.name}`: budget {run.get('budget')}, seed {run.get('seed')}")
    return "\n".join(lines) + "\n"


def to_json(table: pd.DataFrame, district: str) -> str:
    """{district, columns: {key: header}, rows: [{controller, seeds, <key>: {mean, std, ci95}, fallbacks}]}:
    std is the sample std over seeds (null for one seed), ci95 the bootstrap interval (null under 3 seeds)."""
    def num(x):
        return None if pd.isna(x) else float(x)

    rows = []
    for _, row in table.iterrows():
        entry = {"controller": row["controller"], "seeds": int(row["seeds"])}
        for col, _ in _table_columns():
            lo, hi = num(row[f"{col}_ci_lo"]), num(row[f"{col}_ci_hi"])
            entry[col] = {"mean": num(row[f"{col}_mean"]), "std": num(row[f"{col}_std"]),
                          "ci95": None if lo is None else [lo, hi]}
        entry["fallbacks"] = None if pd.isna(row["fallbacks"]) else int(row["fallbacks"])
        rows.append(entry)
    return json.dumps({"district": district, "columns": dict(_table_columns()), "rows": rows}, indent=2)


class StaleRun(ValueError):
    """A finished run under OUT that is not the run this leaderboard would write there."""


def _check_recorded(path: Path, cfg: RunConfig, *, settings: bool = True) -> None:
    """A finished run folder is reused only for the run it records, never for another budget; with
    `settings`, only if its controller's resolved config and env options are still what `cfg`
    resolves to today (a default changed since, e.g. the learners' hvac meaning, makes it stale)."""
    record = read_run(path).config
    recorded = record["run"]
    now = json.loads(json.dumps(cfg.record()))
    if recorded != now:
        diff = ", ".join(f"{k}={shown(recorded.get(k))}" for k in now if recorded.get(k) != now[k])
        unknown = sorted(set(recorded) - set(now))
        diff = ", ".join(filter(None, [diff, f"unknown key(s) {shown(unknown)}" if unknown else ""]))
        raise StaleRun(f"{path} holds a finished run with {diff}, not this leaderboard's; use another --out (or "
                       "--replace to move it aside and run it again)")
    if not settings:
        return
    stale = setting_differences(record, cfg, path / "config.json")
    if stale:
        raise StaleRun(f"{path} holds a finished run of {cfg.controller} recorded with {cut(', '.join(stale))}: "
                       "a default has changed since; use another --out, --replace to move it aside and run it "
                       "again (or --table-only to tabulate it as recorded)")


MARKER = ".coordbench-leaderboard"  # in every OUT a leaderboard wrote: its files are the leaderboard's to rewrite
LOCK = ".leaderboard.lock"
# What a leaderboard writes at the top of OUT; a folder holding only these (each as coordbench writes
# it) is one from before the marker (the committed studies), and is accepted, then marked.
_OWN = {"runs": "dir", "figures": "dir", "results.md": "# coordbench results", "report.md": "# coordbench report",
        "results.csv": "controller,seeds", "results.json": "{", "NOTES.md": "", LOCK: ""}


def _own_entry(entry: Path) -> bool:
    """Whether a top-level entry of an unmarked OUT is as a leaderboard writes it."""
    kind = _OWN.get(entry.name)
    if kind is None or entry.is_symlink():
        return False
    if kind == "dir":
        if not entry.is_dir():
            return False
        if entry.name == "runs":  # a folder per controller (and hidden checkpoints, temporaries)
            return all(p.is_dir() for p in entry.iterdir() if not p.name.startswith("."))
        return all(p.is_file() and p.suffix == ".png" for p in entry.iterdir())  # figures/
    if not entry.is_file():
        return False
    with open(entry, "rb") as f:  # its first bytes, as coordbench writes them (NOTES.md and the lock: any)
        return f.read(len(kind)).decode("utf-8", "replace").startswith(kind)


def _unmarked_leaderboard(out: Path) -> list[str]:
    """The entries of an unmarked OUT that show it is not a leaderboard folder (empty: it is one)."""
    return [entry.name for entry in sorted(out.iterdir()) if not _own_entry(entry)]


def check_leaderboard_dir(out: str | Path) -> None:
    """Refuse, in one line and before anything is written, a leaderboard OUT that coordbench must not
    write into: a file, or a folder that is neither empty nor a leaderboard folder (one holding the
    marker a leaderboard writes, or, written before the marker, only a leaderboard's own files)."""
    out = Path(out)
    if out.is_symlink() and not out.exists():
        raise RunFolderError(f"{out} is a broken link; choose another --out")
    if out.exists() and not out.is_dir():
        raise RunFolderError(f"{out} exists and is not a folder; the leaderboard writes a folder, choose another --out")
    if not out.is_dir() or (out / MARKER).is_file():
        return
    try:
        foreign = _unmarked_leaderboard(out)
    except OSError as err:
        raise RunFolderError(f"cannot read the folder {out}: {err.strerror or type(err).__name__}") from None
    if foreign:
        raise RunFolderError(f"{out} is not a leaderboard folder (it holds {cut(', '.join(foreign))}, which coordbench "
                             "did not write); refusing to write into it: choose another --out (new or empty)")


def _check_arguments(*, district, controllers, seeds, budget, executor, workers, reference=None,
                     train_days=None) -> None:
    """The leaderboard's arguments, each refused in one line naming it, before OUT is touched."""
    from coordbench.envs.district import load_district

    if not isinstance(seeds, int) or isinstance(seeds, bool) or not 1 <= seeds <= MAX_SEEDS:
        raise ValueError(f"--seeds must be a whole number in [1, {MAX_SEEDS}] (seeds 0..N-1 per controller), got "
                         f"{shown(seeds)}")
    if workers is not None and (not isinstance(workers, int) or isinstance(workers, bool) or workers < 1):
        raise ValueError(f"--workers must be a whole number of at least 1 (parallel runs), got {shown(workers)}")
    if executor not in EXECUTORS:
        raise ValueError(f"unknown --executor {shown(executor)} (known: {', '.join(EXECUTORS)})")
    get_budget(budget)
    for name in controllers or ():
        registry.get(name)  # fail fast on a typo, before any simulation
    load_district(district)
    RunConfig(controller="rbc", train_days=train_days)  # its one-line refusal of a bad value
    if reference is not None:
        from coordbench.envs.reference import reference_spec

        reference_spec(reference, "--reference")


MAX_SEEDS = 1000

FALLBACK_LIMIT_PCT = 5.0  # a row whose solver fell back in more hours than this is mostly its fallback's


class FallbackError(ValueError):
    """A model-based row whose solver fell back too often to be that controller's result."""


def fallback_pct(metrics: dict) -> float | None:
    """Share of a run's hours (train and test) in which the controller's solver fell back, %."""
    parts = [metrics[p].get("controller", {}) for p in ("train", "test")]
    if any("fallbacks" not in c or not c.get("hours") for c in parts):
        return None
    return 100.0 * sum(c["fallbacks"] for c in parts) / sum(c["hours"] for c in parts)


@contextlib.contextmanager
def _locked(out: Path):
    """One leaderboard at a time per OUT: a lock held by this live process (released at its exit)."""
    import fcntl

    try:
        out.mkdir(parents=True, exist_ok=True)
        f = open(out / LOCK, "a+")
    except OSError as err:
        raise RunFolderError(f"cannot write the leaderboard folder {out}: {err.strerror or type(err).__name__}") from None
    with f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            raise ValueError(f"another leaderboard (pid {f.read(20).strip() or '?'}) is writing {out}; wait for it "
                             "or use another --out") from None
        try:
            f.seek(0)
            f.truncate()
            f.write(str(os.getpid()))
            f.flush()
            if not (out / MARKER).is_file():
                (out / MARKER).write_text("This folder was written by `coordbench leaderboard`: its results, report, "
                                          "figures and run folders are rewritten by the next leaderboard on it.\n")
        except OSError as err:
            raise RunFolderError(f"cannot write the leaderboard folder {out}: {err.strerror or type(err).__name__}") \
                from None
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _remove_if_untouched(out: Path) -> None:
    """Remove a leaderboard OUT created by a leaderboard that was refused before writing anything: its
    lock and marker and empty folders, nothing else (a folder with a file in it stays)."""
    if out.is_symlink() or not out.is_dir():
        return
    for folder, _, files in os.walk(out, topdown=False):
        if set(files) - ({LOCK, MARKER} if Path(folder) == out else set()):
            return
    with contextlib.suppress(OSError):
        for name in (LOCK, MARKER):
            (out / name).unlink(missing_ok=True)
    for folder, _, _ in os.walk(out, topdown=False):
        with contextlib.suppress(OSError):
            os.rmdir(folder)


def leaderboard(*, district: str = "vermont25", controllers: list[str] | None = None, seeds: int = 1,
                budget: str = "quick", out: str | Path = "results", data_dir=None, progress: bool = True,
                executor: str = "process", workers: int | None = None, ray_address: str | None = None,
                figures: bool = True, allow_fallbacks: bool = False, seeds_together: bool = False,
                backend: str = "fast", table_only: bool = False, replace: bool = False, reference: str | None = None,
                train_days: int | None = None, options: dict | None = None) -> pd.DataFrame:
    """Run controllers x seeds (skipping finished run folders), then write results.md/csv/json,
    the figures and report.md, all built from the run folders on disk. With `table_only`, run
    nothing: the table of what has finished (a study run across sessions; each row counts its
    seeds), from the folders of this budget and seeds 0..seeds-1; with no `controllers`, of every
    controller finished there (registered variants included). A model-based row whose
    solver fell back in more than FALLBACK_LIMIT_PCT of its hours raises FallbackError after
    everything is written, unless `allow_fallbacks`. With `seeds_together`, the unfinished seeds
    of each learner that can (its `seeds_together` flag) train together in one job (`runner.run_seeds`).

    OUT must be new, empty or a leaderboard folder (`check_leaderboard_dir`; a marker file says so);
    a finished run there of another config is refused, or with `replace` moved aside
    (`seed_N.replaced-*`, never deleted) and run again. A failed run found there (a metric that is
    not a finite number) is listed under the table, not averaged, and RunFailed is raised once
    everything is written. A refused leaderboard leaves a new OUT as it found it: absent.

    `reference` (a name of envs/reference.py; None: the district's own), `train_days` and
    `options` (RunConfig's: overrides of every controller's config, on top of a preset's) are
    every run's."""
    out = Path(out)
    _check_arguments(district=district, controllers=controllers, seeds=seeds, budget=budget, executor=executor,
                     workers=workers, reference=reference, train_days=train_days)
    check_leaderboard_dir(out)
    if table_only and not out.is_dir():
        raise FileNotFoundError(f"no finished {district_name(district)} runs under {out}: no such folder")
    created = not out.exists()
    try:
        with _locked(out):
            return _leaderboard(district=district, controllers=controllers, seeds=seeds, budget=budget, out=out,
                                data_dir=data_dir, progress=progress, executor=executor, workers=workers,
                                ray_address=ray_address, figures=figures, allow_fallbacks=allow_fallbacks,
                                seeds_together=seeds_together, backend=backend, table_only=table_only,
                                replace=replace, reference=reference, train_days=train_days,
                                options=dict(options or {}))
    except BaseException:
        if created:
            _remove_if_untouched(out)
        raise


def _prepare(first: list, district: str, data_dir, *, calibrate: bool, side_by_side: bool, on_done) -> None:
    """Run the RBC yardstick's job (`first`, empty when finished), then the heating-curve
    calibration if `calibrate`. With `side_by_side` (a local pool of two or more workers) and a
    baseline missing from the cache, the missing simulations run side by side, a process each: the
    baselines of both periods and the calibration, the RBC's own episodes once the baselines are
    done. Only cached data is computed out of process; a failure there is met again, and reported
    as before, by the serial steps."""
    from coordbench.envs.calibrate import design_load_kw, design_load_path
    from coordbench.envs.district import load_district
    from coordbench.envs.uncontrolled import baseline_path, run_baseline

    d = load_district(district)
    periods = [p for p in PERIODS if not baseline_path(d, p, data_dir).is_file()] if first else []
    if side_by_side and periods:
        # A process each: on two cores about as fast as two workers in turn (40-43 s on vermont25), simpler.
        with process_pool(len(periods) + calibrate, 1) as pool:
            baselines = [pool.submit(run_baseline, d, p, data_dir) for p in periods]
            if calibrate:
                pool.submit(design_load_kw, d, data_dir)
            wait(baselines)
            execute(first, executor="serial", data_dir=data_dir, on_done=on_done)
    else:
        execute(first, executor="serial", data_dir=data_dir, on_done=on_done)
    if calibrate:  # a cache read once a worker computed it; computed (or its error raised) here otherwise
        design_load_kw(d, data_dir)


def _group_seeds(todo: list) -> list:
    """The jobs with each seeds-together learner's unfinished seeds as one job (configs, folders)."""
    groups: dict[str, list] = {}
    out = []
    for cfg, path in todo:
        if registry.get(cfg.controller).seeds_together:
            if cfg.controller not in groups:
                groups[cfg.controller] = []
                out.append(groups[cfg.controller])
            groups[cfg.controller].append((cfg, path))
        else:
            out.append([(cfg, path)])
    return [job[0] if len(job) == 1 else ([c for c, _ in job], [p for _, p in job]) for job in out]


def _leaderboard(*, district, controllers, seeds, budget, out, data_dir, progress, executor, workers, ray_address,
                 figures, allow_fallbacks, seeds_together, backend, table_only, replace, reference,
                 train_days, options) -> pd.DataFrame:
    names = controllers
    if not names:  # the leaderboard's rows; for a table only, what finished under out (variants included)
        finished = {r.config["run"]["controller"] for r in finished_runs(
            out, district_name(district), budget=budget, seeds=seeds)} if table_only else set()
        names = sorted(finished or (n for n, s in registry.controllers().items() if s.in_leaderboard),
                       key=lambda n: (not registry.get(n).passive, n))
    for name in names:
        registry.get(name).make_config(options)  # fail fast on a typo or an unknown option, before any simulation
    get_budget(budget)
    from coordbench.envs.district import load_district

    if reference is None:
        reference = load_district(district).reference_name
    out = Path(out)
    todo = []
    for controller in names:
        for seed in range(seeds):
            cfg, path = RunConfig(controller=controller, district=district, seed=seed, budget=budget,
                                  backend=backend, reference=reference, train_days=train_days,
                                  options=options), \
                run_dir(out, controller, seed)
            if is_complete(path):
                try:
                    _check_recorded(path, cfg, settings=not table_only)
                except StaleRun:
                    if not replace or table_only:
                        raise
                    aside = path.with_name(f"{path.name}.replaced-{uuid.uuid4().hex[:8]}")
                    os.replace(path, aside)  # moved aside, never deleted
                    log.warning("moved %s aside to %s (--replace): it recorded another config", path, aside.name)
                    todo.append((cfg, path))
            elif not table_only:
                todo.append((cfg, path))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(names) * seeds, initial=len(names) * seeds - len(todo), desc="leaderboard", unit="run",
                   disable=None)  # a bar on a terminal only: no carriage-return lines in a log file
    on_done = (lambda cfg: bar.update(1)) if bar is not None else None
    # The RBC runs first, on its own: its loads are every other run's spatial-variability yardstick
    # (cached), and it fills the shared caches (baselines, heat-pump sizes, the heating-curve
    # calibration: minutes on vermont25) before workers start, so that no worker computes them again.
    first = [job for job in todo if job[0].controller == YARDSTICK][:1]
    rest = [job[0] for job in todo if job not in first and not registry.get(job[0].controller).passive]
    calibrate = any(needs_design_load(env_options(registry.get(c.controller).make_config(c.options))["hvac_action"],
                                      load_district(district).hvac_mode) for c in rest)
    failed = None
    try:
        try:
            _prepare(first, district, data_dir, calibrate=calibrate, on_done=on_done,
                     side_by_side=executor == "process" and (workers or default_workers()) > 1)
        except RunFailed as e:
            stopped = len(todo) - len(first)
            raise RunFailed(f"the RBC yardstick run failed ({e.args[0].split('(', 1)[-1].rsplit(')', 1)[0]}); "
                            f"{stopped} other run(s) were not started, since every run's spatial variability "
                            "needs its loads") from None
        # Learners first: they are the long runs, so the fixed controllers fill the pool's gaps
        # at the end instead of delaying the learners' start; of those, the model-based ones
        # (the MPCs' QP per hour, the longest fixed runs) before the model-free ones.
        def order(job):
            spec = registry.get(job[0].controller)
            return not spec.learns, not spec.learns and not spec.needs_state

        jobs = sorted((job for job in todo if job not in first), key=order)
        execute(_group_seeds(jobs) if seeds_together else jobs, executor=executor, workers=workers, data_dir=data_dir,
                ray_address=ray_address, on_done=on_done)
    except RunFailed as e:
        failed = e  # the table and figures of every finished run are still written, then this is raised
    finally:
        if bar is not None:
            bar.close()
    name = district_name(district)
    table = build_table(out, name, budget=budget, seeds=seeds)
    if not table.empty:
        table = table[table["controller"].isin(names)].reset_index(drop=True)
    broken = [r for r in failed_runs(out, name, budget=budget, seeds=seeds) if r.config["run"]["controller"] in names]
    if failed is not None:  # its error names the runs that failed now; these are listed in results.md
        for r in broken:
            log.warning("a failed run, not averaged: %s", r.problem)
    elif broken:
        failed = RunFailed(f"{len(broken)} finished run(s) under {out} are failed runs, not averaged ("
                           + "; ".join(cut(r.problem) for r in broken[:3])
                           + (f"; and {len(broken) - 3} more" if len(broken) > 3 else "")
                           + "); remove a failed run's folder to run it again")
    if table.empty:  # nothing of these controllers finished: no table to write
        raise failed if failed is not None else FileNotFoundError(
            f"no finished {name} runs of {cut(', '.join(names))} under {out}")
    table.to_csv(out / "results.csv", index=False)
    others = other_runs(out, name, budget=budget, seeds=seeds)
    (out / "results.md").write_text(to_markdown(table, name) + _failed_note(broken) + _others_note(others, budget, seeds))
    (out / "results.json").write_text(to_json(table, name))
    if figures:
        from .report import write_report

        write_report(out, district, names, data_dir=data_dir, budget=budget, seeds=seeds)
    if failed is not None:
        raise failed
    heavy = table[table["fallback_pct"] > FALLBACK_LIMIT_PCT] if "fallback_pct" in table else table.iloc[:0]
    if len(heavy) and not allow_fallbacks:
        rows = ", ".join(f"{r.controller} ({r.fallback_pct:.0f} % of hours)" for r in heavy.itertuples())
        raise FallbackError(f"solver fallbacks above {FALLBACK_LIMIT_PCT:g} % of hours in {rows}: those rows are "
                            "mostly the fallback's (marked in results.md); pass --allow-fallbacks to accept them")
    return table
