"""``ftavc campaign NAME|FILE.toml``: detection statistics over many seeded runs.

Standard library only at module level; the campaign machinery (numpy, python-control,
numba, dask) is imported inside :func:`run`.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from ._common import (
    HelpFormatter,
    add_output_flags,
    check_int_range,
    progress_enabled,
    report_written,
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "campaign",
        help="detection / isolation / false-alarm statistics of an ftc scenario over many "
        "seeded runs, with confidence intervals and ROC",
        description="Calibrate thresholds on fault-free runs for the scenario's "
        "false-alarm target, freeze them, then simulate --runs faulty runs, each with its "
        "own seed (derived from --seed and the run index, so any run can be replayed "
        "alone) and, per the scenario's [campaign] section, random fault times, "
        "magnitudes and actuators. Writes campaign.json (rates with 95 % Wilson / exact "
        "Poisson intervals), runs.csv, roc.csv/.png, delay histograms, a confusion matrix "
        "and report.html to --out. Exit code 0 if the [campaign] checks hold (or there are "
        "none), 1 if one fails, 2 on invalid input. See docs/campaign.md.",
        epilog="examples:\n  ftavc campaign demo --runs 200 --out results/demo-campaign "
        "--jobs 2\n  ftavc campaign m1-parity-vs-bj --runs 200 --out results/m1c\n"
        "  ftavc campaign demo --runs 1000 --out results/big --scheduler "
        "tcp://10.0.0.5:8786",
        formatter_class=HelpFormatter,
    )
    p.add_argument("scenario", help="shipped study name or scenario file (.toml)")
    p.add_argument("--runs", type=int, default=None,
                   help="faulty runs (default: [campaign] runs)")
    p.add_argument("--calibration-runs", type=int, default=None,
                   help="fault-free calibration runs (default: [campaign] calibration_runs)")
    p.add_argument("--out", type=Path, help="output directory (default results/<name>-campaign)")
    p.add_argument("--seed", type=int, default=None,
                   help="campaign seed S (default: the scenario's [run] seed)")
    p.add_argument("--variant", default=None,
                   help="the variant to run (default: [campaign] variant)")
    p.add_argument("--jobs", type=int, default=1, help="local worker processes (default 1)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="submit the runs to a running dask.distributed scheduler, e.g. "
                   "tcp://HOST:8786 (needs ftavc[distributed])")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted campaign (or extend a finished one): skip "
                   "the runs already done")
    add_output_flags(p, "the output directory")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..studies.campaign_runner import run_campaign

    if args.runs is not None:
        check_int_range(args.runs, "--runs", 1, 10_000_000)
    check_int_range(args.jobs, "--jobs", 1, 1024)
    if args.calibration_runs is not None:
        check_int_range(args.calibration_runs, "--calibration-runs", 3, 10_000_000)
    if args.seed is not None:
        check_int_range(args.seed, "--seed", 0, 2**63 - 1)
    if args.scheduler is not None:
        check_scheduler(args.scheduler)
    name = Path(args.scenario).stem if args.scenario.endswith(".toml") else args.scenario
    out = args.out or Path("results") / f"{name}-campaign"
    try:
        res = run_campaign(args.scenario, out, runs=args.runs, seed=args.seed, jobs=args.jobs,
                           scheduler=args.scheduler, resume=args.resume, force=args.force,
                           calibration_runs=args.calibration_runs, variant=args.variant,
                           progress=progress_enabled(args))
    except KeyboardInterrupt:
        _resume_hint(out)
        raise
    c = res.campaign
    print(f"campaign {name}: {c['runs']} runs, {c['calibration_runs']} calibration runs, "
          f"{res.timing['total_s']:.1f} s; claim {res.verdict}"
          + (f" ({res.resumed} runs resumed)" if res.resumed else ""))
    for f, v in c["faults"].items():
        lo, hi = v["isolation_rate_ci"]
        dlo, dhi = v["detection_rate_ci"]
        print(f"  {f}: detection {v['detection_rate']:.3f} [{dlo:.3f}, {dhi:.3f}], "
              f"isolation {v['isolation_rate']:.3f} [{lo:.3f}, {hi:.3f}], delay median "
              f"{_ms(v['delay_median_s'])} p95 {_ms(v['delay_p95_s'])}")
    fa, ci = c["false_alarms_per_hour"], c["false_alarms_per_hour_ci"]
    if fa is not None:
        print(f"  false alarms per hour {fa:.3g} [{ci[0]:.3g}, {ci[1]:.3g}]; bounded "
              f"{c['bounded_fraction']:.3f}")
    for chk in res.checks:
        print(f"  [{'PASS' if chk['passed'] else 'FAIL'}] {chk['metric']} = "
              f"{_short(chk['measured'])} {chk['op']} {_short(chk['required'])}")
    report_written([res.out / "report.html"], quiet=args.quiet)
    return 1 if res.verdict == "FAIL" else 0


def check_scheduler(address: str) -> str:
    """Refuse a malformed ``--scheduler`` before any run: ``[tcp|tls|ws|wss|ucx://]HOST:PORT``
    (``inproc://...`` is passed through)."""
    from ..exceptions import InputError

    if address.startswith("inproc://"):
        return address
    m = re.fullmatch(r"(?:(tcp|tls|ws|wss|ucx)://)?(\[[0-9A-Fa-f:.]+\]|[^\s:/\[\]]+):(\d{1,5})",
                     address)
    if m is None or not 0 < int(m.group(3)) < 65536:
        raise InputError(f"--scheduler {address!r}: not a scheduler address; give "
                         "[tcp://]HOST:PORT, e.g. tcp://10.0.0.5:8786")
    return address


def _resume_hint(out: Path) -> None:
    """After Ctrl-C: say where the finished runs are kept and how to continue."""
    import sys

    from ..studies.campaign_runner import _partial_dir

    part = _partial_dir(out)
    if part.is_dir():
        runs = part / "runs.jsonl"
        n = sum(1 for _ in runs.open()) if runs.is_file() else 0
        lead = "\n" if sys.stderr.isatty() else ""  # off the progress bar's line
        print(f"{lead}ftavc campaign: {n} finished run(s) kept in {part}; continue with the "
              "same command and --resume", file=sys.stderr)


def _ms(v) -> str:
    return "-" if v is None else f"{1e3 * v:.1f} ms"


def _short(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)
