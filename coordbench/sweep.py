"""`coordbench sweep`: the leaderboard at every value of one or more axes, and one table of them.

An axis is a run field (`district`, `reference`, `train_days`, `budget`, `backend`) or a controller
option, by its key (`w_track`, or dotted into a nested option: `forecast_errors.load_sigma`), with
its values. Several axes make a grid. Each grid point is a leaderboard folder of its own,
`OUT/points/<axis>=<value>[,...]/`, so a killed sweep resumes like a leaderboard: finished runs
are reused. The sweep writes `OUT/sweep.csv`, `sweep.md`, `sweep.json` (every point's results
rows, the axes as leading columns) and, unless told not to, `OUT/figures/sweep_<metric>.png`:
each test metric against the first axis, one line per controller (and per value of any other
axis), and `OUT/figures/sweep_frontier.png`: the tracking-comfort plane (test CVRMSE and NMBE
against K.h), each controller's curve through the axis's values; `overlays` add a leaderboard's
rows as points and another sweep's curves (the study's frontier: a tracking weight swept for
the MPC and the yardstick, every leaderboard controller's point beside them). A `district` axis
as the first is drawn against the district's size (houses, log scale), a line per controller and
dataset: metrics against N.

An option value replaces that option of every controller in the sweep (of a preset's too, as
`--option` does); every controller must have it.
"""

from __future__ import annotations

import itertools
import json
import logging
import re
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from .leaderboard import leaderboard
from .text import cut, shown

log = logging.getLogger(__name__)
RUN_AXES = ("district", "reference", "train_days", "budget", "backend")
# The test metrics drawn against the axis: (results column stem, label).
FIGURE_METRICS = (("test_nmbe", "NMBE, %"), ("test_cvrmse", "CVRMSE, %"), ("test_exceedance", "exceedance, % of house-hours"),
                  ("test_discomfort", "discomfort, K.h per house"), ("test_sv_med", "SV_med, kWh"),
                  ("test_return", "protocol return"))
MAX_POINTS = 1000


@dataclass(frozen=True)
class Axis:
    name: str
    values: tuple

    @property
    def is_option(self) -> bool:
        return self.name not in RUN_AXES


def parse_axis(text: str) -> Axis:
    """`NAME=V1,V2,...`; values read as JSON where they parse (numbers, true, null), else as text."""
    name, eq, rest = str(text).partition("=")
    name = name.strip()
    if not eq or not name or not rest.strip():
        raise ValueError(f"--axis {shown(text)}: expected NAME=V1,V2,... (a run field of {', '.join(RUN_AXES)} "
                         "or a controller option)")
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*", name):
        raise ValueError(f"--axis {shown(text)}: {shown(name)} is not a field or option name (letters, digits, _ and .)")
    values = []
    for raw in rest.split(","):
        raw = raw.strip()
        if not raw:
            raise ValueError(f"--axis {shown(text)}: an empty value")
        try:
            values.append(json.loads(raw))
        except json.JSONDecodeError:
            values.append(raw)
    if len(set(map(json.dumps, values))) != len(values):
        raise ValueError(f"--axis {shown(text)}: a value is repeated")
    if name in ("district", "reference", "budget", "backend") and not all(isinstance(v, str) for v in values):
        raise ValueError(f"--axis {name}: every value must be a name, got {shown(values)}")
    return Axis(name=name, values=tuple(values))


def _nested(key: str, value) -> dict:
    """`a.b.c`, v -> {"a": {"b": {"c": v}}}."""
    head, _, rest = key.partition(".")
    return {head: _nested(rest, value) if rest else value}


def _merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _merge(out[k], v) if isinstance(out.get(k), dict) and isinstance(v, dict) else v
    return out


def _slug(value) -> str:
    text = Path(value).stem if isinstance(value, str) and value.endswith((".yaml", ".yml")) else \
        (value if isinstance(value, str) else json.dumps(value))
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text)[:60]


def point_name(point: dict) -> str:
    """The folder name of a grid point, `axis=value,...`."""
    return ",".join(f"{k}={_slug(v)}" for k, v in point.items())


def grid(axes: list[Axis]) -> list[dict]:
    names = [a.name for a in axes]
    if len(set(names)) != len(names):
        raise ValueError(f"--axis: {shown(names)} names an axis twice")
    points = [dict(zip(names, combo)) for combo in itertools.product(*(a.values for a in axes))]
    if len(points) > MAX_POINTS:
        raise ValueError(f"the sweep's grid has {len(points)} points, more than {MAX_POINTS}")
    folders = [point_name(p) for p in points]
    if len(set(folders)) != len(folders):
        raise ValueError("two of the sweep's values share a folder name (after replacing characters outside "
                         "[A-Za-z0-9._-]); write them differently")
    return points


def sweep(*, axes: list[Axis], controllers: list[str], out: str | Path, district: str = "vermont25",
          budget: str = "quick", seeds: int = 1, reference: str | None = None, train_days: int | None = None,
          backend: str = "fast", options: dict | None = None, figures: bool = True,
          overlays: list | None = None, **leaderboard_kwargs) -> pd.DataFrame:
    """Run the leaderboard of `controllers` at every grid point of `axes` (finished runs reused),
    then write the sweep's table and figures under `out`; returns the table."""
    if not axes:
        raise ValueError("a sweep needs at least one --axis NAME=V1,V2,...")
    if not controllers:
        raise ValueError("a sweep needs --controllers NAME,...")
    points = grid(axes)
    out = Path(out)
    overlays = [Path(o) for o in overlays or []]
    for o in overlays:
        if not ((o / "sweep.csv").is_file() or (o / "results.csv").is_file()):
            raise FileNotFoundError(f"--overlay {cut(str(o))}: no sweep.csv or results.csv there (a sweep's or a "
                                    "leaderboard's folder)")
    base = {"district": district, "budget": budget, "reference": reference, "train_days": train_days,
            "backend": backend}
    plans = []
    for point in points:  # every point's arguments checked before any simulation
        run = dict(base)
        opts = dict(options or {})
        for key, value in point.items():
            if key in RUN_AXES:
                run[key] = value
            else:
                opts = _merge(opts, _nested(key, value))
        _check_point(point, run, opts, controllers, seeds)
        plans.append((point, run, opts))
    check_sweep_dir(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / MARKER).touch()
    tables, failed = [], []
    for i, (point, run, opts) in enumerate(plans):
        folder = out / "points" / point_name(point)
        log.info("sweep point %d of %d: %s", i + 1, len(plans), point_name(point))
        try:
            table = leaderboard(controllers=controllers, seeds=seeds, out=folder, figures=False, options=opts,
                                **run, **leaderboard_kwargs)
        except Exception as err:  # noqa: BLE001 - the other points still run; the error is raised at the end
            failed.append((point_name(point), err))
            log.error("sweep point %s failed: %s", point_name(point), cut(str(err)))
            continue
        tables.append(table.assign(**{f"axis_{k}": json.dumps(v) if not isinstance(v, str) else v
                                      for k, v in point.items()}, point=point_name(point), **_size(run["district"])))
    if not tables:
        raise failed[0][1]
    table = pd.concat(tables, ignore_index=True)
    lead = [f"axis_{a.name}" for a in axes] + ["point", "n_buildings", "dataset"]
    table = table[lead + [c for c in table.columns if c not in lead]]
    table.to_csv(out / "sweep.csv", index=False)
    (out / "sweep.json").write_text(table.to_json(orient="records", indent=1))
    (out / "sweep.md").write_text(to_markdown(table, axes, budget=budget, seeds=seeds))
    if figures:
        draw(table, axes, out / "figures")
        draw_frontier(table, axes, out / "figures", overlays)
    if failed:
        from .executors import RunFailed

        raise RunFailed(f"{len(failed)} sweep point(s) failed ({'; '.join(f'{n}: {cut(str(e))}' for n, e in failed[:3])}); "
                        f"the table holds the other {len(tables)}; rerun the same command to retry them")
    return table


def _size(district) -> dict:
    """The point's district size and dataset: every sweep's table carries them (metrics against N)."""
    from coordbench.envs.district import load_district

    cfg = load_district(district)
    return {"n_buildings": cfg.n_buildings, "dataset": cfg.dataset}


MARKER = ".coordbench-sweep"  # in every OUT a sweep wrote: its files are the sweep's to rewrite


# What a sweep writes at the top of OUT; a folder of only these is a sweep's without its (hidden, so
# uncommitted) marker: a committed study in a fresh clone.
_OWN = ("points", "figures", "sweep.md", "sweep.csv", "sweep.json", "NOTES.md")


def check_sweep_dir(out: Path) -> None:
    """OUT must be new, empty, or a folder a sweep wrote (its marker file says so, or it holds
    only what a sweep writes)."""
    from .results import RunFolderError

    if out.exists() and not out.is_dir():
        raise RunFolderError(f"{out} exists and is not a folder; choose another --out")
    if out.is_dir() and not (out / MARKER).is_file() and any(p.name not in _OWN for p in out.iterdir()):
        raise RunFolderError(f"{out} holds files a sweep did not write; refusing to write into it: choose another "
                             "--out (new or empty)")


def _check_point(point, run, opts, controllers, seeds) -> None:
    from coordbench.envs.district import load_district
    from coordbench.envs.reference import reference_spec

    from . import registry
    from .budgets import get_budget
    from .runner import RunConfig

    where = f"sweep point {point_name(point)}"
    try:
        load_district(run["district"])
        get_budget(run["budget"])
        if run["backend"] not in ("fast", "stacked", "citylearn"):
            raise ValueError(f"unknown backend {shown(run['backend'])} (known: fast, stacked, citylearn)")
        if run["reference"] is not None:
            reference_spec(run["reference"], "reference")
        RunConfig(controller="rbc", train_days=run["train_days"])
        for name in controllers:
            registry.get(name).make_config(opts)
    except (ValueError, KeyError) as err:
        raise ValueError(f"{where}: {err.args[0] if err.args else err}") from None


def _cell(table: pd.DataFrame, row, stem: str) -> str:
    mean, std = row.get(f"{stem}_mean"), row.get(f"{stem}_std")
    if mean is None or pd.isna(mean):
        return "n/a"
    return f"{mean:.2f}" + (f" ± {std:.2f}" if std is not None and not pd.isna(std) and row["seeds"] > 1 else "")


def to_markdown(table: pd.DataFrame, axes: list[Axis], *, budget: str, seeds: int) -> str:
    """The sweep's table: one row per point and controller, test metrics (mean ± std over seeds)."""
    axis_cols = [f"axis_{a.name}" for a in axes]
    head = [a.name for a in axes] + ["controller", "seeds"] + [label for _, label in FIGURE_METRICS]
    lines = [f"# coordbench sweep over {', '.join(a.name for a in axes)}", "",
             f"Test period, budget {budget}, seeds 0..{seeds - 1}; each point's runs are under points/<point>/.", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, row in table.iterrows():
        cells = [str(row[c]) for c in axis_cols] + [row["controller"], str(row["seeds"])] + \
            [_cell(table, row, stem) for stem, _ in FIGURE_METRICS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def draw(table: pd.DataFrame, axes: list[Axis], folder: Path) -> list[Path]:
    """One PNG per test metric: the metric against the first axis, a line per controller (and per
    value of the other axes), seed std as error bars; a first axis `district` is drawn against the
    district's houses N (log scale), a line per controller and dataset."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    first = axes[0]
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in first.values)
    xs = {json.dumps(v) if not isinstance(v, str) else v: (float(v) if numeric else i) for i, v in enumerate(first.values)}
    others = [f"axis_{a.name}" for a in axes[1:]]
    by_size = first.name == "district" and "n_buildings" in table
    if by_size:  # metrics against N: the same N in two datasets are two lines' points, not one
        xs = dict(zip(table[f"axis_{first.name}"], table["n_buildings"].astype(float)))
        others = others + ["dataset"]
    written = []
    for stem, label in FIGURE_METRICS:
        if f"{stem}_mean" not in table:
            continue
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        colours, dashes = {}, ("-", "--", ":", "-.")
        for key, rows in table.groupby(["controller"] + others, sort=False):
            key = key if isinstance(key, tuple) else (key,)
            rows = rows.assign(_x=rows[f"axis_{first.name}"].map(xs)).sort_values("_x")
            std = rows[f"{stem}_std"].fillna(0.0) if f"{stem}_std" in rows else None
            name = key[0] + "".join(f", {a.name}={v}" for a, v in zip(axes[1:], key[1:]))
            style = {}
            if by_size:  # a colour per controller, a line style per dataset
                name += f" ({key[-1].split('_')[0]})"
                style = dict(color=colours.setdefault(key[0], f"C{len(colours) % 10}"),
                             ls=dashes[sorted(set(table["dataset"])).index(key[-1]) % len(dashes)])
            ax.errorbar(rows["_x"], rows[f"{stem}_mean"], yerr=std, marker="o", capsize=3, label=name, **style)
        if by_size:
            ax.set_xscale("log")
            sizes = sorted(set(xs.values()))
            ax.set_xticks(sizes, [f"{n:g}" for n in sizes])
            ax.minorticks_off()
        elif not numeric:
            ax.set_xticks(list(xs.values()), [str(v) for v in first.values], rotation=20)
        xlabel = "houses in the district (N)" if by_size else first.name
        ax.set_xlabel(xlabel)
        ax.set_ylabel(f"test {label}")
        ax.set_title(f"Test {label} against {'N' if by_size else first.name}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        path = folder / f"sweep_{stem.removeprefix('test_')}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def _curves(table: pd.DataFrame, axis: str, others: list[str]):
    """(label, rows sorted along `axis`) per controller and value of the other axes."""
    for key, rows in table.groupby(["controller"] + others, sort=False):
        key = key if isinstance(key, tuple) else (key,)
        order = pd.to_numeric(rows[axis], errors="coerce")
        rows = rows.assign(_x=order if order.notna().all() else range(len(rows))).sort_values("_x")
        yield key[0] + "".join(f", {o.removeprefix('axis_')}={v}" for o, v in zip(others, key[1:])), rows


def draw_frontier(table: pd.DataFrame, axes: list[Axis], folder: Path, overlays: list[Path]) -> Path:
    """The tracking-comfort plane: test CVRMSE and NMBE [%] against test discomfort [K.h per house],
    a curve per controller through the first axis's values (each point labelled with its value);
    each overlay a leaderboard's rows (points) or a sweep's curves (dashed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    first, others = f"axis_{axes[0].name}", [f"axis_{a.name}" for a in axes[1:]]
    fig, panels = plt.subplots(1, 2, figsize=(11, 4.6))
    for ax, metric, label in ((panels[0], "test_cvrmse_mean", "test CVRMSE, %"), (panels[1], "test_nmbe_mean", "test NMBE, %")):
        for name, rows in _curves(table, first, others):
            line, = ax.plot(rows["test_discomfort_mean"], rows[metric], marker="o", label=f"{name} ({axes[0].name})")
            for _, r in rows.iterrows():
                ax.annotate(str(r[first]), (r["test_discomfort_mean"], r[metric]), fontsize=6,
                            xytext=(3, 3), textcoords="offset points", color=line.get_color())
        for o in overlays:
            if (o / "sweep.csv").is_file():
                other = pd.read_csv(o / "sweep.csv")
                axis = next(c for c in other.columns if c.startswith("axis_"))
                rest = [c for c in other.columns if c.startswith("axis_") and c != axis]
                for name, rows in _curves(other, axis, rest):
                    line, = ax.plot(rows["test_discomfort_mean"], rows[metric], marker="s", ls="--",
                                    label=f"{name} ({axis.removeprefix('axis_')}, {o.name})")
                    for _, r in rows.iterrows():
                        ax.annotate(str(r[axis]), (r["test_discomfort_mean"], r[metric]), fontsize=6,
                                    xytext=(3, 3), textcoords="offset points", color=line.get_color())
            else:
                rows = pd.read_csv(o / "results.csv")
                ax.scatter(rows["test_discomfort_mean"], rows[metric], marker="x", color="k", s=20,
                           label=f"leaderboard {o.name}")
                for _, r in rows.iterrows():
                    ax.annotate(r["controller"], (r["test_discomfort_mean"], r[metric]), fontsize=6,
                                xytext=(3, -8), textcoords="offset points")
        ax.set_xlabel("test discomfort, K.h per house")
        ax.set_ylabel(label)
        ax.set_xscale("symlog", linthresh=1.0)
        ax.grid(alpha=0.3)
    panels[0].legend(fontsize=6)
    fig.suptitle("Tracking against comfort: each controller's test point, each swept controller's curve", fontsize=9)
    fig.tight_layout()
    path = folder / "sweep_frontier.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
