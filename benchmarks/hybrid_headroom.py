"""What the hybrid's heat pumps would have to learn: the battery MPC (the hybrid's central agent)
beside every house held at one constant setpoint, against the centralized MPC, on the study's
metrics and on the protocol's reward (envs/reward.py: the return the learners maximise).

    python benchmarks/hybrid_headroom.py [--district vermont25] [--xs 0 0.125 0.25 0.375 0.5] [--out DIR]

x is the learners' default hvac action (envs/hvac.py, `setpoint`): every house's setpoint at
20 + 4 x degC, held by its setpoint loop. Two rows hold the batteries idle, as `midpoint` does: the
yardsticks of I-SAC and MAPPO, which drive their own batteries. Each row is a run folder under
--out (default: a temporary folder, removed at the end), reused there when it records the row's
config; the table is printed and, with --out, written to OUT/headroom.md. The return is summed over the period's hours from the
run's traces (6 significant digits), with the protocol's weights (w_track 1/12, shared comfort).
Issue 13's hybrid target, on the test month: exceedance <= 20 % with |NMBE| and CVRMSE at or below
the MPC's; the last column says which rows meet it. A row that meets the MPC's tracking with a
constant setpoint would say the hybrid's learners need no hourly shaping; a row with a better
return than the MPC's says the protocol's reward prefers that trade to the MPC's.
"""

from __future__ import annotations

import argparse
import contextlib
import tempfile
from dataclasses import asdict
from pathlib import Path

import numpy as np

# The smallest run of this script, for tests/test_scripts.py (every script runs in CI at its smallest size).
SMALLEST = "--district vermont3 --xs 0.25 --out {tmp}/headroom"

PERIODS = ("train", "test")


def _rows(xs: list[float]) -> list[tuple[str, str, dict]]:
    rows = [("mpc (all heat pumps and batteries)", "mpc", {}),
            ("battery_mpc (RBC thermostat)", "battery_mpc", {}),
            ("midpoint (22 degC, batteries idle)", "midpoint", {}),
            ("midpoint at 21 degC (x = 0.25, batteries idle)", "midpoint", {"x": 0.25})]
    for x in xs:
        rows.append((f"battery MPC + setpoint {20 + 4 * x:.1f} degC (x = {x:g})", "grouped",
                     {"building": "midpoint", "building_options": {"x": float(x)}}))
    return rows


def _returns(traces, period: str, band: tuple[float, float]) -> tuple[float, float]:
    """(tracking, comfort) parts of the protocol's return over `period`."""
    from coordbench.envs.reward import RewardConfig, reward_terms

    t = traces[traces.period == period]
    load = t.pivot(index="step", columns="building", values="net_load_kwh").to_numpy()
    temp = t.pivot(index="step", columns="building", values="indoor_temp_c").to_numpy()
    ref = t.groupby("step").reference_kwh.first().to_numpy()
    track, comfort = reward_terms(load.sum(axis=1), ref, temp, band, RewardConfig())
    return float(np.sum(track)), float(np.sum(comfort[:, 0]))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--district", default="vermont25")
    p.add_argument("--xs", type=float, nargs="+", default=[0.0, 0.125, 0.25, 0.375, 0.5])
    p.add_argument("--out", default=None, help="folder for the run folders (default: a temporary one, removed at the end)")
    p.add_argument("--data-dir", default=None)
    args = p.parse_args()
    from coordbench.envs import load_district

    band = load_district(args.district).comfort_band_c
    if tuple(band) != (20.0, 24.0):
        raise SystemExit(f"the setpoint labels assume the 20-24 degC band; {args.district} has {band}")
    with contextlib.ExitStack() as stack:  # without --out, the run folders go in a temporary folder, removed at the end
        out = Path(args.out or stack.enter_context(tempfile.TemporaryDirectory(prefix="hybrid_headroom_")))
        print(f"run folders under {out}" + ("" if args.out else " (temporary)") + "\n")
        lines = _table(args, band, out)
    print("\n".join(lines))
    if args.out:
        (out / "headroom.md").write_text("\n".join(lines) + "\n")  # beside the run folders it was computed from


def _table(args, band, out: Path) -> list[str]:
    """The table's lines, from the rows' run folders under `out` (run where missing)."""
    from coordbench.results import RunFolderError, check_run_dir, is_complete, read_run
    from coordbench.runner import RunConfig, run

    lines = ["| row | period | NMBE [%] | CVRMSE [%] | exceedance [%] | K.h per house | return | tracking | comfort |"
             " meets the hybrid target |", "|---|---|---|---|---|---|---|---|---|---|"]
    table = []
    for i, (label, controller, options) in enumerate(_rows(args.xs)):
        folder, cfg = out / f"{i:02d}_{controller}", RunConfig(controller=controller, district=args.district,
                                                               options=options)
        # Reused only when it records this row's config: the runner's own check refuses, in one
        # line, a finished folder of another row (another --xs puts other rows at these indices).
        try:
            check_run_dir(folder, asdict(cfg))
        except RunFolderError as err:
            raise SystemExit(f"hybrid_headroom: {err}") from None
        if not is_complete(folder):
            run(cfg, folder, args.data_dir)
        r = read_run(folder)
        table.append((label, r.metrics, {q: _returns(r.traces, q, band) for q in PERIODS}))
    mpc = table[0][1]["test"]
    for label, metrics, returns in table:
        for q in PERIODS:
            m, (track, comfort) = metrics[q], returns[q]
            meets = ""
            if q == "test":
                ok = (m["exceedance_pct"] <= 20 and abs(m["nmbe"]) <= abs(mpc["nmbe"]) and m["cvrmse"] <= mpc["cvrmse"])
                meets = "yes" if ok else "no"
            lines.append(f"| {label} | {q} | {m['nmbe']:.2f} | {m['cvrmse']:.2f} | {m['exceedance_pct']:.2f} | "
                         f"{m['discomfort_kh']:.2f} | {track + comfort:.1f} | {track:.1f} | {comfort:.1f} | {meets} |")
    return lines


if __name__ == "__main__":
    main()
