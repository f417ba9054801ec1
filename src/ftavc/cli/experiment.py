"""``ftavc experiment``: run the virtual laboratory and write an identification dataset."""

from __future__ import annotations

import argparse
from pathlib import Path

from ._common import (
    add_output_flags,
    atomic_file,
    check_int_range,
    check_number,
    check_output_file,
    report_written,
    tty_progress,
)

MAX_SAMPLES = 50_000_000
"""Largest record per experiment (duration x rate) ``ftavc experiment`` accepts."""
BAND_HZ = 600.0
"""Excitation band edge of the virtual laboratory (``LabSetup.band_hz``)."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "experiment", help="simulate the six-pair identification tests (virtual laboratory)",
        description="Band-limited (0-600 Hz) excitation (white noise, multisine or chirp) on "
        "the disturbance patch and on each of the six actuators in turn, or on all at once "
        "(--simultaneous); 30-mode beam, 4-pole Butterworth anti-aliasing at 600 Hz, sensor "
        "noise; exact ZOH simulation at the sample rate. Writes a dataset (NPZ, CSV or .mat "
        "by the suffix of --out; see docs/sysid.md for the schema).")
    p.add_argument("--out", type=Path, required=True, help="dataset file (.npz, .csv or .mat)")
    p.add_argument("--seed", type=int, default=0, help="seed of every random signal (0)")
    p.add_argument("--duration", type=float, default=60.0,
                   help="record length per experiment, s (60; duration x rate at most "
                   f"{MAX_SAMPLES:.0e} samples)")
    p.add_argument("--rate", type=float, default=2500.0, help="sample rate, Hz (2500)")
    p.add_argument("--noise", type=float, default=0.01,
                   help="sensor noise RMS as a fraction of each sensor's RMS (0.01)")
    p.add_argument("--modes", type=int, default=30, help="assumed modes of the beam (30)")
    p.add_argument("--excitation", default="noise", choices=["noise", "multisine", "chirp"],
                   help="band-limited white noise (default), random-phase multisine or "
                   "logarithmic chirp (chirp: one input at a time only)")
    p.add_argument("--simultaneous", action="store_true",
                   help="excite every input at once (independent signals, one experiment "
                   "marked 'all'), instead of one input per experiment")
    add_output_flags(p, what="the dataset file")
    p.set_defaults(func=run)


def validate(args: argparse.Namespace) -> None:
    """Options, the --out file and the record's memory, before any simulation (exit 2)."""
    from .._validation import array_bytes, check_memory
    from ..sysid.dataset import FORMATS

    if args.seed < 0:
        raise_input(f"--seed = {args.seed}: must be an integer >= 0")
    check_number(args.rate, "--rate", low=0.0, low_open=True)
    check_number(args.duration, "--duration", low=0.0, low_open=True)
    check_number(args.noise, "--noise", low=0.0)
    check_int_range(args.modes, "--modes", 3, 200, "assumed modes of the laboratory beam")
    if args.rate / 2 <= BAND_HZ:
        raise_input(f"--rate = {args.rate:g} Hz: its Nyquist frequency {args.rate / 2:g} Hz "
                    f"must exceed the {BAND_HZ:g} Hz excitation band; give --rate > "
                    f"{2 * BAND_HZ:g}")
    n = args.duration * args.rate
    if n < 2:
        raise_input(f"--duration {args.duration:g} s at --rate {args.rate:g} Hz gives "
                    f"{n:.3g} samples per experiment; need at least 2")
    if n > MAX_SAMPLES:
        raise_input(f"--duration {args.duration:g} s at --rate {args.rate:g} Hz gives "
                    f"{n:.3g} samples per experiment; at most {MAX_SAMPLES:.3g}")
    # 7 experiments; per sample: inputs, outputs and the simulated state trajectory
    width = 7 + 6 + 2 * args.modes + 8
    check_memory(array_bytes((7, int(n), width)),
                 f"a record of 7 x {int(n)} samples ({args.modes}-mode beam)")
    check_output_file(args.out, force=args.force, suffixes=FORMATS)


def raise_input(msg: str) -> None:
    from ..exceptions import InputError

    raise InputError(msg)


def run(args: argparse.Namespace) -> int:
    from ..sysid import LabSetup, run_experiment

    validate(args)

    setup = LabSetup(n_modes=args.modes, rate_hz=args.rate, noise=args.noise,
                     excitation=args.excitation, period_s=min(4.0, args.duration))
    ds = run_experiment(seed=args.seed, duration=args.duration, setup=setup,
                        progress=tty_progress(args), simultaneous=args.simultaneous)
    with atomic_file(args.out, force=args.force) as tmp:  # never a half-written dataset
        ds.save(tmp)
    print(ds.summary())
    report_written([args.out], args.quiet)
    return 0
