"""``ftavc experiment``: run the virtual laboratory and write an identification dataset."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "experiment", help="simulate the six-pair identification tests (virtual laboratory)",
        description="Band-limited (0-600 Hz) white noise on the disturbance patch and on each "
        "of the six actuators in turn; 30-mode beam, 4-pole Butterworth anti-aliasing at 600 Hz, "
        "sensor noise; exact ZOH simulation at the sample rate. Writes a dataset (NPZ, CSV or "
        ".mat by the suffix of --out; see docs/sysid.md for the schema).")
    p.add_argument("--out", type=Path, required=True, help="dataset file (.npz, .csv or .mat)")
    p.add_argument("--seed", type=int, default=0, help="seed of every random signal (0)")
    p.add_argument("--duration", type=float, default=60.0,
                   help="record length per experiment, s (60)")
    p.add_argument("--rate", type=float, default=2500.0, help="sample rate, Hz (2500)")
    p.add_argument("--noise", type=float, default=0.01,
                   help="sensor noise RMS as a fraction of each sensor's RMS (0.01)")
    p.add_argument("--modes", type=int, default=30, help="assumed modes of the beam (30)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..sysid import LabSetup, run_experiment

    setup = LabSetup(n_modes=args.modes, rate_hz=args.rate, noise=args.noise)
    ds = run_experiment(seed=args.seed, duration=args.duration, setup=setup,
                        progress=not args.no_progress)
    path = ds.save(args.out)
    print(ds.summary())
    print(f"wrote {path}")
    return 0
