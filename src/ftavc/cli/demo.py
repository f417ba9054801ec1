"""``ftavc demo``: the default fault-tolerant control run.

The 20-mode three-pair beam (40 states), one Beard-Jones filter for actuators 1 and 2
(invariant-zero gain with LQR completion), a library of four Levine-Athans static
output-feedback controllers, actuator 1 unplugged at 0.3 s and actuator 2 at 0.6 s
(``--quick``: 0.18 s and 0.36 s; the dissertation's Figure 3-5). The scenario is the
shipped ``demo.toml``. Writes figures, summary and report.html.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ._common import add_output_flags, check_seed, progress_enabled
from .study import print_result


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo", help="run the default fault-tolerant control demo",
        description="The default fault-tolerant run: 20-mode beam, Beard-Jones filter, "
        "static output-feedback controller library, two actuator failures. Writes the "
        "figures, summary.json, timeseries.npz and report.html to --out.")
    p.add_argument("--out", type=Path, default=Path("results/demo"), help="output directory")
    p.add_argument("--seed", type=int, default=None, help="seed of every random "
                   "source (disturbance, noise, calibration runs)")
    p.add_argument("--quick", action="store_true", help="shorter record")
    add_output_flags(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..studies import run_study

    check_seed(args.seed)
    res = run_study("demo", args.out, seed=args.seed, quick=args.quick,
                    progress=progress_enabled(args), force=args.force)
    return print_result(res, args.quiet)
