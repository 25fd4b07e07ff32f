"""The leaderboard: run controllers x seeds on a district, then build the SPEC's results table
from the run folders on disk (never from memory), so a rerun resumes and skips finished runs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from . import registry
from .results import is_complete, read_run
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
    for path in sorted((Path(out) / "runs").glob("*/seed_*")):
        if not is_complete(path):
            continue
        r = read_run(path)
        if r.config["district"]["name"] != district:
            continue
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


def leaderboard(*, district: str = "vermont25", controllers: list[str] | None = None, seeds: int = 1,
                budget: str = "quick", out: str | Path = "results", data_dir=None, progress: bool = True) -> pd.DataFrame:
    names = controllers or sorted((n for n, s in registry.controllers().items() if s.in_leaderboard),
                                  key=lambda n: (not registry.get(n).passive, n))
    for name in names:
        registry.get(name)  # fail fast on a typo, before any simulation
    out = Path(out)
    # The RBC runs first: its loads are every other controller's spatial-variability yardstick.
    jobs = [(c, s) for c in sorted(names, key=lambda c: c != "rbc") for s in range(seeds)]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), desc="leaderboard", unit="run")
    for controller, seed in jobs:
        path = run_dir(out, controller, seed)
        if not is_complete(path):
            if bar is not None:
                bar.set_postfix_str(f"{controller} seed {seed}")
            run(RunConfig(controller=controller, district=district, seed=seed, budget=budget), path,
                data_dir=data_dir, progress=progress)
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    table = build_table(out, district)
    table = table[table["controller"].isin(names)].reset_index(drop=True)
    table.to_csv(out / "results.csv", index=False)
    (out / "results.md").write_text(to_markdown(table, district))
    (out / "results.json").write_text(to_json(table, district))
    return table
