"""The shape of every reference signal (envs/reference.py) on a district's period: one figure of
r_k against the baseline load over the first days, and a table of what each asks of the district.

    python benchmarks/reference_shapes.py --district vermont25 --period test --out docs/figures/references.png

Columns: the reference's mean, min and max (kWh per hour), the share of hours where it differs
from the baseline by more than 1 %, and the mean |r_k - y_k^base| (kWh): how much demand
response it asks for, before any controller acts.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from coordbench.envs.district import load_district  # noqa: E402
from coordbench.envs.reference import REFERENCES, describe, make_reference  # noqa: E402
from coordbench.envs.uncontrolled import run_baseline  # noqa: E402

SMALLEST = "--district vermont3 --period train --days 2 --out {tmp}/references.png"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--district", default="vermont25")
    p.add_argument("--period", default="test")
    p.add_argument("--days", type=int, default=7, help="days drawn from the period's start")
    p.add_argument("--data-dir", default=None)
    p.add_argument("--out", default="docs/figures/references.png")
    args = p.parse_args()
    district = load_district(args.district)
    baseline = run_baseline(district, args.period, args.data_dir)
    y = baseline.district_load_kwh
    shown = min(y.size, args.days * district.steps_per_day)
    hours = np.arange(shown) * district.seconds_per_step / 3600
    fig, axes = plt.subplots(len(REFERENCES), 1, figsize=(9, 1.9 * len(REFERENCES)), sharex=True)
    print(f"# Reference signals on {district.name}, {args.period} period ({y.size} steps), default parameters\n")
    print("| reference | mean kWh | min kWh | max kWh | hours off the baseline % | mean abs(r - y_base) kWh |")
    print("|---|---|---|---|---|---|")
    for ax, name in zip(axes, REFERENCES):
        ref = make_reference(name, district)
        r = ref.values(baseline)
        off = np.abs(r - y) > 0.01 * np.abs(y)
        print(f"| {name} | {r.mean():.2f} | {r.min():.2f} | {r.max():.2f} | {100 * off.mean():.1f} | "
              f"{np.abs(r - y).mean():.2f} |")
        ax.plot(hours, y[:shown], color="0.6", lw=1, label="baseline $y^{base}_k$")
        ax.plot(hours, r[:shown], color="C3", lw=1.4, label="reference $r_k$")
        params = {k: v for k, v in describe(ref).items() if k not in ("name", "steps_per_day")}
        ax.set_title(f"{name}  {params}" if params else name, fontsize=8, loc="left")
        ax.set_ylabel("kWh/h", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0].legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel(f"hours from the start of {district.name}'s {args.period} period")
    fig.suptitle(f"Reference signals against the baseline district load ({district.name}, {args.period}, "
                 f"first {shown * district.seconds_per_step // 86400} days)", fontsize=9)
    fig.tight_layout()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    print(f"\nwrote {out}")


if __name__ == "__main__":
    main()
