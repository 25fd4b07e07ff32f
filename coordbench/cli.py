"""`coordbench` command line: run one controller, build the leaderboard, list controllers."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path

from coordbench.envs.reference import REFERENCES

from . import registry
from .budgets import BUDGETS
from .text import cut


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
    p.add_argument("--reference", default=None, choices=list(REFERENCES),
                   help="the reference signal r_k the district load follows (envs/reference.py, docs/references.md; "
                        "default: the district's `reference:`, else the SPEC's constant_mean)")
    p.add_argument("--train-days", type=int, default=None, metavar="D",
                   help="learners, the MPC's identification and the yardstick's search fit on the first D days of the "
                        "train period only (default: all of it)")
    _presets(p)
    p.add_argument("--logger", default=None, choices=["csv", "tensorboard", "wandb", "none"],
                   help="TorchRL logger for learners' per-episode scalars, beside training.csv (default: "
                        "$COORDBENCH_LOGGER, else none: training.csv holds the same scalars; tensorboard and wandb need their packages)")


def _seeds_together(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seeds-together", action="store_true",
                   help="train each learner's seeds in one process, networks stacked over seeds (learners with the "
                        "seeds_together flag); each seed still writes its own run folder")


def _presets(p: argparse.ArgumentParser) -> None:
    p.add_argument("--presets", action="append", default=[], metavar="FILE",
                   help="a YAML file of presets (name: base controller + options, as agents/presets.yaml) to "
                        "register besides the built-in ones; repeatable (also $COORDBENCH_PRESETS)")


def _use_presets(files: list[str]) -> None:
    """Register the presets files, and name them in $COORDBENCH_PRESETS so workers see them too."""
    if not files:
        return
    paths = [p for p in os.environ.get(registry.PRESETS_ENV, "").split(os.pathsep) if p]
    for f in files:
        path = Path(f)
        if not path.is_file():
            raise ValueError(f"--presets {cut(f)}: no such file")
        paths.append(str(path.resolve()))
    os.environ[registry.PRESETS_ENV] = os.pathsep.join(dict.fromkeys(paths))
    registry.controllers()  # load now: a bad file is refused before anything runs


def _options(items: list[str]) -> dict:
    """`--option KEY=JSON` items as a mapping (one line for a value that is not JSON)."""
    options = {}
    for item in items:
        key, eq, value = item.partition("=")
        try:
            options[key] = json.loads(value)
        except json.JSONDecodeError as err:
            raise ValueError(f"--option {item[:200]}: {'the value' if eq else 'KEY=JSON expected, the value'} is not "
                             f"JSON ({err.msg}; a string needs quotes: {key}='\"text\"')") from None
    return options


def _run_config(args):
    """`run`'s RunConfig: the --config file's fields (if any), overridden by the flags given."""
    from .run_file import load_run_config
    from .runner import RunConfig

    base = load_run_config(args.config) if args.config else None
    given = {"controller": args.controller, "seed": args.seed, "budget": args.budget, "backend": args.backend,
             "district": None if args.district is None else str(args.district), "reference": args.reference,
             "train_days": args.train_days}
    given = {k: v for k, v in given.items() if v is not None}
    if base is None and "controller" not in given:
        raise ValueError("run needs --controller NAME or --config FILE")
    options = {**(dict(base.options) if base else {}), **_options(args.option)}
    if base is None and "reference" not in given:  # the district's own reference
        from coordbench.envs.district import load_district

        given["reference"] = load_district(given.get("district", "vermont25")).reference_name
    return dataclasses.replace(base, **given, options=options) if base else RunConfig(**given, options=options)


class _Parser(argparse.ArgumentParser):
    """argparse, with a refused argument in coordbench's one line (`coordbench: error: ...`, exit 2)
    instead of the usage text and the parser's own line."""

    def error(self, message: str):
        self.exit(2, f"coordbench: error: {cut(message)} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The `coordbench` argument parser (every subcommand and option; docs/cli.md lists them)."""
    parser = _Parser(prog="coordbench", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="simulate one controller on the train and test periods, write a run folder")
    p.add_argument("--config", default=None, metavar="FILE",
                   help="a YAML file of the run's fields (controller, district, seed, budget, reference, options, "
                        "backend; as a run folder's config.json records them); the other flags override it")
    p.add_argument("--controller", default=None, help="a registered controller or preset (required without --config)")
    p.add_argument("--seed", type=int, default=None, help="the run's seed (default 0)")
    p.add_argument("--out", required=True, help="run folder to write (new, empty, or a finished run of the same config)")
    p.add_argument("--replace", action="store_true",
                   help="replace a finished run folder of another config at --out (it is moved aside, not deleted)")
    p.add_argument("--option", action="append", default=[], metavar="KEY=JSON",
                   help="override a field of the controller's config, e.g. --option gain=0.6")
    _common(p)
    p.set_defaults(district=None, budget=None, backend=None)  # unset: the --config file's, else RunConfig's

    p = sub.add_parser("leaderboard", help="run controllers x seeds and write the results table")
    p.add_argument("--controllers", default=None, help="comma-separated names (default: the leaderboard's rows; with "
                   "--table-only, every controller finished under --out)")
    p.add_argument("--seeds", type=int, default=1, help="seeds 0..N-1 per controller")
    p.add_argument("--out", default="results/leaderboard",
                   help="the leaderboard's folder: new, empty, or one a leaderboard wrote (its marker file "
                        ".coordbench-leaderboard says so); anything else is refused")
    p.add_argument("--replace", action="store_true",
                   help="move aside (runs/NAME/seed_N.replaced-*, never deleted) and run again a finished run under "
                        "--out that records another config, instead of refusing")
    p.add_argument("--executor", default="process", choices=["process", "ray", "serial"],
                   help="where independent runs execute: local process pool (default), Ray (pip install "
                        "'coordbench[ray]'), or this process")
    p.add_argument("--workers", type=int, default=None, help="parallel runs, at least 1 (default: one per core)")
    p.add_argument("--ray-address", default=None, help="a running Ray cluster (default: start a local one)")
    p.add_argument("--no-figures", action="store_true", help="write the table only, no figures or report")
    p.add_argument("--table-only", action="store_true",
                   help="run nothing: rebuild the table, figures and report from the run folders finished under --out "
                        "(a study run across sessions; each row counts its seeds)")
    _seeds_together(p)
    _common(p)

    p = sub.add_parser("sweep", help="the leaderboard at every value of an axis (a run field or an option); one table "
                                      "and a figure per metric against the axis")
    p.add_argument("--axis", action="append", default=[], required=True, metavar="NAME=V1,V2,...",
                   help="district, reference, train_days, budget, backend, or a controller option (dotted into a "
                        "nested one: forecast_errors.load_sigma=0,0.1); repeat for a grid")
    p.add_argument("--controllers", required=True, help="comma-separated names: the rows at every point")
    p.add_argument("--seeds", type=int, default=1, help="seeds 0..N-1 per controller and point")
    p.add_argument("--out", required=True, help="the sweep's folder: new, empty, or one a sweep wrote (resumed)")
    p.add_argument("--option", action="append", default=[], metavar="KEY=JSON",
                   help="an option of every controller at every point (as `run --option`)")
    p.add_argument("--executor", default="process", choices=["process", "ray", "serial"])
    p.add_argument("--workers", type=int, default=None, help="parallel runs within a point (default: one per core)")
    p.add_argument("--no-figures", action="store_true", help="write the table only")
    p.add_argument("--overlay", action="append", default=[], metavar="DIR",
                   help="a leaderboard's folder (its rows as points) or another sweep's (its curves) to draw on the "
                        "frontier figure; repeatable")
    _seeds_together(p)
    _common(p)

    p = sub.add_parser("evaluate", help="reload a run's saved controller and reproduce its test metrics (no training)")
    p.add_argument("--run", required=True, help="a run folder written by `coordbench run` or the leaderboard")
    p.add_argument("--data-dir", default=None)
    _presets(p)
    p.add_argument("--inputs", action="store_true",
                   help="also run the train period and print the input check: each observation feature on the "
                        "test period against the training's (|z|, range; what report.md flags)")

    p = sub.add_parser("controllers", help="list base controllers (with their capability flags) and presets")
    _presets(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    from . import logs

    logs.configure()  # INFO on stderr: training progress, resumes, MPC fallbacks
    args = build_parser().parse_args(argv)
    if getattr(args, "logger", None):
        import os

        os.environ["COORDBENCH_LOGGER"] = args.logger  # pool workers inherit it
    from coordbench.envs.dataset import DatasetError
    from coordbench.envs.district import DistrictConfigError
    from coordbench.envs.core import ActionError

    from .executors import RunFailed

    try:
        _use_presets(getattr(args, "presets", []))
        if args.command == "controllers":
            known = sorted(registry.controllers().items())
            print("base controllers (name, capability flags, description):")
            for name, spec in known:
                if spec.base is None:
                    print(f"  {name:12s} {json.dumps(spec.flags())}  {spec.description}")
            print("presets (name: base controller + options, flags inherited; agents/presets.yaml, --presets FILE):")
            for name, spec in known:
                if spec.base is not None:
                    lb = ", in the default leaderboard" if spec.in_leaderboard else ""
                    print(f"  {name:22s} {spec.base} {json.dumps(dict(spec.preset_options))}{lb}  {spec.description}")
        elif args.command == "run":
            from .runner import run

            metrics = run(_run_config(args), args.out, data_dir=args.data_dir, progress=True, replace=args.replace)
            for period, m in metrics.items():
                print(f"{period}: " + ", ".join(f"{k}={m[k]:.3f}" for k in
                                                ("nmbe", "cvrmse", "exceedance_pct", "discomfort_kh", "sv_med_kwh",
                                                 "return")))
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

            again = evaluate(args.run, data_dir=args.data_dir, inputs=args.inputs)  # checks the run folder first
            recorded = read_run(args.run).metrics["test"]
            keys = ("nmbe", "cvrmse", "exceedance_pct", "discomfort_kh", "sv_med_kwh") + \
                (("return",) if "return" in recorded else ())  # recorded since the table carries it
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
                        backend=args.backend, table_only=args.table_only, replace=args.replace,
                        reference=args.reference, train_days=args.train_days)
            print((Path(args.out) / "results.md").read_text())
            print(f"wrote {args.out}/results.md, results.csv, results.json"
                  + ("" if args.no_figures else ", report.md and figures/"))
        elif args.command == "sweep":
            from .sweep import parse_axis, sweep

            names = [c.strip() for c in args.controllers.split(",") if c.strip()]
            sweep(axes=[parse_axis(a) for a in args.axis], controllers=names, out=args.out, district=str(args.district),
                  budget=args.budget, seeds=args.seeds, reference=args.reference, train_days=args.train_days,
                  backend=args.backend, options=_options(args.option), figures=not args.no_figures,
                  data_dir=args.data_dir, executor=args.executor, workers=args.workers,
                  allow_fallbacks=args.allow_fallbacks, overlays=args.overlay, seeds_together=args.seeds_together)
            print((Path(args.out) / "sweep.md").read_text())
            print(f"wrote {args.out}/sweep.md, sweep.csv, sweep.json" + ("" if args.no_figures else " and figures/"))
    except (DatasetError, DistrictConfigError, ActionError, KeyError, ValueError, FileNotFoundError,
            RunFailed) as e:
        msg = e.args[0] if isinstance(e, KeyError) and e.args else e
        print(f"coordbench: error: {_one_line(msg)}", file=sys.stderr)
        return 2
    except OSError as e:  # a file or folder that cannot be read or written (e.g. a read-only filesystem)
        where = f"{e.filename}: " if e.filename else ""
        print(f"coordbench: error: {_one_line(f'{where}{e.strerror or e}')}", file=sys.stderr)
        return 2
    return 0


MAX_MESSAGE = 2000  # characters of an error line: what a message quotes is cut shorter where it is made


def _one_line(msg) -> str:
    """An error message on one line, and never longer than MAX_MESSAGE characters."""
    text = " ".join(str(msg).split())
    return text if len(text) <= MAX_MESSAGE else text[:MAX_MESSAGE] + "..."


if __name__ == "__main__":
    sys.exit(main())
