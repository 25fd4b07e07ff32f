"""report.md: the results table, its provenance and every figure on one page, from disk."""

from __future__ import annotations

from pathlib import Path

from .figures import FIGURES, make_figures
from .metrics import YARDSTICK
from .results import district_name, finished_runs


def _provenance(out: Path, district: str, controllers: list[str], **select) -> list[str]:
    lines = ["| Controller | Seeds | Budget (train steps) | Code version | Training wall time [s] | Test episode [s] |",
             "|---|---|---|---|---|---|"]
    for name in controllers:
        runs = finished_runs(out, district, name, **select)
        if not runs:
            continue
        budgets = sorted({f"{r.config['budget']['name']} ({r.config['budget'].get('train_steps', '?')})" for r in runs})
        versions = sorted({r.config["code_version"][:12] + ("-dirty" if r.config["code_version"].endswith("-dirty")
                                                            else "") for r in runs})
        fit = [r.config.get("wall_time_s", {}).get("fit_s") for r in runs]
        test = [r.config.get("wall_time_s", {}).get("test_episode_s") for r in runs]
        fit_txt = "-" if None in fit else f"{sum(fit) / len(fit):.0f}"
        test_txt = "-" if None in test else f"{sum(test) / len(test):.0f}"
        lines.append(f"| {name} | {len(runs)} | {', '.join(budgets)} | {', '.join(versions)} | {fit_txt} | {test_txt} |")
    return lines


GAP = 2.0  # a run whose test discomfort exceeds GAP x its train discomfort is flagged


def _generalisation(out: Path, district: str, controllers: list[str], **select) -> list[str]:
    """Runs whose frozen controller is much less comfortable on the test period than on the train period."""
    flagged = []
    for name in controllers:
        for r in finished_runs(out, district, name, **select):
            train, test = r.metrics["train"]["discomfort_kh"], r.metrics["test"]["discomfort_kh"]
            if test > GAP * max(train, 1e-9) and test > 1.0:
                flagged.append(f"- **{name} seed {r.config['run']['seed']}**: test discomfort {test:.1f} K.h per "
                               f"house, {test / max(train, 1e-9):.1f}x its train {train:.1f} K.h")
    head = f"Runs whose test discomfort is more than {GAP:g}x their train discomfort (the frozen policy does not carry over):"
    return [head, ""] + (flagged or ["none."])


def write_report(out: str | Path, district: str, controllers: list[str], data_dir=None, budget: str | None = None,
                 seeds: int | None = None) -> Path:
    """Write OUT/figures/*.png and OUT/report.md from the runs of `budget` and seeds 0..seeds-1
    (all runs when not given); the table is OUT/results.md (written first)."""
    out = Path(out)
    select = {"budget": budget, "seeds": seeds}
    rbc_load = None
    if YARDSTICK not in controllers:
        from .runner import rbc_loads

        rbc_load = rbc_loads(district, "test", data_dir)
    paths = make_figures(out, district, controllers, rbc_load=rbc_load, **select)
    table = (out / "results.md").read_text().split("\n", 2)[2]  # without its title line
    lines = [f"# coordbench report: {district_name(district)}", "",
             "The SPEC's results table (mean ± std over seeds; train = January, test = February, frozen "
             "controllers), then the figures, all on the test period. Every number comes from the run "
             "folders under `runs/` (config, seed, code version in each `config.json`).", "",
             table.strip(), "", "## Train/test gap", "", *_generalisation(out, district, controllers, **select), "",
             "## Runs", "", *_provenance(out, district, controllers, **select), "", "## Figures", ""]
    for key, caption in FIGURES.items():
        if key in paths:
            lines += [f"### {caption}", "", f"![{caption}]({paths[key].relative_to(out).as_posix()})", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path
