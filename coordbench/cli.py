"""`coordbench` command line: run one controller, build the leaderboard, list controllers."""

from __future__ import annotations

import argparse
import json
import sys

from . import registry
from .budgets import BUDGETS


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--district", default="vermont25", help="shipped district name or a district .yaml path")
    p.add_argument("--budget", default="quick", choices=sorted(BUDGETS), help="training budget for learners")
    p.add_argument("--data-dir", default=None,
                   help="folder of CityLearn datasets (default: $COORDBENCH_DATA_DIR, else download by name)")
    p.add_argument("--allow-fallbacks", action="store_true",
                   help="accept a model-based run whose solver fell back to the RBC in more than 5%% of its hours "
                        "(otherwise exit 2, after writing everything)")
    p.add_argument("--backend", default="fast", choices=["fast", "stacked", "citylearn"],
                   help="who steps each period: the array simulator (default), the same with per-house LSTMs "
                        "stacked (linear in the houses; float rounding apart) or CityLearn itself (the reference; "
                        "the same numbers as fast, tested)")
    p.add_argument("--logger", default=None, choices=["csv", "tensorboard", "wandb", "none"],
                   help="TorchRL logger for learners' per-episode scalars, beside training.csv (default: "
                        "$COORDBENCH_LOGGER, else csv; tensorboard and wandb need their packages)")


def main(argv: list[str] | None = None) -> int:
    from . import logs

    logs.configure()  # INFO on stderr: training progress, resumes, MPC fallbacks
    parser = argparse.ArgumentParser(prog="coordbench", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="simulate one controller on the train and test periods, write a run folder")
    p.add_argument("--controller", required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="run folder to write (new, empty, or a finished run of the same config)")
    p.add_argument("--replace", action="store_true",
                   help="replace a finished run folder of another config at --out (it is moved aside, not deleted)")
    p.add_argument("--option", action="append", default=[], metavar="KEY=JSON",
                   help="override a field of the controller's config, e.g. --option gain=0.6")
    _common(p)

    p = sub.add_parser("leaderboard", help="run controllers x seeds and write the results table")
    p.add_argument("--controllers", default=None, help="comma-separated names (default: the leaderboard's rows; with "
                   "--table-only, every controller finished under --out)")
    p.add_argument("--seeds", type=int, default=1, help="seeds 0..N-1 per controller")
    p.add_argument("--out", default="results/leaderboard")
    p.add_argument("--executor", default="process", choices=["process", "ray", "serial"],
                   help="where independent runs execute: local process pool (default), Ray (pip install "
                        "'coordbench[ray]'), or this process")
    p.add_argument("--workers", type=int, default=None, help="parallel runs (default: one per core)")
    p.add_argument("--ray-address", default=None, help="a running Ray cluster (default: start a local one)")
    p.add_argument("--no-figures", action="store_true", help="write the table only, no figures or report")
    p.add_argument("--table-only", action="store_true",
                   help="run nothing: rebuild the table, figures and report from the run folders finished under --out "
                        "(a study run across sessions; each row counts its seeds)")
    p.add_argument("--seeds-together", action="store_true",
                   help="train each learner's seeds in one process, networks stacked over seeds (learners with the "
                        "seeds_together flag); each seed still writes its own run folder")
    _common(p)

    p = sub.add_parser("evaluate", help="reload a run's saved controller and reproduce its test metrics (no training)")
    p.add_argument("--run", required=True, help="a run folder written by `coordbench run` or the leaderboard")
    p.add_argument("--data-dir", default=None)
    p.add_argument("--inputs", action="store_true",
                   help="also run the train period and print the input check: each observation feature on the "
                        "test period against the training's (|z|, range; what report.md flags)")

    sub.add_parser("controllers", help="list registered controllers and their capability flags")

    args = parser.parse_args(argv)
    if getattr(args, "logger", None):
        import os

        os.environ["COORDBENCH_LOGGER"] = args.logger  # pool workers inherit it
    from coordbench.envs.dataset import DatasetError
    from coordbench.envs.district import DistrictConfigError
    from coordbench.envs.parallel_env import ActionError

    from .executors import RunFailed

    try:
        if args.command == "controllers":
            for name, spec in sorted(registry.controllers().items()):
                print(f"{name:12s} {json.dumps(spec.flags())}  {spec.description}")
        elif args.command == "run":
            from .runner import RunConfig, run

            options = {}
            for item in args.option:
                key, _, value = item.partition("=")
                options[key] = json.loads(value)
            metrics = run(RunConfig(controller=args.controller, district=str(args.district), seed=args.seed,
                                    budget=args.budget, options=options, backend=args.backend), args.out, data_dir=args.data_dir,
                          progress=True, replace=args.replace)
            for period, m in metrics.items():
                print(f"{period}: " + ", ".join(f"{k}={m[k]:.3f}" for k in
                                                ("nmbe", "cvrmse", "exceedance_pct", "discomfort_kh", "sv_med_kwh")))
            print(f"wrote {args.out}")
            from .leaderboard import FALLBACK_LIMIT_PCT, fallback_pct

            share = fallback_pct(metrics)
            if share is not None and share > FALLBACK_LIMIT_PCT and not args.allow_fallbacks:
                print(f"coordbench: error: the solver fell back to the RBC in {share:.0f} % of hours (over "
                      f"{FALLBACK_LIMIT_PCT:g} %): this run is mostly the fallback's; pass --allow-fallbacks to accept it",
                      file=sys.stderr)
                return 2
        elif args.command == "evaluate":
            from .results import read_run
            from .runner import evaluate

            recorded = read_run(args.run).metrics["test"]
            again = evaluate(args.run, data_dir=args.data_dir, inputs=args.inputs)
            keys = ("nmbe", "cvrmse", "exceedance_pct", "discomfort_kh", "sv_med_kwh")
            for k in keys:
                print(f"test {k}: recorded {recorded[k]:.6g}, re-evaluated {again[k]:.6g}")
            if args.inputs:
                from .inputs import flags

                cov = again["inputs"]
                print(f"inputs, test against train (z on the {cov['z_basis']}):")
                for name, f in cov["features"].items():
                    print(f"  {name:26s} {'read' if f['read'] else 'gain 0':6s} max|z| train {f['max_abs_z_train']:6.2f} "
                          f"test {f['max_abs_z_test']:6.2f}, outside the train range {f['outside_train_range_pct_worst']:5.1f} % "
                          f"of B{f['worst_house']}'s test hours (mean {f['outside_train_range_pct_mean']:.1f} %)")
                print("\n".join(f"flagged: {line}" for line in flags(cov)) or "no input flagged")
            same = all(abs(recorded[k] - again[k]) <= 1e-6 * max(1.0, abs(recorded[k])) for k in keys)
            print("identical" if same else "DIFFERENT: the reloaded controller does not reproduce the run")
            if not same:
                return 1
        elif args.command == "leaderboard":
            from .leaderboard import leaderboard

            names = [c.strip() for c in args.controllers.split(",")] if args.controllers else None
            leaderboard(district=str(args.district), controllers=names, seeds=args.seeds, budget=args.budget,
                        out=args.out, data_dir=args.data_dir, executor=args.executor, workers=args.workers,
                        ray_address=args.ray_address, figures=not args.no_figures,
                        allow_fallbacks=args.allow_fallbacks, seeds_together=args.seeds_together,
                        backend=args.backend, table_only=args.table_only)
            print((__import__("pathlib").Path(args.out) / "results.md").read_text())
            print(f"wrote {args.out}/results.md, results.csv, results.json"
                  + ("" if args.no_figures else ", report.md and figures/"))
    except (DatasetError, DistrictConfigError, ActionError, KeyError, ValueError, FileNotFoundError,
            RunFailed) as e:
        msg = e.args[0] if isinstance(e, KeyError) and e.args else e
        print(f"coordbench: error: {msg}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
