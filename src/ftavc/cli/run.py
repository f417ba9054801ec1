"""``ftavc run SCENARIO.toml``: run a scenario file (a copied and edited study)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ._common import HelpFormatter, add_output_flags, check_seed, progress_enabled
from .study import print_result


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run a scenario file (TOML) and write its results and report",
        description="Validate and run a scenario file: the same format as the shipped "
        "studies (ftavc study NAME --print shows one). Writes summary.json, "
        "timeseries.npz, figures and report.html to --out. Exit code 0 if the scenario's "
        "claim holds (PASS), 3 if only declared deviations failed (DEVIATION), 1 if an "
        "undeclared check failed (FAIL), 2 on an invalid scenario.",
        epilog="example:\n  ftavc study m2-high-order --print > beam.toml\n"
        "  (edit e.g. [plant] n_modes or [faults] events)\n"
        "  ftavc run beam.toml --out results/beam",
        formatter_class=HelpFormatter,
    )
    p.add_argument("scenario", type=Path, help="scenario file (.toml)")
    p.add_argument("--out", type=Path, help="output directory (default results/<file stem>)")
    p.add_argument("--seed", type=int, default=None, help="seed of every random source "
                   "(overrides [run] seed; identification and calibration seeds derive from it)")
    p.add_argument("--quick", action="store_true", help="use [run] quick_duration")
    add_output_flags(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..studies import load_scenario, run_scenario

    check_seed(args.seed)
    sc = load_scenario(args.scenario)
    out = args.out or Path("results") / args.scenario.stem
    res = run_scenario(sc, out, seed=args.seed, quick=args.quick,
                       progress=progress_enabled(args), force=args.force)
    return print_result(res, args.quiet)
