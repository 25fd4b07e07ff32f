"""The leaderboard: run controllers x seeds on a district, then build the SPEC's results table
from the run folders on disk (never from memory), so a rerun resumes and skips finished runs."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pandas as pd

from . import registry
from .budgets import get_budget
from .executors import RunFailed, execute
from .results import finished_runs, is_complete, read_run
from .runner import RunConfig, run

# (column, period, metric key, header)
COLUMNS = (
    ("train_nmbe", "train", "nmbe", "NMBE train [%]"),
    ("train_cvrmse", "train", "cvrmse", "CVRMSE train [%]"),
    ("test_nmbe", "test", "nmbe", "NMBE test [%]"),
    ("test_cvrmse", "test", "cvrmse", "CVRMSE test [%]"),
    ("test_exceedance", "test", "exceedance_pct", "Exceedance test [%]"),
    ("test_discomfort", "test", "discomfort_kh", "Discomfort test [K.h]"),
    ("test_sv_med", "test", "sv_med_kwh", "SV_med test [kWh]"),
)


def run_dir(out: Path, controller: str, seed: int) -> Path:
    return Path(out) / "runs" / controller / f"seed_{seed}"


def build_table(out: str | Path, district: str) -> pd.DataFrame:
    """Mean and std over seeds per controller, from every complete run folder under `out`."""
    rows = []
    for r in finished_runs(out, district):
        # Hours where a model-based controller's solve failed and its documented fallback acted.
        fallbacks = [r.metrics[p].get("controller", {}).get("fallbacks") for p in ("train", "test")]
        rows.append({"controller": r.config["run"]["controller"], "seed": r.config["run"]["seed"],
                     **{col: r.metrics[p][key] for col, p, key, _ in COLUMNS},
                     "fallbacks": np.nan if None in fallbacks else sum(fallbacks)})
    if not rows:
        return pd.DataFrame()
    df = pd.DataFrame(rows)
    agg = df.groupby("controller", sort=False)
    table = pd.DataFrame({"seeds": agg.size()})
    for col, *_ in COLUMNS:
        table[f"{col}_mean"] = agg[col].mean()
        table[f"{col}_std"] = agg[col].std(ddof=0)
    table["fallbacks"] = agg["fallbacks"].sum(min_count=1)  # over seeds, train + test
    return table.reset_index()


def to_markdown(table: pd.DataFrame, district: str) -> str:
    heads = ["Controller", "Seeds"] + [h for *_, h in COLUMNS] + ["Solver fallbacks [h]"]
    lines = [f"# coordbench results: {district}", "", "| " + " | ".join(heads) + " |",
             "|" + "|".join("---" for _ in heads) + "|"]
    for _, row in table.iterrows():
        cells = [row["controller"], str(int(row["seeds"]))]
        for col, *_ in COLUMNS:
            m, s = row[f"{col}_mean"], row[f"{col}_std"]
            cells.append("n/a" if pd.isna(m) else (f"{m:.2f}" if row["seeds"] == 1 else f"{m:.2f} ± {s:.2f}"))
        cells.append("" if pd.isna(row["fallbacks"]) else str(int(row["fallbacks"])))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def to_json(table: pd.DataFrame, district: str) -> str:
    """{district, columns: {key: header}, rows: [{controller, seeds, <key>: {mean, std}, fallbacks}]}."""
    rows = []
    for _, row in table.iterrows():
        entry = {"controller": row["controller"], "seeds": int(row["seeds"])}
        for col, *_ in COLUMNS:
            entry[col] = {"mean": float(row[f"{col}_mean"]), "std": float(row[f"{col}_std"])}
        entry["fallbacks"] = None if pd.isna(row["fallbacks"]) else int(row["fallbacks"])
        rows.append(entry)
    return json.dumps({"district": district, "columns": {col: head for col, _, _, head in COLUMNS}, "rows": rows},
                      indent=2)


def _check_recorded(path: Path, cfg: RunConfig) -> None:
    """A finished run folder is reused only for the run it records, never for another budget."""
    recorded = read_run(path).config["run"]
    if recorded != json.loads(json.dumps(asdict(cfg))):
        diff = ", ".join(f"{k}={recorded.get(k)!r}" for k in asdict(cfg) if recorded.get(k) != asdict(cfg)[k])
        raise ValueError(f"{path} holds a finished run with {diff}, not this leaderboard's; use another --out")


def leaderboard(*, district: str = "vermont25", controllers: list[str] | None = None, seeds: int = 1,
                budget: str = "quick", out: str | Path = "results", data_dir=None, progress: bool = True,
                executor: str = "process", workers: int | None = None, ray_address: str | None = None,
                figures: bool = True) -> pd.DataFrame:
    """Run controllers x seeds (skipping finished run folders), then write results.md/csv/json,
    the figures and report.md, all built from the run folders on disk."""
    names = controllers or sorted((n for n, s in registry.controllers().items() if s.in_leaderboard),
                                  key=lambda n: (not registry.get(n).passive, n))
    for name in names:
        registry.get(name)  # fail fast on a typo, before any simulation
    get_budget(budget)
    out = Path(out)
    todo = []
    for controller in names:
        for seed in range(seeds):
            cfg, path = RunConfig(controller=controller, district=district, seed=seed, budget=budget), \
                run_dir(out, controller, seed)
            if is_complete(path):
                _check_recorded(path, cfg)
            else:
                todo.append((cfg, path))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(names) * seeds, initial=len(names) * seeds - len(todo), desc="leaderboard", unit="run")
    on_done = (lambda cfg: bar.update(1)) if bar is not None else None
    # The RBC runs first, on its own: its loads are every other run's spatial-variability yardstick
    # (cached), and it fills the shared caches (heat-pump sizes, baseline) before workers start.
    first = [job for job in todo if job[0].controller == "rbc"][:1]
    failed = None
    try:
        execute(first, executor="serial", data_dir=data_dir, on_done=on_done)
        execute([job for job in todo if job not in first], executor=executor, workers=workers, data_dir=data_dir,
                ray_address=ray_address, on_done=on_done)
    except RunFailed as e:
        failed = e  # the table and figures of every finished run are still written, then this is raised
    finally:
        if bar is not None:
            bar.close()
    table = build_table(out, district)
    if table.empty:  # nothing finished: no table to write
        raise failed if failed is not None else FileNotFoundError(f"no finished {district} runs under {out}")
    table = table[table["controller"].isin(names)].reset_index(drop=True)
    table.to_csv(out / "results.csv", index=False)
    (out / "results.md").write_text(to_markdown(table, district))
    (out / "results.json").write_text(to_json(table, district))
    if figures:
        from .report import write_report

        write_report(out, district, names, data_dir=data_dir)
    if failed is not None:
        raise failed
    return table
