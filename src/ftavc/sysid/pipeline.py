"""From a dataset to a 36-state discrete model with ``D != 0`` (Ch. III-V identification chain).

``identify`` = MIMO ARX with direct term on the estimation part of every experiment
(:func:`ftavc.sysid.fit_arx`, one factorisation for all candidate orders) -> block
observer realisation -> input-weighted balanced reduction to ``order`` states
(:func:`ftavc.sysid.weighted_balanced_reduction`, weight = the excitation spectrum)
-> simulation fit on the held-out part. The ARX order is chosen by validation fit of
the *reduced* model (``select="fit"``, default) or by an information criterion of the
ARX fit (``"aic"``, ``"bic"``, ``"fpe"``); every candidate's numbers are in the table.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import control
import numpy as np
import scipy.io

from .._validation import is_discrete
from ..exceptions import ModelError
from .arx import ArxFit, ArxModel, fit_arx, order_table
from .dataset import Dataset
from .lab import LabSetup, run_experiment, true_plant
from .reduction import excitation_weight, weighted_balanced_reduction
from .validation import compare_resonances, resonances, validate_model

__all__ = ["IdentificationResult", "identify", "save_model", "virtual_lab_model"]


@dataclass
class IdentificationResult:
    """Identified model and everything measured on the way."""

    model: control.StateSpace
    arx: ArxModel
    table: list[dict[str, Any]]
    validation: dict[str, Any]
    info: dict[str, Any] = field(default_factory=dict)
    arx_fit: ArxFit | None = None  # the factorisation (reusable: ``identify(arx_fit=...)``)

    def fit_table(self) -> dict[str, Any]:
        """JSON-ready summary: per-experiment, per-channel fit % and VAF, orders, peaks."""
        exps = []
        for e in self.validation["experiments"]:
            exps.append({"excited": e["excited"],
                         "fit_pct": dict(zip(self.model.output_labels, _r(e["fit"]))),
                         "vaf_pct": dict(zip(self.model.output_labels, _r(e["vaf"])))})
        rows = [{k: (_r(v) if isinstance(v, float | np.floating) else v)
                 for k, v in r.items() if k != "model"} for r in self.table]
        return {"order": self.model.nstates, "arx_order": self.arx.na,
                "dt": float(self.model.dt), "validation": exps, "candidates": rows,
                **{k: v for k, v in self.info.items() if k not in ("hsv",)}}


def _r(v, nd: int = 3):
    if np.ndim(v) == 0:
        v = float(v)
        return round(v, nd) if np.isfinite(v) else None
    return [_r(x, nd) for x in np.asarray(v).ravel()]


def identify(data: Dataset, order: int = 36, arx_orders: Sequence[int] = (12, 16, 20),
             select: str = "fit", val_fraction: float = 0.3, weighted: bool = True,
             method: str = "truncate", solver: str = "auto",
             low_band: tuple[float, float] | None = (3.0, 70.0), refine: bool | None = None,
             arx_fit: ArxFit | None = None, progress: bool = False) -> IdentificationResult:
    """Identify a discrete state-space model of ``order`` states from ``data``.

    Parameters
    ----------
    data : Dataset
        Experiments (each usually excites one input); all inputs and outputs used.
    order : int
        States of the final model (36, as in the dissertation).
    arx_orders : sequence of int
        Candidate ARX orders ``n`` (``na = nb = n``; realisation has ``ny n`` states).
    select : {"fit", "aic", "bic", "fpe"}
        ``fit``: best mean validation fit of the reduced model; otherwise the ARX
        order minimising that criterion.
    val_fraction : float
        Tail fraction of every experiment held out for validation.
    weighted : bool
        Weight the reduction by the excitation spectrum (``data.band_hz``); ``False``
        is plain balanced truncation (kept for comparison: it fails on this problem).
    method : {"truncate", "residualize"}
    solver : passed to :func:`fit_arx`.
    low_band : (f_lo, f_hi) or None
        Band (Hz) searched for weak, lightly damped modes in the H1 estimates
        (:func:`ftavc.sysid.modal.find_modes`); those the reduced model lacks are added
        as modal blocks (the main model then gets ``order - 2 k`` states, and its
        ``B, D, C`` are refitted, see ``refine``). Default ``(3, 70)``: recovers the
        6.5 / 26 / 58.6 Hz modes of the laboratory beam. ``None`` switches it off
        (faster; the 6.5 and 26 Hz modes are then missing): see ``docs/sysid.md``.
    refine : bool, optional
        Output-error refit of ``(B, D)`` and ``(C, D)`` of the selected model for fixed
        poles (:func:`ftavc.sysid.modal.refine_io`) on the estimation data. Default
        (``None``): only when modes were added by ``low_band`` (there the main model has
        fewer states and the refit recovers the fit, poles unchanged).
    arx_fit : ArxFit, optional
        A factorisation from :func:`fit_arx` on ``data.split(1 - val_fraction)[0]``
        with ``na = nb = max(arx_orders)``, to reuse (e.g. to compare reductions).
    progress : bool
        tqdm progress bars.
    """
    if not isinstance(data, Dataset):
        raise ModelError(f"data must be a Dataset, got {type(data).__name__}")
    if select not in ("fit", "aic", "bic", "fpe"):
        raise ModelError(f"select must be 'fit', 'aic', 'bic' or 'fpe', got {select!r}")
    orders = sorted({int(o) for o in arx_orders})
    if not orders or orders[0] < 1:
        raise ModelError(f"arx_orders must be positive integers, got {arx_orders!r}")
    nu = data.n_inputs
    t0 = time.perf_counter()
    est, val = data.split(1 - val_fraction)
    nmax = orders[-1]
    short = min(e.n_samples for e in est.experiments)
    if short <= nmax + 1:
        raise ModelError(f"records too short: the shortest estimation record has {short} "
                         f"samples, ARX order {nmax} needs more than {nmax + 1}")
    if arx_fit is not None:
        if arx_fit.model.na != nmax or arx_fit.model.nb != nmax:
            raise ModelError(f"arx_fit has orders ({arx_fit.model.na}, {arx_fit.model.nb}); "
                             f"max(arx_orders) is {nmax}")
        if arx_fit.n_rows != sum(e.n_samples - nmax for e in est.experiments):
            raise ModelError("arx_fit was not computed on this dataset's estimation part")
        fit = arx_fit
    else:
        fit = fit_arx(est, nmax, solver=solver, progress=progress)
    t_fit = time.perf_counter() - t0
    table = order_table(fit, orders)
    weight = None
    if weighted:
        if data.band_hz is None:
            raise ModelError("dataset has no band_hz: cannot weight the reduction by the "
                             "excitation spectrum (set band_hz or use weighted=False)")
        if data.band_hz[1] < 0.999 * data.rate_hz / 2 or data.band_hz[0] > 0:
            filt_order = int(data.meta.get("excitation_filter_order", 8))
            weight = excitation_weight(data.band_hz, data.rate_hz, nu, filt_order)
    starts = [e.n_samples for e in est.experiments]
    low_modes: list[dict[str, Any]] = []
    if low_band is not None:
        from .modal import find_modes
        low_modes = find_modes(est, tuple(low_band))
    it = table
    if progress:
        from tqdm import tqdm
        it = tqdm(table, desc="realise, reduce, validate", unit="order")
    best = None
    for row in it:
        n = row["order"]
        arx = fit.model if n == nmax else row["model"]
        arx = ArxModel(arx.A, arx.B, data.dt, data.input_labels, data.output_labels, arx.info)
        row["model"] = arx
        ss = arx.statespace()
        rho = float(np.abs(np.linalg.eigvals(np.asarray(ss.A))).max())
        row["arx_states"] = ss.nstates
        row["arx_max_pole"] = rho
        row["arx_val_fit_mean"] = None
        row["val_fit_mean"] = row["val_fit_min"] = None
        if rho >= 1:
            row["note"] = "ARX model unstable: skipped"
            continue
        row["arx_val_fit_mean"] = float(np.nanmean(validate_model(ss, data, starts)["fit"]))
        if ss.nstates < order:
            row["note"] = f"ARX realisation has {ss.nstates} < {order} states: skipped"
            continue
        try:
            red, rinfo = weighted_balanced_reduction(ss, order, weight, method=method)
            missing = _missing(red, low_modes)
            main = red
            while missing and order - 2 * len(missing) >= 1:
                # a smaller main model may lose further modes of the low band: add those too
                main, rinfo = weighted_balanced_reduction(ss, order - 2 * len(missing), weight,
                                                          method=method)
                more = _missing(main, [m for m in low_modes if m not in missing])
                if not more or order - 2 * (len(missing) + len(more)) < 1:
                    break
                missing = sorted(missing + more, key=lambda m: m["f_hz"])
            row["added_modes_hz"] = [round(m["f_hz"], 3) for m in missing]
            if missing and main is not red:
                from .modal import add_modes
                red, minfo = add_modes(main, missing, est)
                mp = float(np.abs(np.linalg.eigvals(np.asarray(red.A))).max())
                rinfo = {**rinfo, "stable": mp < 1, "max_pole": mp, "modes": minfo}
        except ModelError as exc:
            row["note"] = f"reduction failed: {exc}"
            continue
        if not rinfo["stable"]:
            row["note"] = f"reduced model unstable (max |z| = {rinfo['max_pole']:.6f}): skipped"
            continue
        v = validate_model(red, data, starts)
        row["val_fit_mean"] = float(np.nanmean(v["fit"]))
        row["val_fit_min"] = float(np.nanmin(v["fit"]))
        key = {"fit": -row["val_fit_mean"], "aic": row["aic"], "bic": row["bic"],
               "fpe": row["fpe"]}[select]
        if best is None or key < best[0]:
            best = (key, row, red, rinfo, v)
    if best is None:
        notes = "; ".join(f"n={r['order']}: {r.get('note', '?')}" for r in table)
        raise ModelError(f"no candidate ARX order gave a stable {order}-state model ({notes})")
    _, row, red, rinfo, v = best
    arx = row["model"]
    do_refine = bool(rinfo.get("modes", {}).get("added")) if refine is None else bool(refine)
    if do_refine:
        from .modal import refine_io
        red, _ = refine_io(red, est)
        v = validate_model(red, data, starts)
        row["val_fit_mean_refined"] = float(np.nanmean(v["fit"]))
    red = control.ss(red.A, red.B, red.C, red.D, data.dt, inputs=list(data.input_labels),
                     outputs=list(data.output_labels), name=f"identified{order}")
    info: dict[str, Any] = {
        "arx_order": arx.na, "arx_states": row["arx_states"], "select": select,
        "weighted": weight is not None, "method": method, "refined": do_refine,
        "solver": fit.info.get("solver"), "regressor_cond": fit.info.get("cond"),
        "estimation_rows": fit.n_rows, "stable": bool(rinfo["stable"]),
        "max_pole": rinfo["max_pole"], "D_norm": float(np.linalg.norm(np.asarray(red.D))),
        "hsv": rinfo["hsv"][: order + 10].tolist(), "time_arx_s": t_fit,
        "low_band_modes": [{k: v for k, v in m.items() if k != "pole"} for m in low_modes],
        "added_modes": rinfo.get("modes", {}).get("added", []),
        "time_total_s": time.perf_counter() - t0,
    }
    ftrue = data.meta.get("natural_frequencies_hz")
    fmax = data.band_hz[1] if data.band_hz else None
    if ftrue:
        nin = [f for f in ftrue if fmax is None or f <= fmax]
        info["resonances"] = compare_resonances(red, nin, fmax=fmax)
    f_id, z_id = resonances(red, fmax=fmax)
    info["identified_resonances_hz"] = f_id.tolist()
    info["identified_damping"] = z_id.tolist()
    return IdentificationResult(red, arx, table, v, info, fit)


def _missing(red: control.StateSpace, modes: list[dict[str, Any]], tol: float = 0.03
             ) -> list[dict[str, Any]]:
    """Modes with no lightly damped pole of ``red`` within ``tol`` (relative)."""
    f, _ = resonances(red, zeta_max=0.25)
    return [m for m in modes if f.size == 0 or np.min(np.abs(f / m["f_hz"] - 1)) > tol]


def save_model(sys: control.StateSpace, path: str | Path, info: dict[str, Any] | None = None
               ) -> list[Path]:
    """Write ``sys`` as ``<path>.npz`` and ``<path>.mat`` (A, B, C, D, dt, labels)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    dt = float(sys.dt) if is_discrete(sys) else 0.0
    head = json.dumps({"input_labels": list(sys.input_labels),
                       "output_labels": list(sys.output_labels), "dt": dt,
                       "info": info or {}}, default=str)
    p1 = path.with_suffix(".npz")
    np.savez(p1, A=A, B=B, C=C, D=D, dt=dt, header=head)
    p2 = path.with_suffix(".mat")
    scipy.io.savemat(p2, {"A": A, "B": B, "C": C, "D": D, "dt": dt,
                          "input_labels": np.array(list(sys.input_labels), dtype=object),
                          "output_labels": np.array(list(sys.output_labels), dtype=object),
                          "header": head})
    return [p1, p2]


def _subset(sys: control.StateSpace, pairs: Sequence[int]) -> control.StateSpace:
    ins = list(sys.input_labels)
    outs = list(sys.output_labels)
    ii = [i for i, lab in enumerate(ins) if lab.startswith("d")]
    ii += [ins.index(f"u{p + 1}") for p in pairs]
    oo = [outs.index(f"y{p + 1}") for p in pairs]
    nd = len(ii) - len(pairs)
    in_labels = [ins[i] for i in ii[:nd]] + [f"u{k + 1}" for k in range(len(pairs))]
    out_labels = [f"y{k + 1}" for k in range(len(pairs))]
    B = np.asarray(sys.B)[:, ii]
    C = np.asarray(sys.C)[oo]
    D = np.asarray(sys.D)[np.ix_(oo, ii)]
    return control.ss(sys.A, B, C, D, sys.dt, inputs=in_labels, outputs=out_labels,
                      states=list(sys.state_labels),
                      name=f"{sys.name}_pairs{'_'.join(str(p + 1) for p in pairs)}")


def virtual_lab_model(pairs: Sequence[int] = (0, 2, 4), order: int = 36, seed: int = 0,
                      quick: bool = False, rate_hz: float = 2500.0
                      ) -> tuple[control.StateSpace, control.StateSpace, dict[str, Any]]:
    """The "experimental" model for the studies: identify the virtual lab, keep some pairs.

    Runs the six-pair virtual laboratory (:func:`ftavc.sysid.run_experiment`, 1 % sensor
    noise), identifies a ``order``-state discrete model of all 7 inputs x 6 outputs
    (:func:`identify`), and restricts it to the disturbance and the pairs ``pairs``
    (0-based; the dissertation's 3x3 subset at ~0.25/0.54/0.87 m is ``(0, 2, 4)``).
    The kept channels are relabelled ``d, u1..uk`` / ``y1..yk`` in the order of
    ``pairs`` (original pair numbers in ``.name`` and the report).

    Cost (one BLAS thread): ``quick=False`` records 60 s per experiment (7 x 150 000
    samples), tries ARX orders 12/16/20 and runs the low-band mode search and refit
    (all nine peaks within 2 %): about 7 s on the shared 2-core machine.
    ``quick=True`` records 6 s per experiment, ARX order 10, no order search, no
    low-band search: about 0.5 s, for CI (disturbance paths still fit 94-97 %, but the
    6.5/26 Hz modes are missing and the 58.6 Hz mode is 3 % off).

    Returns
    -------
    model : StateSpace
        Identified discrete model (``dt = 1/rate_hz``), ``order`` states, ``D != 0``.
    plant : StateSpace
        True continuous plant (30-mode beam + anti-aliasing filters), same channels.
    report : dict
        :meth:`IdentificationResult.fit_table` of the full 6-pair identification.
    """
    pairs = [int(p) for p in pairs]
    if not pairs or min(pairs) < 0 or max(pairs) > 5 or len(set(pairs)) != len(pairs):
        raise ModelError(f"pairs must be distinct indices 0..5, got {pairs}")
    setup = LabSetup(rate_hz=rate_hz)
    if quick:
        ds = run_experiment(seed=seed, duration=6.0, setup=setup)
        res = identify(ds, order=order, arx_orders=(10,), low_band=None)
    else:
        ds = run_experiment(seed=seed, duration=60.0, setup=setup)
        res = identify(ds, order=order)
    report = res.fit_table()
    report["pairs"] = [p + 1 for p in pairs]
    report["quick"] = bool(quick)
    return _subset(res.model, pairs), _subset(true_plant(setup), pairs), report
