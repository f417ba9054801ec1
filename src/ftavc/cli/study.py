"""``ftavc study``: list and run the dissertation's studies (shipped scenario files)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..exceptions import ScenarioError
from ._common import (
    HelpFormatter,
    add_output_flags,
    check_seed,
    progress_enabled,
    report_written,
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "study",
        help="run one of the dissertation's studies (--list shows them)",
        description="Run a shipped study: build the plant, controller library and fault "
        "detection filter its scenario file describes, simulate, and write summary.json, "
        "timeseries.npz, figures (PNG) and a self-contained report.html to --out. The "
        "claim the study makes is checked and reported as PASS, DEVIATION (only "
        "declared deviations from the dissertation failed) or FAIL. Exit code 0 PASS, 3 "
        "DEVIATION, 1 FAIL, 2 invalid input. To study your own structure, save a scenario "
        "with --print, edit it, and use 'ftavc run'.",
        epilog="examples:\n  ftavc study --list\n  ftavc study m2-high-order --out "
        "results/m2 --quick\n  ftavc study m4-h2-ftc --print > my.toml",
        formatter_class=HelpFormatter,
    )
    p.add_argument("name", nargs="?", help="study name (see --list)")
    p.add_argument("--list", action="store_true", help="list the studies and exit")
    p.add_argument("--print", dest="print_scenario", action="store_true",
                   help="print the study's scenario TOML (to copy and edit) and exit")
    p.add_argument("--out", type=Path, help="output directory (default results/NAME)")
    p.add_argument("--seed", type=int, default=None, help="seed of every random source "
                   "(noise, disturbance, identification experiments, calibration runs; "
                   "default: the scenario's [run] seed)")
    p.add_argument("--quick", action="store_true", help="shortened records (CI); fault "
                   "times are scaled alike")
    add_output_flags(p)
    p.set_defaults(func=run)


def print_result(res, quiet: bool = False) -> int:
    """Print the verdict, every check and every file written (not with ``quiet``); return
    the exit code (0 PASS, 3 DEVIATION, 1 FAIL)."""
    s = res.summary
    verdict = s["claim"].get("verdict") or ("PASS" if res.passed else "FAIL")
    dev = s["claim"].get("failed_known_deviations", [])
    extra = (f"; failed only in declared deviations from the dissertation: {', '.join(dev)}"
             if verdict == "DEVIATION" else "")
    origin = f" (derived from study {s['derived_from']})" if s.get("derived_from") else ""
    print(f"study {s['study']}{origin}: claim {verdict} "
          f"({getattr(res, 'runtime_s', 0.0):.1f} s{extra})")
    for c in s["claim"]["checks"]:
        mark = "PASS" if c["passed"] else ("DEVIATION" if c.get("deviation") else "FAIL")
        req = c.get("required_from", c.get("required"))
        note = "  (known deviation)" if c.get("deviation") and not c["passed"] else ""
        print(f"  [{mark}] {c['metric']} = {_short(c.get('measured'))} {c['op']} "
              f"{_short(req)}{note}")
    report_written(sorted(set(res.files), key=str), quiet)
    if not quiet:
        print(f"report: {res.out / 'report.html'}")
    return {"PASS": 0, "DEVIATION": 3}.get(verdict, 1)


def _short(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list):
        return "[" + ", ".join(_short(x) for x in v) + "]"
    return str(v)


def run(args: argparse.Namespace) -> int:
    from ..studies import list_studies, run_study, scenario_text

    if args.list:
        rows = list_studies()
        w = max(len(n) for n, _ in rows)
        for name, title in rows:
            print(f"{name:<{w}}  {title}")
        return 0
    if not args.name:
        raise ScenarioError("give a study name (ftavc study --list shows them)")
    if args.print_scenario:
        sys.stdout.write(scenario_text(args.name))
        return 0
    check_seed(args.seed)
    out = args.out or Path("results") / args.name
    res = run_study(args.name, out, seed=args.seed, quick=args.quick,
                    progress=progress_enabled(args), force=args.force)
    return print_result(res, args.quiet)
