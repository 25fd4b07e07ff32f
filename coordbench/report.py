"""report.md: the results table, its provenance and every figure on one page, from disk."""

from __future__ import annotations

from pathlib import Path

from .figures import FIGURES, make_figures
from .results import finished_runs


def _provenance(out: Path, district: str, controllers: list[str]) -> list[str]:
    lines = ["| Controller | Seeds | Budget (train steps) | Code version | Training wall time [s] | Test episode [s] |",
             "|---|---|---|---|---|---|"]
    for name in controllers:
        runs = finished_runs(out, district, name)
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


def write_report(out: str | Path, district: str, controllers: list[str], data_dir=None) -> Path:
    """Write OUT/figures/*.png and OUT/report.md; the table is OUT/results.md (written first)."""
    out = Path(out)
    rbc_load = None
    if "rbc" not in controllers:
        from .runner import rbc_loads

        rbc_load = rbc_loads(district, "test", data_dir)
    paths = make_figures(out, district, controllers, rbc_load=rbc_load)
    table = (out / "results.md").read_text().split("\n", 2)[2]  # without its title line
    lines = [f"# coordbench report: {district}", "",
             "The SPEC's results table (mean ± std over seeds; train = January, test = February, frozen "
             "controllers), then the figures, all on the test period. Every number comes from the run "
             "folders under `runs/` (config, seed, code version in each `config.json`).", "",
             table.strip(), "", "## Runs", "", *_provenance(out, district, controllers), "", "## Figures", ""]
    for key, caption in FIGURES.items():
        if key in paths:
            lines += [f"### {caption}", "", f"![{caption}]({paths[key].relative_to(out).as_posix()})", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path
