"""Study kind ``sysid``: virtual laboratory -> MIMO ARX -> 36-state model, FRF comparison.

Figures 3-2, 4-3, 4-4 (and 5-3, 5-4): measured (H1 estimate from the band-limited
white-noise experiment on the disturbance patch) and identified frequency responses,
disturbance -> sensor 1 and -> sensor 4, with the true model's natural frequencies.
Figures of merit: resonance peaks of the identified model against the true ones,
validation fit % of every disturbance -> sensor channel (held-out data), feed-through
norm, stability, order. ``timeseries.npz`` holds the validation record of the
disturbance experiment (``y`` measured, ``y_model`` simulated); no faults are injected,
so ``residual`` and ``fault_active`` have zero columns.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import build
from .runner import Context, RunData, StudyOutput

__all__ = ["execute"]


def execute(sc, ctx: Context) -> StudyOutput:
    v = sc.primary
    s = v["settings"]
    bar = ctx.bar(total=3, desc=sc.name)
    try:
        ctx.stage("virtual lab + identification")
        idn = build.identified(s, ctx)
        bar.update()
        from .. import sysid
        res, ds, setup = idn.result, idn.dataset, idn.setup
        model = res.model
        info = res.info
        true_hz = [float(f) for f in ds.meta.get("natural_frequencies_hz", [])]
        band = ds.band_hz[1] if ds.band_hz else 600.0
        in_band = [f for f in true_hz if f <= band]
        ctx.stage("validation")
        exps = res.validation["experiments"]
        fit = np.asarray(res.validation["fit"], float)
        d_row = next((i for i, e in enumerate(exps) if e["excited"] in ("d", "all", "")), 0)
        d_fit = fit[d_row]
        reson = info.get("resonances", [])
        errs = [abs(r["error_pct"]) if r.get("error_pct") is not None else np.inf
                for r in reson]
        n_peaks = min(9, len(errs))
        metrics: dict[str, Any] = {
            "order": int(model.nstates),
            "arx_order": int(info.get("arx_order", 0)),
            "record_s_per_experiment": float(idn.seconds),
            "arx_orders_tried": list(idn.arx_orders),
            "rate_hz": float(1.0 / model.dt),
            "D_norm": float(np.linalg.norm(np.asarray(model.D), 2)),
            "stable": bool(np.max(np.abs(np.linalg.eigvals(np.asarray(model.A)))) < 1.0),
            "max_pole": float(np.max(np.abs(np.linalg.eigvals(np.asarray(model.A))))),
            "fit_d_to_y_pct": [float(x) for x in d_fit],
            "fit_d_to_y_min_pct": float(np.min(d_fit)),
            "fit_all_min_pct": float(np.nanmin(fit)),
            "fit_all_median_pct": float(np.nanmedian(fit)),
            "true_peaks_hz": [round(f, 3) for f in in_band[:9]],
            "identified_peaks_hz": [r.get("identified_hz") for r in reson[:9]],
            "peak_errors_pct": [r.get("error_pct") for r in reson[:9]],
            "peaks_within_2pct": int(sum(e <= 2.0 for e in errs[:n_peaks])),
            "peaks_3_to_9_within_2pct": int(sum(e <= 2.0 for e in errs[2:n_peaks])),
            "max_peak_error_modes_3_to_9_pct": float(max(errs[2:n_peaks])) if n_peaks > 2
            else None,
            "identification_time_s": float(info.get("time_total_s", 0.0)),
        }
        bar.update()
        ctx.stage("figures")
        figures = []
        from ..models import discretize

        models = {"identified (36 states)": model}
        if setup is not None:  # the virtual laboratory (not a user's dataset)
            models["true model (ZOH)"] = discretize(sysid.true_plant(setup), model.dt)
        for k in (1, 4):
            paths = sysid.frf_figure(ds, models,
                                     "d", f"y{k}", ctx.out / f"frf_d_y{k}", fmax=band,
                                     true_hz=in_band)
            figures += [(p, f"disturbance -> sensor {k}: measured (H1), identified and true "
                            "model (Figures 3-2 / 4-3 / 4-4)") for p in paths
                        if str(p).endswith(".png")]
        # validation record of the disturbance experiment
        e = ds.experiments[d_row]
        yh = sysid.simulate(model, e.u)
        n = e.y.shape[0]
        t = np.arange(n) * model.dt
        arrays = {
            "t": t, "mode": np.zeros(n, np.int64), "mode_codes": np.array([0]),
            "mode_names": ["none"], "residual": np.zeros((n, 0)),
            "threshold": np.zeros(0), "fault_active": np.zeros((n, 0), bool),
            "fault_names": np.zeros(0, dtype=str), "fault_bits": np.zeros(0, np.int64),
            "y": e.y, "y_model": yh, "u": e.u,
        }
        bar.update()
    finally:
        bar.close()
    run = RunData("main", arrays, metrics={}, design={"identification": _short(info)},
                  description="validation record of the disturbance experiment", plot=False)
    notes = [f"virtual laboratory: {ds.meta.get('preset')} beam, {ds.meta.get('n_modes')} modes, "
             f"{ds.meta.get('antialiasing')}, sensor noise {ds.meta.get('noise')}; "
             f"{len(ds.experiments)} experiments of {idn.seconds:g} s at {1 / model.dt:g} Hz"]
    return StudyOutput(runs=[run], metrics=metrics, figures=figures, notes=notes)


def _short(info: dict) -> dict:
    return {k: v for k, v in info.items() if k not in ("hsv", "resonances",
                                                        "identified_damping")}
