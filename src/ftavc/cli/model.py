"""``ftavc model``: natural frequencies and frequency responses of a beam or plate preset.

Limits (checked before any work, exit 2): ``--modes`` at most :data:`MAX_MODES` (the
eigenvalue problem takes ~10 s at 2000 modes on a 2-core machine), at most
:data:`MAX_MODES_FRF` with ``--out`` (the FRF solves a ``2n x 2n`` system per
frequency: ~10 min at 200 modes), ``--fmax`` finite and > 1 Hz; a model whose memory
estimate exceeds the available memory is refused naming both numbers. Standard library
only at module level (``ftavc --help`` stays fast).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ._common import (
    add_output_flags,
    check_int_range,
    check_number,
    progress_enabled,
    report_written,
)

PRESET_NAMES = ("m1", "m4", "sysid6")
"""``sorted(ftavc.models.PRESETS)``, spelled out so that ``--help`` imports nothing heavy
(a test keeps the two equal)."""

PLATE_NAMES = ("plate4",)
"""``sorted(ftavc.models.PLATE_PRESETS)`` (a test keeps the two equal)."""

MAX_MODES = 2000
MAX_MODES_FRF = 100


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "model",
        help="print a beam model's natural frequencies; write its FRFs",
        description="Build a dissertation beam preset (Rayleigh-Ritz piezo beam) and print "
        "its natural frequencies; with --out, write the disturbance -> sensor frequency "
        "responses as a figure (PNG, SVG) and as data (frf_disturbance.csv).",
    )
    p.add_argument("--preset", default="m1", choices=PRESET_NAMES, help="layout (default m1)")
    p.add_argument("--modes", type=int, default=20,
                   help=f"number of assumed modes (default 20; at most {MAX_MODES}, and at "
                   f"most {MAX_MODES_FRF} with --out)")
    p.add_argument("--bare", action="store_true", help="leave out patch mass and stiffness")
    p.add_argument("--sensing", default="strain_rate", choices=["strain_rate", "strain"],
                   help="sensor read-out: strain rate (patch current into a transimpedance "
                   "amplifier; default) or strain (charge amplifier)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--out", type=Path, help="directory for the FRF figure (PNG and SVG) and "
                   "its data (frf_disturbance.csv: f_hz, then dB and degrees per sensor)")
    p.add_argument("--fmax", type=float, default=2000.0,
                   help="FRF upper frequency, Hz (finite, > 1; default 2000)")
    p.add_argument("--plate", nargs="?", const="plate4", default=None, choices=PLATE_NAMES,
                   help="the piezo plate preset instead of a beam (default plate4); --out "
                   "also writes the plate, its patches and modes 1 and 6 (plate_mode<k>.png)")
    add_output_flags(p)
    p.set_defaults(func=run)


def validate(args: argparse.Namespace) -> None:
    """Every check of ``ftavc model`` that needs no model (raises, exit 2)."""
    from .._validation import beam_model_bytes, check_memory

    check_memory(beam_model_bytes(args.modes),
                 f"--modes {args.modes}: a {args.modes}-mode model")
    check_int_range(args.modes, "--modes", 1, MAX_MODES, "the documented maximum")
    if args.out is not None:
        check_int_range(args.modes, "--modes", 1, MAX_MODES_FRF,
                        "with --out: the FRF cost grows as modes^3")
    check_number(args.fmax, "--fmax", low=1.0, low_open=True)


def _plate(args: argparse.Namespace, staged) -> list[Path]:
    """``ftavc model --plate``: the plate preset's frequencies, FRFs and mode-shape figure."""
    import numpy as np

    from ..models import PLATE_PRESETS, plate_preset
    from ..models.plate import plot_plate
    from ..plotting import save
    from ..studies.figures import beam_frf_fig

    plate = plate_preset(args.plate, n_modes=args.modes, bare=args.bare, sensing=args.sensing)
    fn = plate.natural_frequencies_hz
    if args.json:
        print(json.dumps({"preset": args.plate, "n_modes": plate.n_modes, "bare": bool(args.bare),
                          "modes_mn": plate.mode_indices.tolist(),
                          "natural_frequencies_hz": [round(float(v), 6) for v in fn]}, indent=2))
    else:
        print(f"plate preset {args.plate}: {PLATE_PRESETS[args.plate]['description']}")
        print(f"{plate.n_modes} modes{' (bare plate)' if args.bare else ''}; natural "
              "frequencies (assumed mode m, n of the largest eigenvector entry):")
        dom = np.argmax(np.abs(plate.eigen()[1]), axis=0)
        for i, v in enumerate(fn):
            m, n = plate.mode_indices[dom[i]]
            print(f"  mode {i + 1:3d}  {v:10.3f} Hz  ({m},{n})")
    if staged is None:
        return []
    with staged:
        fig = beam_frf_fig(plate, fmax=args.fmax)
        fig.axes[0].set_title(f"{plate.n_modes}-mode piezo plate: disturbance -> sensors "
                              f"({plate.sensing.replace('_', '-')} sensing)", pad=18)
        paths = save(fig, staged.path / "frf_disturbance", ("png", "svg"))
        paths.append(frf_csv(plate.statespace(), staged.path / "frf_disturbance.csv",
                             args.fmax))
        for mode in sorted({1, min(6, plate.n_modes)}):
            paths += plot_plate(plate, mode, staged.path / f"plate_mode{mode}", ("png",))
    return [staged.final_path(p) for p in paths]


def frf_figure(beam, out: Path, fmax: float = 2000.0, stem: str = "frf_disturbance") -> list[Path]:
    """Disturbance -> every sensor magnitude (dB) of ``beam``; returns the written files
    (:func:`ftavc.studies.figures.beam_frf_figure`: log frequency axis, labelled natural
    frequencies)."""
    from ..studies.figures import beam_frf_figure

    return beam_frf_figure(beam, out, fmax=fmax, stem=stem)


def frf_csv(system, path: Path, fmax: float = 2000.0, fmin: float = 1.0,
            n: int = 3000) -> Path:
    """The disturbance -> sensor frequency responses as a plain CSV (the figure's data).

    Columns ``f_hz`` and, per sensor ``yk``, ``d->yk_db`` (magnitude, dB re 1 V/V) and
    ``d->yk_deg`` (phase, degrees, unwrapped), on the figure's log-spaced grid.
    """
    import numpy as np

    from ..models import frequency_response, input_indices
    from ..plotting import freq_grid

    f = freq_grid(fmin, fmax, n)
    H = frequency_response(system, f, inputs=input_indices(system, "d")[:1])[:, :, 0]
    cols, names = [f], ["f_hz"]
    for k, lab in enumerate(system.output_labels):
        cols += [20 * np.log10(np.maximum(np.abs(H[:, k]), 1e-300)),
                 np.degrees(np.unwrap(np.angle(H[:, k])))]
        names += [f"d->{lab}_db", f"d->{lab}_deg"]
    np.savetxt(path, np.column_stack(cols), delimiter=",", header=",".join(names),
               comments="", fmt="%.8g")
    return path


def _beam(args: argparse.Namespace, staged) -> list[Path]:
    from ..models import PRESETS, preset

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
    if staged is None:
        return []
    with staged:
        written = frf_figure(beam, staged.path, args.fmax)
        written.append(frf_csv(beam.statespace(), staged.path / "frf_disturbance.csv",
                               args.fmax))
    return [staged.final_path(p) for p in written]


SLOW_MODES = 500
"""From this many modes on, ``ftavc model`` says on stderr that it is working (the
eigenvalue problem gives no intermediate progress: ~10-40 s at 2000 modes)."""


def run(args: argparse.Namespace) -> int:
    validate(args)
    if args.modes >= SLOW_MODES and progress_enabled(args):
        import sys

        print(f"ftavc model: building the {args.modes}-mode model (the {args.modes} x "
              f"{args.modes} eigenvalue problem takes a while) ...", file=sys.stderr, flush=True)
    staged = None
    if args.out is not None:  # validated (and refused) before the model is built
        from ._common import staged_output

        staged = staged_output(args.out, command="model", force=args.force)
    written = _plate(args, staged) if args.plate else _beam(args, staged)
    report_written(written, args.quiet)
    return 0
