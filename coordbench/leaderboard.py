"""The leaderboard: run controllers x seeds on a district, then build the SPEC's results table
from the run folders on disk (never from memory), so a rerun resumes and skips finished runs."""

from __future__ import annotations

import contextlib
import json
import os
from concurrent.futures import wait
from dataclasses import MISSING, asdict, fields
from pathlib import Path

import numpy as np
import pandas as pd

from coordbench.envs.hvac import LOAD_CURVE_ACTIONS
from coordbench.envs.reward import RewardConfig

from . import registry
from .budgets import get_budget
from .executors import RunFailed, default_workers, execute, process_pool
from .metrics import YARDSTICK
from .results import district_name, finished_runs, is_complete, other_runs, read_run
from .runner import PERIODS, RunConfig, env_options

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


def run_dir(out: Path, controller: str, seed: int) -> Path:
    return Path(out) / "runs" / controller / f"seed_{seed}"


def build_table(out: str | Path, district: str, *, budget: str | None = None, seeds: int | None = None) -> pd.DataFrame:
    """Mean and std over seeds per controller, from the complete run folders under `out` (of
    `budget` and seeds 0..seeds-1 when given: a run of another budget or seed is never averaged in)."""
    rows = []
    for r in finished_runs(out, district, budget=budget, seeds=seeds):
        # Hours where a model-based controller's solve failed and its documented fallback acted.
        fallbacks = [r.metrics[p].get("controller", {}).get("fallbacks") for p in ("train", "test")]
        share = fallback_pct(r.metrics)
        rows.append({"controller": r.config["run"]["controller"], "seed": r.config["run"]["seed"],
                     **{col: r.metrics[p][key] for col, p, key, _ in COLUMNS},
                     "fallbacks": np.nan if None in fallbacks else sum(fallbacks),
                     "fallback_pct": np.nan if share is None else share})
    if not rows:
        return pd.DataFrame()
    df = pd.DataFrame(rows)
    agg = df.groupby("controller", sort=False)
    table = pd.DataFrame({"seeds": agg.size()})
    for col, *_ in COLUMNS:
        table[f"{col}_mean"] = agg[col].mean()
        table[f"{col}_std"] = agg[col].std(ddof=1)  # sample std over seeds (NaN for one seed)
        ci = agg[col].apply(lambda v: bootstrap_ci(v.to_numpy(float)))
        table[f"{col}_ci_lo"], table[f"{col}_ci_hi"] = ci.str[0], ci.str[1]
    table["fallbacks"] = agg["fallbacks"].sum(min_count=1)  # over seeds, train + test
    table["fallback_pct"] = agg["fallback_pct"].mean()
    return table.reset_index()


CI_MIN_SEEDS = 3  # fewer seeds give no interval worth printing


def bootstrap_ci(values: np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean over seeds (fixed resampling seed, so a table is
    reproducible); NaN with fewer than CI_MIN_SEEDS values."""
    values = values[np.isfinite(values)]
    if len(values) < CI_MIN_SEEDS:
        return (np.nan, np.nan)
    if np.ptp(values) == 0:
        return (float(values[0]), float(values[0]))
    from scipy.stats import bootstrap

    res = bootstrap((values,), np.mean, confidence_level=level, n_resamples=4999, method="percentile",
                    random_state=np.random.default_rng(0))
    return (float(res.confidence_interval.low), float(res.confidence_interval.high))


def _cell(row, col: str) -> str:
    m, s, lo, hi = (row[f"{col}_{k}"] for k in ("mean", "std", "ci_lo", "ci_hi"))
    if pd.isna(m):
        return "n/a"
    if row["seeds"] == 1:
        return f"{m:.2f}"
    return f"{m:.2f} ± {s:.2f}" + ("" if pd.isna(lo) else f" [{lo:.2f}, {hi:.2f}]")


def to_markdown(table: pd.DataFrame, district: str) -> str:
    heads = ["Controller", "Seeds"] + [h for *_, h in COLUMNS] + ["Solver fallbacks [h]"]
    lines = [f"# coordbench results: {district}", "",
             f"Mean ± sample std over seeds; with {CI_MIN_SEEDS} or more seeds, [95 % bootstrap interval of the mean].",
             "", "| " + " | ".join(heads) + " |", "|" + "|".join("---" for _ in heads) + "|"]
    for _, row in table.iterrows():
        cells = [row["controller"], str(int(row["seeds"]))]
        for col, *_ in COLUMNS:
            cells.append(_cell(row, col))
        fb = "" if pd.isna(row["fallbacks"]) else str(int(row["fallbacks"]))
        if not pd.isna(row.get("fallback_pct", np.nan)) and row["fallback_pct"] > FALLBACK_LIMIT_PCT:
            fb += f" (**{row['fallback_pct']:.0f} % of hours: mostly the fallback's row**)"
        cells.append(fb)
        lines.append("| " + " | ".join(cells) + " |")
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
        for col, *_ in COLUMNS:
            lo, hi = num(row[f"{col}_ci_lo"]), num(row[f"{col}_ci_hi"])
            entry[col] = {"mean": num(row[f"{col}_mean"]), "std": num(row[f"{col}_std"]),
                          "ci95": None if lo is None else [lo, hi]}
        entry["fallbacks"] = None if pd.isna(row["fallbacks"]) else int(row["fallbacks"])
        rows.append(entry)
    return json.dumps({"district": district, "columns": {col: head for col, _, _, head in COLUMNS}, "rows": rows},
                      indent=2)


def _check_recorded(path: Path, cfg: RunConfig, *, settings: bool = True) -> None:
    """A finished run folder is reused only for the run it records, never for another budget; with
    `settings`, only if its controller's resolved config and env options are still what `cfg`
    resolves to today (a default changed since, e.g. the learners' hvac meaning, makes it stale)."""
    record = read_run(path).config
    recorded = record["run"]
    if recorded != json.loads(json.dumps(asdict(cfg))):
        diff = ", ".join(f"{k}={recorded.get(k)!r}" for k in asdict(cfg) if recorded.get(k) != asdict(cfg)[k])
        raise ValueError(f"{path} holds a finished run with {diff}, not this leaderboard's; use another --out")
    if not settings:
        return
    spec = registry.get(cfg.controller)
    controller_cfg = spec.make_config(cfg.options)
    now = json.loads(json.dumps({**asdict(controller_cfg), **({} if spec.passive else env_options(controller_cfg))}))
    then = {**record.get("controller_config", {}), **(record.get("env_options") or {})}
    # A setting added after the run was recorded is absent from its record; at its default (what
    # the code did before the setting existed) the run is still this one.
    added = {f.name: f.default for f in fields(controller_cfg) if f.default is not MISSING}
    added = json.loads(json.dumps({**added, "tracking_credit": RewardConfig.tracking_credit}))
    stale = [f"{k}={then.get(k)!r} (now {v!r})" for k, v in now.items()
             if (then[k] if k in then else added.get(k, _ABSENT)) != v]
    if stale:
        raise ValueError(f"{path} holds a finished run of {cfg.controller} recorded with {', '.join(stale)}: "
                         "a default has changed since; use another --out (or --table-only to tabulate it as recorded)")


_ABSENT = object()  # a setting neither recorded nor added since with a default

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

    out.mkdir(parents=True, exist_ok=True)
    with open(out / ".leaderboard.lock", "a+") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            raise ValueError(f"another leaderboard (pid {f.read().strip() or '?'}) is writing {out}; wait for it "
                             "or use another --out") from None
        f.seek(0)
        f.truncate()
        f.write(str(os.getpid()))
        f.flush()
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def leaderboard(*, district: str = "vermont25", controllers: list[str] | None = None, seeds: int = 1,
                budget: str = "quick", out: str | Path = "results", data_dir=None, progress: bool = True,
                executor: str = "process", workers: int | None = None, ray_address: str | None = None,
                figures: bool = True, allow_fallbacks: bool = False, seeds_together: bool = False,
                backend: str = "fast", table_only: bool = False) -> pd.DataFrame:
    """Run controllers x seeds (skipping finished run folders), then write results.md/csv/json,
    the figures and report.md, all built from the run folders on disk. With `table_only`, run
    nothing: the table of what has finished (a study run across sessions; each row counts its
    seeds), from the folders of this budget and seeds 0..seeds-1; with no `controllers`, of every
    controller finished there (registered variants included). A model-based row whose
    solver fell back in more than FALLBACK_LIMIT_PCT of its hours raises FallbackError after
    everything is written, unless `allow_fallbacks`. With `seeds_together`, the unfinished seeds
    of each learner that can (its `seeds_together` flag) train together in one job (`runner.run_seeds`)."""
    with _locked(Path(out)):
        return _leaderboard(district=district, controllers=controllers, seeds=seeds, budget=budget, out=out,
                            data_dir=data_dir, progress=progress, executor=executor, workers=workers,
                            ray_address=ray_address, figures=figures, allow_fallbacks=allow_fallbacks,
                            seeds_together=seeds_together, backend=backend, table_only=table_only)


def _prepare(first: list, district: str, data_dir, *, calibrate: bool, side_by_side: bool, on_done) -> None:
    """Run the RBC yardstick's job (`first`, empty when finished), then the heating-curve
    calibration if `calibrate`. With `side_by_side` (a local pool of two or more workers) and a
    baseline missing from the cache, the missing simulations run side by side, a process each: the
    baselines of both periods and the calibration, the RBC's own episodes once the baselines are
    done. Only cached data is computed out of process; a failure there is met again, and reported
    as before, by the serial steps."""
    from coordbench.envs.baseline import baseline_path, run_baseline
    from coordbench.envs.district import load_district
    from coordbench.envs.hvac import design_load_kw, design_load_path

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
                 figures, allow_fallbacks, seeds_together, backend, table_only) -> pd.DataFrame:
    names = controllers
    if not names:  # the leaderboard's rows; for a table only, what finished under out (variants included)
        finished = {r.config["run"]["controller"] for r in finished_runs(
            out, district_name(district), budget=budget, seeds=seeds)} if table_only else set()
        names = sorted(finished or (n for n, s in registry.controllers().items() if s.in_leaderboard),
                       key=lambda n: (not registry.get(n).passive, n))
    for name in names:
        registry.get(name)  # fail fast on a typo, before any simulation
    get_budget(budget)
    out = Path(out)
    todo = []
    for controller in names:
        for seed in range(seeds):
            cfg, path = RunConfig(controller=controller, district=district, seed=seed, budget=budget,
                                  backend=backend), \
                run_dir(out, controller, seed)
            if is_complete(path):
                _check_recorded(path, cfg, settings=not table_only)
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
    calibrate = any(env_options(registry.get(c.controller).make_config(c.options))["hvac_action"] in LOAD_CURVE_ACTIONS
                    for c in rest)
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
    if table.empty:  # nothing of these controllers finished: no table to write
        raise failed if failed is not None else FileNotFoundError(
            f"no finished {name} runs of {', '.join(names)} under {out}")
    table.to_csv(out / "results.csv", index=False)
    others = other_runs(out, name, budget=budget, seeds=seeds)
    (out / "results.md").write_text(to_markdown(table, name) + _others_note(others, budget, seeds))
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
