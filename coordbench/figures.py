"""The SPEC's figures, as PNG files, from the run folders on disk (test period). Series are seed
means; what does not commute with that mean (sigma(k), battery throughput) is taken per seed first.

Each figure names its district, period, controllers and seed count in its own title and axes,
so it reads without the table. Loads are kWh per hour-long step.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, never a display
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from coordbench.envs.district import load_district  # noqa: E402

from .metrics import YARDSTICK, equity, spatial_sigma_kwh  # noqa: E402
from .results import district_name, finished_runs  # noqa: E402

PERIOD = "test"
DAYS_SHOWN = 3
FIGURES = {
    "district_load": "District net load against the reference over the first three test days",
    "exceedance_per_building": "Per-building comfort exceedance (share of test hours outside the band)",
    "tracking_vs_comfort": "Per-building tracking error against discomfort",
    "mean_load_vs_rbc": "Per-building mean net load against the RBC's",
    "hp_vs_battery": "Heat-pump energy and battery throughput per building",
    "sv_distribution": "Distribution of the spatial variability sigma(k)",
    "sv_hourly_heatmap": "Spatial variability by hour of day",
    "load_change_heatmaps": "Per-building load change against the RBC, by hour of day",
    "learning_curves": "Learning curves: training return and the frozen policy's January comfort, over seeds",
    "lorenz": "Who bears the discomfort: Lorenz curves of per-house test K.h",
}


@dataclass(frozen=True)
class ControllerTrace:
    """One controller's test period, mean over its seeds; per-step arrays are (K, N)."""

    name: str
    seeds: int
    net: np.ndarray
    temp: np.ndarray
    hvac: np.ndarray
    battery: np.ndarray
    reference: np.ndarray  # (K,)
    per_building: dict  # metric -> (N,) mean over seeds
    net_seeds: np.ndarray  # (S, K, N): for statistics that do not commute with the seed mean
    battery_throughput: np.ndarray  # (N,) sum_k |battery_kwh|, mean over seeds


def _pivot(frame, column: str) -> np.ndarray:
    return frame.pivot(index="step", columns="building", values=column).to_numpy(float)


def load_traces(out: str | Path, district: str, controllers: list[str], **select) -> list[ControllerTrace]:
    """Each controller's test period from its run folders (`select`: budget, seeds, as `finished_runs`)."""
    traces = []
    for name in controllers:
        runs = finished_runs(out, district, name, **select)
        if not runs:
            continue
        frames = [r.traces[r.traces.period == PERIOD] for r in runs]
        seeds = {c: np.stack([_pivot(f, c) for f in frames])
                 for c in ("net_load_kwh", "indoor_temp_c", "hvac_kwh", "battery_kwh")}
        stack = {c: v.mean(axis=0) for c, v in seeds.items()}
        per_building = {k: np.mean([r.metrics[PERIOD]["per_building"][k] for r in runs], axis=0)
                        for k in ("cvrmse", "exceedance_pct", "discomfort_kh", "mean_load_kwh")}
        traces.append(ControllerTrace(name=name, seeds=len(runs), net=stack["net_load_kwh"],
                                      temp=stack["indoor_temp_c"], hvac=stack["hvac_kwh"],
                                      battery=stack["battery_kwh"], reference=_pivot(frames[0], "reference_kwh")[:, 0],
                                      per_building=per_building, net_seeds=seeds["net_load_kwh"],
                                      battery_throughput=np.abs(seeds["battery_kwh"]).sum(axis=1).mean(axis=0)))
    return traces


def _colors(names):
    cmap = plt.get_cmap("tab10")
    return {n: cmap(i % 10) for i, n in enumerate(names)}


def _seeds_label(traces) -> str:
    counts = sorted({t.seeds for t in traces})
    return f"mean over {counts[0]} seed{'s' if counts[0] > 1 else ''}" if len(counts) == 1 else \
        f"mean over {counts[0]}-{counts[-1]} seeds"


def _run_label(name: str, seeds: int) -> str:
    return f"{name} ({seeds} seed{'s' if seeds > 1 else ''})"


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


@dataclass(frozen=True)
class _Plot:
    """What every figure of one leaderboard shares: the runs, their colours, the title tag."""

    folder: Path
    traces: list
    colors: dict
    tag: str
    band: tuple[float, float]
    per_day: int
    start: str
    rbc_load: np.ndarray | None  # (K, N) the spatial-variability yardstick

    @property
    def n(self) -> int:
        return self.traces[0].net.shape[1]

    @property
    def others(self) -> list:
        """The runs compared with the yardstick (the RBC itself, sigma = 0, is left out)."""
        return [t for t in self.traces if t.name != YARDSTICK] if self.rbc_load is not None else []


def untraced_runs(out: str | Path, district: str, controllers: list[str], **select) -> list:
    """The finished runs (`select` as `finished_runs`) whose traces.csv is not here."""
    return [r for name in controllers for r in finished_runs(out, district, name, **select) if not r.has_traces]


def make_figures(out: str | Path, district: str, controllers: list[str], data_dir=None, **select) -> dict[str, Path]:
    """Write every figure under OUT/figures/; returns {figure key: path} of those written.
    `select` (budget, seeds) as `finished_runs`. The figures of per-step series are drawn only
    when every selected run holds its traces: a figure of some seeds under a table of others would
    not be the table's, so without them the files of an earlier build stay as they are (each
    title says its seeds). The learning curves need only the training records."""
    if not any(finished_runs(out, district, name, **select) for name in controllers):
        raise FileNotFoundError(f"no complete {district} run folders under {out}/runs to plot")
    folder = Path(out) / "figures"
    folder.mkdir(parents=True, exist_ok=True)
    paths = {}
    if not untraced_runs(out, district, controllers, **select):
        traces = load_traces(out, district, controllers, **select)
        d = load_district(district)
        by_name = {t.name: t for t in traces}
        if YARDSTICK in by_name:
            rbc_load = by_name[YARDSTICK].net
        else:  # the yardstick's loads (cached), when the RBC is not among the runs
            from .runner import rbc_loads

            rbc_load = rbc_loads(district, PERIOD, data_dir)
        start = d.periods[PERIOD].start
        p = _Plot(folder=folder, traces=traces, colors=_colors([t.name for t in traces]),
                  tag=f"{d.name}, test period from {start} (MM-DD), {_seeds_label(traces)}", band=d.comfort_band_c,
                  per_day=d.steps_per_day, start=start, rbc_load=rbc_load)
        for figure in (_district_load, _exceedance_per_building, _tracking_vs_comfort, _mean_load_vs_rbc,
                       _hp_vs_battery, _sv_distribution, _sv_hourly_heatmap, _load_change_heatmaps):
            paths[figure.__name__[1:]] = figure(p)
    curves = learning_curves(out, district, controllers, folder, **select)
    if curves is not None:
        paths["learning_curves"] = curves
    curves = lorenz_curves(out, district, controllers, folder, **select)
    if curves is not None:
        paths["lorenz"] = curves
    return paths


def lorenz_points(kh_per_house) -> tuple[np.ndarray, np.ndarray]:
    """The Lorenz curve of per-house K.h (N,): the share of houses (0 to 1, least discomfort
    first) against the share of all K.h they bear; the diagonal when no house has any."""
    x = np.sort(np.asarray(kh_per_house, dtype=float))
    houses = np.arange(len(x) + 1) / len(x)
    total = x.sum()
    return houses, (np.concatenate([[0.0], np.cumsum(x)]) / total if total > 0 else houses)


def lorenz_curves(out: str | Path, district: str, controllers: list[str], folder: Path, **select) -> Path | None:
    """Lorenz curves of each controller's per-house test K.h (each house's mean over the seeds;
    from metrics.json, so every run counts, traced or not), the Gini coefficient of each in the
    legend; None when no run has per-house K.h."""
    data = {}
    for name in controllers:
        kh = [r.metrics["test"].get("per_building", {}).get("discomfort_kh") for r in
              finished_runs(out, district, name, **select)]
        if kh and all(kh):
            data[name] = (np.mean(np.asarray(kh, dtype=float), axis=0), len(kh))
    if not data:
        return None
    colors = _colors(list(data))
    fig, ax = plt.subplots(figsize=(7, 6))
    ax.plot([0, 1], [0, 1], color="0.6", lw=1, ls="--", label="every house alike")
    for name, (kh, seeds) in data.items():
        ax.plot(*lorenz_points(kh), color=colors[name],
                label=f"{_run_label(name, seeds)}: Gini {equity(kh)['gini_kh']:.2f} (of the seed mean)")
    ax.set(xlabel="share of houses (least discomfort first)", ylabel="share of the district's test K.h",
           title=f"Who bears the discomfort (test period)\n{district_name(district)}", xlim=(0, 1), ylim=(0, 1))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, folder / "lorenz.png")


def _district_load(p: _Plot) -> Path:
    """District net load against the reference, first DAYS_SHOWN test days."""
    traces, per_day = p.traces, p.per_day
    shown = min(DAYS_SHOWN * per_day, traces[0].net.shape[0])
    fig, ax = plt.subplots(figsize=(11, 4.5))
    hours = np.arange(shown) * 24 / per_day
    for t in traces:
        ax.plot(hours, t.net[:shown].sum(axis=1), color=p.colors[t.name], lw=1.4, label=t.name)
    ax.plot(hours, traces[0].reference[:shown], color="k", ls="--", lw=2, label="reference r_k")
    ax.set(xlabel=f"hour since {p.start} 00:00", ylabel="district net load [kWh/h]",
           title=f"District net load vs reference, first {shown // per_day} test days\n{p.tag}")
    ax.set_xticks(np.arange(0, hours[-1] + 1, 6))
    ax.grid(alpha=0.3)
    ax.legend(ncol=4, fontsize=8)
    return _save(fig, p.folder / "district_load.png")


def _exceedance_per_building(p: _Plot) -> Path:
    traces = p.traces
    fig, ax = plt.subplots(figsize=(1.1 * len(traces) + 3, 4.5))
    data = [t.per_building["exceedance_pct"] for t in traces]
    ax.boxplot(data, showfliers=False)
    ax.set_xticks(range(1, len(traces) + 1), [t.name for t in traces])
    rng = np.random.default_rng(0)
    for i, (t, values) in enumerate(zip(traces, data), start=1):
        ax.scatter(i + rng.uniform(-0.15, 0.15, len(values)), values, s=12, color=p.colors[t.name], zorder=3)
    ax.set(ylabel=f"hours outside {p.band[0]:g}-{p.band[1]:g} degC [% of test hours]", ylim=(-2, 102),
           title=f"Comfort exceedance per building (one dot per house, N={p.n})\n{p.tag}")
    ax.grid(axis="y", alpha=0.3)
    return _save(fig, p.folder / "exceedance_per_building.png")


def _tracking_vs_comfort(p: _Plot) -> Path:
    fig, ax = plt.subplots(figsize=(8, 5.5))
    for t in p.traces:
        ax.scatter(t.per_building["cvrmse"], t.per_building["discomfort_kh"], s=18, color=p.colors[t.name],
                   label=t.name)
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set(xlabel="per-building CVRMSE against its share of r_k [%]",
           ylabel="per-building discomfort [K.h] (symlog)",
           title=f"Tracking vs comfort, one dot per house and controller\n{p.tag}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, p.folder / "tracking_vs_comfort.png")


def _mean_load_vs_rbc(p: _Plot) -> Path:
    fig, ax = plt.subplots(figsize=(7, 6))
    if p.rbc_load is not None:
        rbc_mean = p.rbc_load.mean(axis=0)
        for t in p.traces:
            ax.scatter(rbc_mean, t.per_building["mean_load_kwh"], s=18, color=p.colors[t.name], label=t.name)
        lo = min(rbc_mean.min(), min(t.per_building["mean_load_kwh"].min() for t in p.traces))
        hi = max(rbc_mean.max(), max(t.per_building["mean_load_kwh"].max() for t in p.traces))
        ax.plot([lo, hi], [lo, hi], color="k", lw=1, ls=":", label="equal to RBC")
    ax.set(xlabel="RBC mean net load [kWh/h]", ylabel="controller mean net load [kWh/h]",
           title=f"Mean net load per house vs the RBC\n{p.tag}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, p.folder / "mean_load_vs_rbc.png")


def _hp_vs_battery(p: _Plot) -> Path:
    buildings = np.arange(p.n)
    fig, axes = plt.subplots(2, 1, figsize=(11, 7), sharex=True)
    width = 0.8 / len(p.traces)
    for j, t in enumerate(p.traces):
        x = buildings - 0.4 + (j + 0.5) * width
        axes[0].bar(x, t.hvac.sum(axis=0), width, color=p.colors[t.name], label=t.name)
        axes[1].bar(x, t.battery_throughput, width, color=p.colors[t.name])
    axes[0].set(ylabel="heat-pump electricity [kWh]", title=f"Heat-pump vs battery use per house\n{p.tag}")
    axes[1].set(ylabel="battery throughput sum|E| [kWh]", xlabel="building")
    axes[1].set_xticks(buildings, [f"B{i}" for i in buildings], fontsize=7)
    axes[0].legend(ncol=4, fontsize=8)
    for ax in axes:
        ax.grid(axis="y", alpha=0.3)
    return _save(fig, p.folder / "hp_vs_battery.png")


def _sigmas(p: _Plot) -> dict[str, np.ndarray]:
    """sigma(k) of each seed's own loads, (S, K), per compared run: the std over houses does not
    commute with the seed mean."""
    return {t.name: np.stack([spatial_sigma_kwh(net, p.rbc_load) for net in t.net_seeds]) for t in p.others}


def _sv_distribution(p: _Plot) -> Path:
    fig, ax = plt.subplots(figsize=(8, 5))
    for name, s in _sigmas(p).items():
        x = np.sort(s.ravel())  # hours of every seed pooled
        ax.step(x, np.arange(1, len(x) + 1) / len(x), where="post", color=p.colors[name], label=name)
    ax.set(xlabel="sigma(k): std over houses of load change vs RBC [kWh]", ylabel="share of test hours <= sigma",
           title=f"Spatial variability, empirical CDF (median = SV_med for one seed; seeds pooled)\n{p.tag}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, p.folder / "sv_distribution.png")


def _sv_hourly_heatmap(p: _Plot) -> Path:
    sigmas, per_day = _sigmas(p), p.per_day
    fig, ax = plt.subplots(figsize=(11, 0.45 * max(len(sigmas), 1) + 2))
    if sigmas:
        grid = np.array([s[:, : s.shape[1] // per_day * per_day].reshape(-1, per_day).mean(axis=0)
                         for s in sigmas.values()])
        im = ax.imshow(grid, aspect="auto", cmap="viridis")
        fig.colorbar(im, ax=ax, label="mean sigma(k) [kWh]")
        ax.set_yticks(range(len(sigmas)), list(sigmas))
    ax.set(xlabel="hour of day", title=f"Spatial variability by hour of day\n{p.tag}")
    ax.set_xticks(range(0, per_day, max(1, per_day // 12)))
    return _save(fig, p.folder / "sv_hourly_heatmap.png")


def _load_change_heatmaps(p: _Plot) -> Path:
    """Per-building load-change heatmaps, one panel per controller, one shared diverging scale."""
    others, n, per_day = p.others, p.n, p.per_day
    cols = min(3, max(len(others), 1))
    rows = max(1, -(-len(others) // cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols + 1.2, 0.16 * n * rows + 2.2), squeeze=False,
                             layout="constrained")
    changes = {t.name: (t.net - p.rbc_load)[: t.net.shape[0] // per_day * per_day].reshape(-1, per_day, n).mean(axis=0).T
               for t in others}
    vmax = max((np.abs(c).max() for c in changes.values()), default=1.0) or 1.0
    im = None
    for ax, (name, c) in zip(axes.ravel(), changes.items()):
        im = ax.imshow(c, aspect="auto", cmap="RdBu_r", vmin=-vmax, vmax=vmax)
        ax.set(title=name, xlabel="hour of day", ylabel="building")
        ticks = range(0, n, max(1, n // 8))
        ax.set_yticks(ticks, [f"B{i}" for i in ticks])
    for ax in axes.ravel()[len(changes):]:
        ax.axis("off")
    if im is not None:
        fig.colorbar(im, ax=axes.ravel().tolist(), label="mean load change vs RBC [kWh/h]")
    fig.suptitle(f"Per-house load change against the RBC (red: more load), by hour of day\n{p.tag}")
    fig.savefig(p.folder / "load_change_heatmaps.png", dpi=110)
    plt.close(fig)
    return p.folder / "load_change_heatmaps.png"


def learning_data(out: str | Path, district: str, controllers: list[str], **select) -> dict[str, dict]:
    """Per learner with training records under `out`: its learning curves over seeds, as
    {"seeds", "episodes", "return": (mean, min, max), "evals": (episodes, mean exceedance %),
    "entropy": (mean, seeds that logged it) or None}. `evals` is the frozen policy's training-period
    exceedance at each evaluation (`jan_exceedance_pct`), ending with the run's own frozen
    train-period score; `entropy` (nats per agent, the policy's -mean log pi on its update batches,
    logged by I-SAC and the hybrid) is the mean over the seeds that logged it."""
    import pandas as pd

    data = {}
    for name in controllers:
        runs = [r for r in finished_runs(out, district, name, **select)
                if (r.path / "training" / "training.csv").is_file()]
        if not runs:
            continue
        frames = [pd.read_csv(r.path / "training" / "training.csv") for r in runs]
        n = min(len(f) for f in frames)
        ret = np.stack([f["return"].to_numpy(float)[:n] for f in frames])
        x, y = [], []
        if all("jan_exceedance_pct" in f for f in frames):
            evals = [f.dropna(subset=["jan_exceedance_pct"]) for f in frames]
            m = min(len(e) for e in evals)
            x += list(evals[0]["episode"].to_numpy()[:m] + 1)
            y += list(np.mean([e["jan_exceedance_pct"].to_numpy(float)[:m] for e in evals], axis=0)) if m else []
        if not x or x[-1] != n:  # the run's own frozen train-period episode, after training
            x.append(n)
            y.append(np.mean([r.metrics["train"]["exceedance_pct"] for r in runs]))
        entropy = None
        logged = [f["entropy"].to_numpy(float)[:n] for f in frames if "entropy" in f]
        if logged:  # the first episode(s) are the random warm-up: no update, no entropy (NaN)
            entropy = (np.mean(logged, axis=0), len(logged))
        data[name] = {"seeds": len(frames), "episodes": np.arange(1, n + 1),
                      "return": (ret.mean(axis=0), ret.min(axis=0), ret.max(axis=0)),
                      "evals": (np.asarray(x), np.asarray(y)), "entropy": entropy}
    return data


def learning_curves(out: str | Path, district: str, controllers: list[str], folder: Path, **select) -> Path | None:
    """The learning-curve figure of `learning_data`: episode return (mean and min-max over seeds),
    the frozen policy's training-period exceedance, and, when a learner logs it, the policy's
    entropy; None if no learner ran."""
    data = learning_data(out, district, controllers, **select)
    if not data:
        return None
    colors = _colors(list(data))
    with_entropy = any(d["entropy"] is not None for d in data.values())
    fig, axes = plt.subplots(1, 3 if with_entropy else 2, figsize=(18 if with_entropy else 12, 4.5))
    for name, d in data.items():
        label = _run_label(name, d["seeds"])
        mean, lo, hi = d["return"]
        axes[0].plot(d["episodes"], mean, color=colors[name], label=label)
        axes[0].fill_between(d["episodes"], lo, hi, color=colors[name], alpha=0.2)
        axes[1].plot(*d["evals"], "o-", color=colors[name], label=label)
        if d["entropy"] is not None:
            entropy, logged = d["entropy"]
            axes[2].plot(d["episodes"], entropy, color=colors[name], label=_run_label(name, logged))
    axes[0].set(xlabel="training episode (January)", ylabel="episode return (shared reward)",
                title=f"Training return, mean and range over seeds\n{district_name(district)}")
    axes[1].set(xlabel="training episode (January)", ylabel="exceedance of the frozen policy [% of hours]",
                title=f"Frozen policy on the training period (seed mean)\n{district_name(district)}", ylim=(-2, 102))
    if with_entropy:
        axes[2].set(xlabel="training episode (January)", ylabel="policy entropy [nats per agent]",
                    title=f"Policy entropy on the update batches (seed mean)\n{district_name(district)}")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return _save(fig, folder / "learning_curves.png")
