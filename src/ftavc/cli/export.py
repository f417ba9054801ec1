"""``ftavc export NAME|FILE.toml --out DIR``: the scenario's loop as a C99 library."""

from __future__ import annotations

import argparse
from pathlib import Path

from ._common import (
    HelpFormatter,
    add_output_flags,
    check_int_range,
    report_written,
    staged_output,
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export",
        help="generate a dependency-free C99 library of a scenario's fault-tolerant loop",
        description="Design the scenario's loop as its study does (controller library, "
        "residual generator, supervisor with calibrated thresholds; a continuous-time "
        "loop is deployed as its sampled-data version at 1/[run] dt) and write it as C99: "
        "ftavc_loop.h/.c, ftavc_data.c (const tables), a self-test replaying vectors.txt "
        "(recorded from the Python runtime now), Makefile and CMakeLists.txt. Static memory "
        "only. Prints the memory footprint. See docs/deploy.md.",
        epilog="example:\n  ftavc export demo --out build/demo && make -C build/demo check",
        formatter_class=HelpFormatter,
    )
    p.add_argument("scenario", help="shipped study name (ftavc study --list) or a .toml file")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--float", dest="precision", choices=("double", "single", "mixed"),
                   default="double", help="precision of the tables and the state "
                   "(the API stays double)")
    p.add_argument("--seed", type=int, default=0, help="run seed (calibration seeds derive "
                   "from it)")
    p.add_argument("--quick", action="store_true", help="the scenario's --quick form")
    p.add_argument("--steps", type=int, default=0,
                   help="samples in the self-test record (default: the run, at most 10000)")
    p.add_argument("--check", action="store_true", help="compile the library (gcc) and "
                   "compare it with the Python runtime on the record before publishing")
    add_output_flags(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.steps:
        check_int_range(args.steps, "--steps", 1, 10_000_000)
    check_int_range(args.seed, "--seed", 0, 2**63 - 1)
    staged = staged_output(args.out, command=f"export {args.scenario}", force=args.force)
    from ..studies.deploy import build_deployment, export_deployment

    dep = build_deployment(args.scenario, seed=args.seed, quick=args.quick)
    with staged:
        info, check = export_deployment(dep, staged.path, precision=args.precision,
                                        steps=args.steps or None, check=args.check)
        files = [staged.final_path(p) for p in info.files]
    for note in dep.notes:
        print(f"note: {note}")
    fp = info.footprint
    print(f"{dep.name}: {fp['states']} states, {fp['modes']} modes, {args.precision}: "
          f"state {fp['state_bytes']} B + const tables {fp['const_bytes']} B = "
          f"{fp['total_bytes'] / 1024:.1f} KiB (no heap)")
    if check is not None:
        print(f"check: C vs Python over {check['steps']} samples: relative error u "
              f"{check['u']:.2g}, residual {check['residual']:.2g}; mode sequence "
              f"{'equal' if check['modes_equal'] else 'DIFFERS'}")
    report_written(files, args.quiet)
    return 0 if check is None or check["modes_equal"] else 1
