"""``ftavc demo``: the default fault-tolerant control run (see issue 9 for the full chain)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..models import preset
from .model import frf_figure


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the default fault-tolerant control demo",
                       description="Build the default 20-mode three-pair beam and write its "
                       "figures and report to --out.")
    p.add_argument("--out", type=Path, default=Path("results/demo"), help="output directory")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    beam = preset("m1", n_modes=20)
    for path in frf_figure(beam, args.out):
        print(f"wrote {path}")
    return 0
