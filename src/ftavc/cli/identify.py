"""``ftavc identify``: dataset -> MIMO ARX -> weighted balanced reduction -> model + report."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from ._common import add_output_flags, report_written, staged_output, tty_progress

DEFAULT_LOW_BAND = [3.0, 70.0]
"""``--low-band`` default (Hz), as ``ftavc.sysid.identify``'s ``low_band``."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "identify", help="identify a discrete state-space model from a dataset",
        description="MIMO ARX with full cross-coupling and a direct term (batch least "
        "squares), block observer realisation, input-weighted balanced reduction to --order "
        "states, weak low-band modes added, feed-through kept where the held-out data "
        "support it. Any excitation: one input at a time or all at once (MIMO H1). Writes "
        "model.npz/model.mat (load with ftavc.sysid.load_model), scenario-snippet.toml (the "
        "[plant] lines that make a study use the model), fit.json (validation fit % and "
        "VAF per channel, candidate orders with AIC/BIC/FPE, resonance peaks) and FRF "
        "figures on a log frequency axis (disturbance -> sensor 1 and -> sensor 4, as "
        "Figures 3-2/4-3/4-4).")
    p.add_argument("dataset", type=Path,
                   help="dataset file (.npz, .mat, .csv, .h5/.hdf5): ftavc's own or a plain "
                   "recording with u (N x nu), y (N x ny) and rate_hz / fs / dt "
                   "(see docs/sysid.md)")
    p.add_argument("--order", type=int, default=36, help="states of the model (36)")
    p.add_argument("--arx-orders", type=int, nargs="+", default=[12, 16, 20],
                   help="candidate ARX orders (12 16 20)")
    p.add_argument("--select", default="fit", choices=["fit", "aic", "bic", "fpe"],
                   help="ARX order selection (validation fit of the reduced model)")
    p.add_argument("--method", default="truncate", choices=["truncate", "residualize"],
                   help="balanced reduction: truncate the weakly excited states (default) "
                   "or residualise them (keeps the static gain, changes D)")
    p.add_argument("--decimate", default="auto",
                   help="identify at rate/Q and map the model back: 'auto' (Q = floor(rate "
                   "/ (4 x band edge)): 2 at 5 kHz with a 600 Hz band, 1 at 2.5 kHz) or an "
                   "integer Q (1 = off)")
    p.add_argument("--feedthrough", default="auto", choices=["auto", "free", "zero"],
                   help="D: 'auto' keeps it only if it improves the held-out fit by >= 0.25 "
                   "points; 'free' always keeps the fitted D; 'zero' forces D = 0")
    p.add_argument("--unweighted", action="store_true",
                   help="plain balanced truncation (no excitation weighting)")
    p.add_argument("--low-band", type=float, nargs=2, metavar=("F_LO", "F_HI"),
                   default=list(DEFAULT_LOW_BAND),
                   help="band (Hz) searched for weak modes missing from the reduced model; "
                   "found ones are added as modal blocks (default 3 70; see docs/sysid.md)")
    p.add_argument("--no-low-band", action="store_true",
                   help="skip the low-band mode search (faster; 6.5/26 Hz modes missing)")
    p.add_argument("--val-fraction", type=float, default=0.3, help="held-out tail fraction")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--no-figures", action="store_true",
                   help="skip the FRF figures (faster; the model and fit.json are the same)")
    p.add_argument("--linear-frequency", action="store_true",
                   help="FRF figures on a linear frequency axis (default: logarithmic)")
    add_output_flags(p)
    p.set_defaults(func=run)


def _decimate(value: str) -> int | str:
    from ..exceptions import InputError

    if value == "auto":
        return value
    try:
        q = int(value)
    except ValueError:
        raise InputError(f"--decimate = {value!r}: must be 'auto' or a positive integer"
                         ) from None
    if q < 1:
        raise InputError(f"--decimate = {q}: must be 'auto' or a positive integer")
    return q


def _check(args: argparse.Namespace) -> None:
    from ..exceptions import InputError

    if args.order < 1:
        raise InputError(f"--order = {args.order}: must be a positive integer")
    if min(args.arx_orders) < 1:
        raise InputError(f"--arx-orders {args.arx_orders}: must be positive integers")
    if not 0 < args.val_fraction < 1:
        raise InputError(f"--val-fraction = {args.val_fraction}: must lie in (0, 1)")
    if not args.no_low_band:
        lo, hi = args.low_band
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
            raise InputError(f"--low-band {lo:g} {hi:g}: give finite F_LO < F_HI, both >= 0 Hz")


def _check_orders(args: argparse.Namespace, n_outputs: int, rate_hz: float) -> None:
    """Refuse before the fit an --order no candidate ARX realisation can reach (na x ny),
    and a --low-band above the dataset's Nyquist frequency."""
    from ..exceptions import InputError

    nyquist = rate_hz / 2
    if (not args.no_low_band and list(args.low_band) != DEFAULT_LOW_BAND
            and args.low_band[1] > nyquist):  # the default is left to the library
        raise InputError(f"--low-band {args.low_band[0]:g} {args.low_band[1]:g}: F_HI must not "
                         f"exceed the dataset's Nyquist frequency {nyquist:g} Hz")
    reach = max(args.arx_orders) * n_outputs
    if args.order > reach:
        need = -(-args.order // n_outputs)
        raise InputError(f"--order = {args.order}: the ARX realisation of a dataset with "
                         f"{n_outputs} output(s) has ARX order x {n_outputs} states, at most "
                         f"{reach} with --arx-orders {' '.join(map(str, args.arx_orders))}; "
                         f"give --order <= {reach} or an ARX order >= {need}")


def run(args: argparse.Namespace) -> int:
    from ..sysid import identify, load_dataset

    _check(args)
    decimate = _decimate(str(args.decimate))
    staged = staged_output(args.out, command="identify", force=args.force)  # before the fit
    ds = load_dataset(args.dataset)
    print(ds.summary())
    _check_orders(args, ds.n_outputs, ds.rate_hz)
    weighted = not args.unweighted
    if weighted and ds.band_hz is None:  # a plain lab recording: no excitation band stored
        weighted = False
        print("note: the dataset has no band_hz (excitation band), so the reduction is not "
              "weighted by the excitation spectrum (as --unweighted); store band_hz = "
              "[f_lo, f_hi] in the file to weight it")
    res = identify(ds, order=args.order, arx_orders=args.arx_orders, select=args.select,
                   val_fraction=args.val_fraction, weighted=weighted,
                   method=args.method, low_band=None if args.no_low_band else tuple(args.low_band),
                   progress=tty_progress(args), decimate=decimate,
                   feedthrough=args.feedthrough)
    with staged:
        table, written = _write(args, ds, res, staged)
    _print_summary(table)
    report_written([staged.final_path(p) for p in written], args.quiet)
    return 0


def _write(args: argparse.Namespace, ds, res, staged) -> tuple[dict, list[Path]]:
    """Every output file, into the staging directory (published when complete)."""
    from ..sysid import save_model, scenario_snippet

    out = staged.path
    table = res.fit_table()
    written = save_model(res.model, out / "model", {"arx_order": res.arx.na,
                                                    "dataset": str(args.dataset)})
    (out / "fit.json").write_text(json.dumps(table, indent=2, default=str))
    written.append(out / "fit.json")
    snippet = out / "scenario-snippet.toml"
    snippet.write_text(scenario_snippet((staged.final / "model.npz").resolve(), res.model,
                                        dataset=Path(args.dataset).resolve()))
    written.append(snippet)
    if not args.no_figures:
        written += _figures(ds, res, out, log=not args.linear_frequency)
    return table, written


def _figures(ds, res, out: Path, log: bool = True) -> list[Path]:
    """Measured (H1, per-input or MIMO) vs identified (and true, for the virtual lab) FRFs."""
    from ..sysid import frf_figure, true_plant
    from ..sysid.lab import LabSetup

    models = {f"identified ({res.model.nstates} states)": res.model}
    if ds.meta.get("source") == "ftavc virtual laboratory":
        from ..models import discretize
        setup = LabSetup(n_modes=int(ds.meta.get("n_modes", 30)), rate_hz=ds.rate_hz)
        models["true (discretised)"] = discretize(true_plant(setup), ds.dt)
    labels = list(ds.input_labels)
    d = "d" if "d" in labels else labels[0]
    ftrue = ds.meta.get("natural_frequencies_hz", [])
    written: list[Path] = []
    for y in dict.fromkeys([ds.output_labels[0], ds.output_labels[min(3, ds.n_outputs - 1)]]):
        written += frf_figure(ds, models, d, y, out / f"frf_{d}_{y}", true_hz=ftrue, log=log)
    return written


def _print_summary(table: dict) -> None:
    ft = table.get("feedthrough", {})
    dnote = "kept" if ft.get("kept", True) else "dropped: the held-out data do not support it"
    dec = table.get("decimation", 1)
    print(f"model: {table['order']} states at {table['rate_hz']:g} Hz, ARX order "
          f"{table['arx_order']}" + (f" (identified at {table['identified_at_hz']:g} Hz, "
                                     f"decimated by {dec})" if dec > 1 else "")
          + f", stable {table['stable']}, ||D|| = {table['D_norm']:.3g} ({dnote})")
    for e in table["validation"]:
        fits = " ".join(f"{k}:{v:5.1f}" for k, v in e["fit_pct"].items())
        print(f"  validation fit % ({e['excited'] or '-':>3} excited): {fits}")
    if "resonances" in table:
        print("  resonances (true -> identified, Hz):")
        for r in table["resonances"]:
            if not r["matched"]:
                print(f"    {r['true_hz']:8.2f} -> not in the model")
                continue
            print(f"    {r['true_hz']:8.2f} -> {r['identified_hz']:8.2f} "
                  f"({r['error_pct']:+.2f} %)")
    else:
        print("  identified resonances (Hz): " + ", ".join(
            f"{f:.1f}" for f in table["identified_resonances_hz"]))
