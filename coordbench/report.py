"""report.md: the results table, its provenance and every figure on one page, from disk."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import inputs
from .figures import FIGURES, make_figures, untraced_runs
from .results import district_name, finished_runs, table_cell


def _provenance(out: Path, district: str, controllers: list[str], **select) -> list[str]:
    lines = ["| Controller | Seeds | Budget (train steps) | Hvac action | Reference | Code version | Training wall time [s] | "
             "Test episode [s] | Machine |", "|---|---|---|---|---|---|---|---|---|"]
    for name in controllers:
        runs = finished_runs(out, district, name, **select)
        if not runs:
            continue
        budgets = sorted({f"{r.config['budget']['name']} ({r.config['budget'].get('train_steps', '?')})" for r in runs})
        versions = sorted({r.config["code_version"][:12] + ("-dirty" if r.config["code_version"].endswith("-dirty")
                                                            else "") for r in runs})
        # What the hvac action meant in each run (envs/hvac.py), as recorded: a default may have changed since.
        meanings = sorted({(r.config.get("env_options") or {}).get("hvac_action") or "-" for r in runs})
        # The reference r_k followed, with its parameters where the run recorded them (envs/reference.py).
        references = sorted({_reference(r.config) for r in runs})
        fit = [r.config.get("wall_time_s", {}).get("fit_s") for r in runs]
        test = [r.config.get("wall_time_s", {}).get("test_episode_s") for r in runs]
        fit_txt = "-" if None in fit else f"{sum(fit) / len(fit):.0f}"
        test_txt = "-" if None in test else f"{sum(test) / len(test):.0f}"
        # Where it ran: the CPU and torch's kernels ("-": recorded before runs named their machine).
        machines = sorted({f"{m['cpu']} ({m['torch_cpu_capability']})" if (m := r.config.get("machine")) else "-"
                           for r in runs})
        lines.append(f"| {name} | {len(runs)} | {', '.join(budgets)} | {', '.join(meanings)} | {', '.join(references)} | "
                     f"{', '.join(versions)} | "
                     f"{fit_txt} | {test_txt} | {', '.join(machines)} |")
    return lines


def _reference(config: dict) -> str:
    described = config.get("reference")
    if isinstance(described, dict) and isinstance(described.get("name"), str):
        params = ", ".join(f"{k} {v}" for k, v in described.items() if k not in ("name", "steps_per_day") and v is not None)
        return f"{described['name']} ({params})" if params else described["name"]
    run = config.get("run") or {}
    return str(run.get("reference", "constant_mean"))


GAP = 2.0  # a run whose test discomfort exceeds GAP x its train discomfort is flagged
_NAMED = 3  # at most this many houses are named as carrying a run's gap


def _carriers(run) -> str:
    """The houses that carry a flagged run's gap: the fewest (at most `_NAMED`), largest test-minus-
    GAP x train first, without which the other houses' mean is back under GAP x their train mean.
    A gap carried by one house is a different finding (a house whose physics changes between the
    periods) from one spread over the district (a policy that does not carry over)."""
    try:
        test, train = (np.asarray(run.metrics[p]["per_building"]["discomfort_kh"], dtype=float)
                       for p in ("test", "train"))
        ids = [b["id"] for b in run.config["district"]["buildings"]]
    except KeyError:  # a run folder without the per-building breakdown
        return ""
    order = np.argsort(-(test - GAP * train))
    for n in range(1, min(_NAMED, len(test) - 1) + 1):
        rest = np.setdiff1d(np.arange(len(test)), order[:n])
        if test[rest].mean() <= GAP * max(train[rest].mean(), 1e-9):
            named = ", ".join(f"B{i} ({ids[i]}: {test[i]:.1f} vs {train[i]:.1f})" for i in order[:n])
            return (f"; carried by {named}: without {'it' if n == 1 else 'them'}, {test[rest].mean():.1f} "
                    f"K.h vs train {train[rest].mean():.1f}")
    return "; spread over the houses"


def _generalisation(out: Path, district: str, controllers: list[str], **select) -> list[str]:
    """Runs whose frozen controller is much less comfortable on the test period than on the train
    period, and the houses that carry the gap."""
    flagged = []
    for name in controllers:
        for r in finished_runs(out, district, name, **select):
            train, test = r.metrics["train"]["discomfort_kh"], r.metrics["test"]["discomfort_kh"]
            if test > GAP * max(train, 1e-9) and test > 1.0:
                flagged.append(f"- **{name} seed {r.config['run']['seed']}**: test discomfort {test:.1f} K.h per "
                               f"house, {test / max(train, 1e-9):.1f}x its train {train:.1f} K.h{_carriers(r)}")
    head = (f"Runs whose test discomfort is more than {GAP:g}x their train discomfort (the frozen policy does not "
            "carry over), with the houses (K.h test vs train) that carry the gap when a few do:")
    return [head, ""] + (flagged or ["none."])


def _inputs(out: Path, district: str, controllers: list[str], **select) -> list[str]:
    """Learner runs whose frozen policy met, on the test period, inputs it read but never saw so
    in training (coordbench/inputs.py)."""
    flagged, checked, unrecorded = [], 0, 0
    for name in controllers:
        for r in finished_runs(out, district, name, **select):
            if not r.config.get("controller_flags", {}).get("learns"):
                continue
            cov = r.metrics["test"].get("inputs")
            if cov is None:  # a run folder from before the check
                unrecorded += 1
                continue
            checked += 1
            flagged += [f"- **{name} seed {r.config['run']['seed']}**: {line}" for line in inputs.flags(cov)]
    head = (f"Inputs a learned policy reads that, on the test period, were constant in its training, beyond "
            f"|z| = {inputs.Z_LIMIT:g} and the train episode's largest, or outside a house's train range in more than {inputs.OUTSIDE_LIMIT_PCT:g} % "
            f"of the hours ({checked} learner run(s) checked"
            + (f"; {unrecorded} older run folder(s) without the record" if unrecorded else "") + "):")
    return [head, ""] + (flagged or ["none."])


def _returns(out: Path, district: str, controllers: list[str], **select) -> list[str]:
    """The protocol's return of each row, train and test, with its tracking and comfort parts
    (results.csv, written first), and the setpoint each tuned-constant yardstick chose on the
    training period."""
    import pandas as pd

    path = out / "results.csv"
    table = pd.read_csv(path) if path.is_file() else None
    if table is None or "train_return_mean" not in table:
        return ["Not in this table's results.csv (written before the table carried the return).", ""]
    parts = [f"{period}_{key}" for period in ("train", "test")
             for key in ("return", "return_tracking", "return_comfort")]
    missing = bool(table[[f"{c}_mean" for c in parts]].isna().to_numpy().any())
    lines = ["The SPEC's shared reward at its default weights (`envs/reward.py`) summed over each period's hours, "
             "its tracking and comfort parts beside it (mean ± std over seeds"
             + ("; n/a: a run recorded before runs recorded the return, without its traces here" if missing else "")
             + ").", "",
             "| Controller | Seeds | Return train | tracking | comfort | Return test | tracking | comfort |",
             "|---|---|---|---|---|---|---|---|"]
    for _, row in table.iterrows():
        cells = [row["controller"], str(int(row["seeds"])), *(table_cell(row, c) for c in parts)]
        lines.append("| " + " | ".join(cells) + " |")
    held: dict[str, dict[str, list[int]]] = {}  # controller -> its setpoint (and how chosen) -> seeds
    for name in controllers:
        for r in finished_runs(out, district, name, **select):
            record = r.metrics["train"].get("controller", {})
            record = record if "setpoint_c" in record else record.get("building")  # battery_mpc_constant's
            if isinstance(record, dict) and isinstance(record.get("setpoint_c"), (int, float)):
                how = f"{record['setpoint_c']:.2f} degC ({record.get('chosen_by', '?')})"
                held.setdefault(name, {}).setdefault(how, []).append(r.config["run"]["seed"])
    if held:
        lines += ["", "Constant setpoints held (`search`: chosen on the training period by this return; `option`: "
                  "set): " + "; ".join(f"{name} {how} in seed(s) {', '.join(map(str, seeds))}"
                                       for name, hows in held.items() for how, seeds in hows.items()) + "."]
    return lines + [""]


def _untraced(out: Path, district: str, controllers: list[str], **select) -> list[str]:
    """Why the figures of per-step series were not redrawn, when they were not."""
    runs = untraced_runs(out, district, controllers, **select)
    if not runs:
        return []
    names = ", ".join(f"{r.config['run']['controller']} seed {r.config['run']['seed']}" for r in runs)
    return [f"The figures of per-step series were not redrawn: {len(runs)} run(s) of the table hold no "
            f"`traces.csv` here ({names}; a committed study keeps only each run's records, and its traces "
            "stay on the machine that ran it). Those shown are the files of an earlier build, if any; the "
            "learning curves are redrawn from every run's training record.", ""]


def write_report(out: str | Path, district: str, controllers: list[str], data_dir=None, budget: str | None = None,
                 seeds: int | None = None) -> Path:
    """Write OUT/figures/*.png and OUT/report.md from the runs of `budget` and seeds 0..seeds-1
    (all runs when not given); the table is OUT/results.md (written first)."""
    out = Path(out)
    select = {"budget": budget, "seeds": seeds}
    paths = make_figures(out, district, controllers, data_dir=data_dir, **select)
    table = (out / "results.md").read_text().split("\n", 2)[2]  # without its title line
    lines = [f"# coordbench report: {district_name(district)}", "",
             "The SPEC's results table (mean ± std over seeds; train = January, test = February, frozen "
             "controllers), then the figures, all on the test period. Every number comes from the run "
             "folders under `runs/` (config, seed, code version in each `config.json`).", "",
             table.strip(), "", "## Protocol return", "", *_returns(out, district, controllers, **select),
             "## Train/test gap", "", *_generalisation(out, district, controllers, **select), "",
             "## Inputs at test", "", *_inputs(out, district, controllers, **select), "",
             "## Runs", "", *_provenance(out, district, controllers, **select), "", "## Figures", "",
             *_untraced(out, district, controllers, **select)]
    for key, caption in FIGURES.items():
        path = paths.get(key)
        if path is None and (out / "figures" / f"{key}.png").is_file():
            path, caption = out / "figures" / f"{key}.png", f"{caption} (an earlier build: its title says its seeds)"
        if path is not None:
            lines += [f"### {caption}", "", f"![{caption}]({path.relative_to(out).as_posix()})", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path
