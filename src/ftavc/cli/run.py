"""``ftavc run SCENARIO.toml``: run a scenario file (a copied and edited study)."""

from __future__ import annotations

import argparse
from pathlib import Path

from .study import print_result


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run a scenario file (TOML) and write its results and report",
        description="Validate and run a scenario file: the same format as the shipped "
        "studies (ftavc study NAME --print shows one). Writes summary.json, "
        "timeseries.npz, figures and report.html to --out. Exit code 0 if the scenario's "
        "claim holds, 1 if it fails, 2 on an invalid scenario.",
        epilog="example:\n  ftavc study m2-high-order --print > beam.toml\n"
        "  (edit e.g. [plant] n_modes or [faults] events)\n"
        "  ftavc run beam.toml --out results/beam",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenario", type=Path, help="scenario file (.toml)")
    p.add_argument("--out", type=Path, help="output directory (default results/<file stem>)")
    p.add_argument("--seed", type=int, default=None, help="override [run] seed")
    p.add_argument("--quick", action="store_true", help="use [run] quick_duration")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..studies import load_scenario, run_scenario

    sc = load_scenario(args.scenario)
    out = args.out or Path("results") / args.scenario.stem
    res = run_scenario(sc, out, seed=args.seed, quick=args.quick,
                       progress=not args.no_progress)
    return print_result(res)
