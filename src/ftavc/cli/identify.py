"""``ftavc identify``: dataset -> MIMO ARX -> weighted balanced reduction -> model + report."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "identify", help="identify a discrete state-space model from a dataset",
        description="MIMO ARX with full cross-coupling and a direct term (batch least "
        "squares), block observer realisation, input-weighted balanced reduction to --order "
        "states. Writes model.npz/model.mat, fit.json (validation fit %% and VAF per channel, "
        "candidate orders with AIC/BIC/FPE, resonance peaks) and FRF figures "
        "(disturbance -> sensor 1 and -> sensor 4, as Figures 3-2/4-3/4-4).")
    p.add_argument("dataset", type=Path, help="dataset file (.npz, .csv or .mat)")
    p.add_argument("--order", type=int, default=36, help="states of the model (36)")
    p.add_argument("--arx-orders", type=int, nargs="+", default=[12, 16, 20],
                   help="candidate ARX orders (12 16 20)")
    p.add_argument("--select", default="fit", choices=["fit", "aic", "bic", "fpe"],
                   help="ARX order selection (validation fit of the reduced model)")
    p.add_argument("--method", default="truncate", choices=["truncate", "residualize"])
    p.add_argument("--unweighted", action="store_true",
                   help="plain balanced truncation (no excitation weighting)")
    p.add_argument("--low-band", type=float, nargs=2, metavar=("F_LO", "F_HI"),
                   default=[3.0, 70.0],
                   help="band (Hz) searched for weak modes missing from the reduced model; "
                   "found ones are added as modal blocks (default 3 70; see docs/sysid.md)")
    p.add_argument("--no-low-band", action="store_true",
                   help="skip the low-band mode search (faster; 6.5/26 Hz modes missing)")
    p.add_argument("--val-fraction", type=float, default=0.3, help="held-out tail fraction")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..sysid import frf_figure, identify, load_dataset, save_model, true_plant
    from ..sysid.lab import LabSetup

    ds = load_dataset(args.dataset)
    print(ds.summary())
    res = identify(ds, order=args.order, arx_orders=args.arx_orders, select=args.select,
                   val_fraction=args.val_fraction, weighted=not args.unweighted,
                   method=args.method, low_band=None if args.no_low_band else tuple(args.low_band),
                   progress=not args.no_progress)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    table = res.fit_table()
    written = save_model(res.model, out / "model", {"arx_order": res.arx.na})
    (out / "fit.json").write_text(json.dumps(table, indent=2, default=str))
    written.append(out / "fit.json")
    if not args.no_figures:
        models = {f"identified ({res.model.nstates} states)": res.model}
        if ds.meta.get("source") == "ftavc virtual laboratory":
            from ..models import discretize
            setup = LabSetup(n_modes=int(ds.meta.get("n_modes", 30)), rate_hz=ds.rate_hz)
            models["true (discretised)"] = discretize(true_plant(setup), ds.dt)
        d = next((lab for lab in ds.input_labels if lab.startswith("d")), ds.input_labels[0])
        ftrue = ds.meta.get("natural_frequencies_hz", [])
        for y in [ds.output_labels[0], ds.output_labels[min(3, ds.n_outputs - 1)]]:
            written += frf_figure(ds, models, d, y, out / f"frf_{d}_{y}", true_hz=ftrue)
    print(f"model: {res.model.nstates} states, ARX order {res.arx.na}, stable "
          f"{table['stable']}, ||D|| = {table['D_norm']:.3g}")
    for e in table["validation"]:
        fits = " ".join(f"{k}:{v:5.1f}" for k, v in e["fit_pct"].items())
        print(f"  validation fit % ({e['excited'] or '-':>3} excited): {fits}")
    if "resonances" in table:
        print("  resonances (true -> identified, Hz):")
        for r in table["resonances"]:
            if not r["matched"]:
                print(f"    {r['true_hz']:8.2f} -> not in the model")
                continue
            ident = f"{r['identified_hz']:8.2f}"
            err = f" ({r['error_pct']:+.2f} %)"
            print(f"    {r['true_hz']:8.2f} -> {ident}{err}")
    else:
        print("  identified resonances (Hz): " + ", ".join(
            f"{f:.1f}" for f in table["identified_resonances_hz"]))
    for p in written:
        print(f"wrote {p}")
    return 0
