"""``ftavc model``: natural frequencies and frequency responses of a beam preset."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from ..models import PRESETS, frequency_response, input_indices, preset
from ..plotting import figure, frf_db, save


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "model",
        help="print a beam model's natural frequencies; write its FRFs",
        description="Build a dissertation beam preset (Rayleigh-Ritz piezo beam) and print "
        "its natural frequencies; with --out, write the disturbance -> sensor frequency "
        "responses as a figure.",
    )
    p.add_argument("--preset", default="m1", choices=sorted(PRESETS), help="layout (default m1)")
    p.add_argument("--modes", type=int, default=20, help="number of assumed modes (default 20)")
    p.add_argument("--bare", action="store_true", help="leave out patch mass and stiffness")
    p.add_argument("--sensing", default="strain_rate", choices=["strain_rate", "strain"])
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--out", type=Path, help="directory for the FRF figure (PNG and SVG)")
    p.add_argument("--fmax", type=float, default=2000.0, help="FRF upper frequency, Hz")
    p.set_defaults(func=run)


def frf_figure(beam, out: Path, fmax: float = 2000.0, stem: str = "frf_disturbance") -> list[Path]:
    """Disturbance -> every sensor magnitude (dB) of ``beam``; returns the written files."""
    sys = beam.statespace()
    f = np.linspace(1.0, fmax, 4000)
    d = input_indices(sys, "d")
    H = frequency_response(sys, f, inputs=d[:1])
    fig, ax = figure(figsize=(7, 4))
    for k in range(sys.noutputs):
        ax.semilogx(f, frf_db(H[:, k, 0]), lw=1, label=f"d -> {sys.output_labels[k]}")
    for fn in beam.natural_frequencies_hz:
        if fn <= fmax:
            ax.axvline(fn, color="0.85", lw=0.6, zorder=0)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|H| (dB re 1 V/V)")
    ax.set_title(f"{beam.n_modes}-mode piezo beam: disturbance -> sensors ({beam.sensing})")
    ax.legend(ncol=3)
    return save(fig, out / stem, ("png", "svg"))


def run(args: argparse.Namespace) -> int:
    beam = preset(args.preset, n_modes=args.modes, bare=args.bare, sensing=args.sensing)
    fn = beam.natural_frequencies_hz
    if args.json:
        print(json.dumps({
            "preset": args.preset,
            "n_modes": beam.n_modes,
            "bare": bool(args.bare),
            "natural_frequencies_hz": [round(float(v), 6) for v in fn],
        }, indent=2))
    else:
        print(f"preset {args.preset}: {PRESETS[args.preset]['description']}")
        print(f"{beam.n_modes} modes{' (bare beam)' if args.bare else ''}; natural frequencies:")
        for i, v in enumerate(fn, 1):
            print(f"  mode {i:3d}  {v:10.3f} Hz")
    if args.out:
        for path in frf_figure(beam, args.out, args.fmax):
            print(f"wrote {path}")
    return 0
