"""From a dataset to a 36-state discrete model (Ch. III-V identification chain), in named steps.

``identify`` = (decimation to the band of interest, :mod:`ftavc.sysid.rates`) -> MIMO
ARX with direct term on the estimation part of every experiment
(:func:`ftavc.sysid.fit_arx`, one factorisation for all candidate orders) -> block
observer realisation -> input-weighted balanced reduction to ``order`` states
(:func:`ftavc.sysid.weighted_balanced_reduction`, weight = the excitation spectrum)
-> weak low-band modes added and fixed-pole refit (:mod:`ftavc.sysid.modal`) ->
(back to the recording's rate) -> feed-through kept only when the held-out data
support it -> simulation fit on the held-out part. The ARX order is chosen by
validation fit of the *reduced* model (``select="fit"``, default) or by an information
criterion of the ARX fit (``"aic"``, ``"bic"``, ``"fpe"``); every candidate's numbers
are in the table.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np

from ..exceptions import ModelError
from ..models.signals import input_indices
from .arx import ArxFit, ArxModel, fit_arx, order_table
from .dataset import Dataset
from .lab import LabSetup, run_experiment, true_plant
from .modelfile import load_model, save_model, scenario_snippet
from .rates import decimate_dataset, decimation_factor, to_rate, with_band
from .reduction import excitation_weight, weighted_balanced_reduction
from .validation import compare_resonances, resonances, validate_model

__all__ = ["IdentificationResult", "identify", "load_model", "save_model", "scenario_snippet",
           "virtual_lab_model"]

FEEDTHROUGH = ("auto", "free", "zero")
D_TOLERANCE_PTS = 0.25  # held-out fit points D must gain to be kept (feedthrough="auto")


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
                "rate_hz": 1.0 / float(self.model.dt),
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
             arx_fit: ArxFit | None = None, progress: bool = False,
             decimate: int | str = "auto", feedthrough: str = "auto",
             oe: bool = True) -> IdentificationResult:
    """Identify a discrete state-space model of ``order`` states from ``data``.

    Parameters
    ----------
    data : Dataset
        Experiments exciting one input each, several at once (``excited = "all"``) or a
        mix; all inputs and outputs used.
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
        Band (Hz) searched for weak, lightly damped modes in the H1 estimates (per-input
        or MIMO, :func:`ftavc.sysid.modal.find_modes`); those the reduced model lacks are
        added as modal blocks (the main model then gets ``order - 2 k`` states, and its
        ``B, D, C`` are refitted, see ``refine``). ``None`` switches it off.
    refine : bool, optional
        Output-error refit of ``(B, D)`` and ``(C, D)`` for fixed poles
        (:func:`ftavc.sysid.modal.refine_io`). Default: only when modes were added.
    arx_fit : ArxFit, optional
        A factorisation from :func:`fit_arx` on ``data.split(1 - val_fraction)[0]``
        with ``na = nb = max(arx_orders)``, to reuse (only without decimation).
    progress : bool
        tqdm progress bars.
    decimate : "auto" or int
        Identify at ``rate / q`` and map the model back (:mod:`ftavc.sysid.rates`);
        ``"auto"``: ``q = floor(rate / (4 band_hi))`` (2 at 5 kHz with a 600 Hz band,
        1 at 2.5 kHz).
    feedthrough : {"auto", "free", "zero"}
        ``auto``: compare the held-out fit with the fitted ``D`` and with ``D = 0``
        (``C`` refitted) and keep ``D`` only when it gains at least
        ``D_TOLERANCE_PTS`` points (the data support it); ``free``: keep it; ``zero``:
        ``D = 0``.
    oe : bool
        Output-error refinement of the poles in ``low_band`` (variable projection by
        :func:`scipy.optimize.least_squares`, :func:`ftavc.sysid.oe.refine_low_poles`),
        and added modes that do not lower the held-out low-band error dropped (their
        states go back to the main model). Needs ``low_band``.

    A dataset without ``band_hz`` (a plain recording) gets the band of its inputs'
    spectrum (:func:`ftavc.sysid.rates.estimate_band`, recorded in ``info``).
    """
    _check_arguments(data, select, arx_orders, feedthrough)
    t0 = time.perf_counter()
    data = with_band(data)  # a plain recording: band from the input spectrum
    q = decimation_factor(data, decimate)
    if q > 1 and arx_fit is not None:
        raise ModelError("arx_fit cannot be reused with decimation (pass decimate=1)")
    kw = dict(order=order, arx_orders=arx_orders, select=select, val_fraction=val_fraction,
              weighted=weighted, method=method, solver=solver, low_band=low_band,
              refine=refine, arx_fit=arx_fit, progress=progress, oe=oe)
    if q == 1:
        res = _identify_at_rate(data, **kw)
        est, starts = _estimation(data, val_fraction)
        red, v, dinfo = _choose_feedthrough(res.model, None, data, starts, feedthrough,
                                            res.validation)
        res.info["decimation"] = 1
    else:
        res = _identify_at_rate(decimate_dataset(data, q), **kw)
        est, starts = _estimation(data, val_fraction)
        free = to_rate(res.model, q, data, starts, direct=True)
        zero = to_rate(res.model, q, data, starts, direct=False) if feedthrough != "free" \
            else None
        red, v, dinfo = _choose_feedthrough(free, zero, data, starts, feedthrough)
        res.info.update({"decimation": q, "identified_at_hz": data.rate_hz / q,
                         "val_fit_mean_at_identified_rate": float(
                             np.nanmean(res.validation["fit"]))})
    res.model = _labelled(red, data, order)
    res.validation = v
    res.info.update(_model_facts(res.model, data, est), feedthrough=dinfo,
                    band_hz=None if data.band_hz is None else list(data.band_hz),
                    band_hz_estimated=data.meta.get("band_hz_estimated") is not None,
                    time_total_s=time.perf_counter() - t0)
    return res


def _check_arguments(data, select, arx_orders, feedthrough) -> None:
    if not isinstance(data, Dataset):
        raise ModelError(f"data must be a Dataset, got {type(data).__name__}")
    if select not in ("fit", "aic", "bic", "fpe"):
        raise ModelError(f"select must be 'fit', 'aic', 'bic' or 'fpe', got {select!r}")
    if feedthrough not in FEEDTHROUGH:
        raise ModelError(f"feedthrough must be one of {FEEDTHROUGH}, got {feedthrough!r}")
    orders = sorted({int(o) for o in arx_orders})
    if not orders or orders[0] < 1:
        raise ModelError(f"arx_orders must be positive integers, got {arx_orders!r}")


def _estimation(data: Dataset, val_fraction: float) -> tuple[Dataset, list[int]]:
    est, _ = data.split(1 - val_fraction)
    return est, [e.n_samples for e in est.experiments]


def _identify_at_rate(data: Dataset, order, arx_orders, select, val_fraction, weighted, method,
                      solver, low_band, refine, arx_fit, progress, oe
                      ) -> IdentificationResult:
    """The chain at the data's own rate: ARX -> candidates -> best -> low modes / refit."""
    t0 = time.perf_counter()
    orders = sorted({int(o) for o in arx_orders})
    est, starts = _estimation(data, val_fraction)
    fit, orders = _arx_factorisation(est, orders, arx_fit, solver, progress)
    t_fit = time.perf_counter() - t0
    table = order_table(fit, orders)
    weight = _reduction_weight(data, weighted)
    low_modes: list[dict[str, Any]] = []
    if low_band is not None:
        from .modal import find_modes
        low_modes = find_modes(est, tuple(low_band))
    best = _best_candidate(table, fit, data, starts, order, weight, method, low_modes, select,
                           est, progress)
    row, red, rinfo, v = best
    oinfo: dict[str, Any] = {}
    if oe and low_band is not None:
        red, rinfo, v, oinfo = _oe_step(red, rinfo, row, data, starts, order, weight, method,
                                        low_modes, est, tuple(low_band))
    moved = bool(oinfo.get("modes"))
    do_refine = (bool(rinfo.get("modes", {}).get("added")) or moved) if refine is None \
        else bool(refine)
    if do_refine:
        from .modal import refine_io
        red, _ = refine_io(red, est)
        v = validate_model(red, data, starts)
        row["val_fit_mean_refined"] = float(np.nanmean(v["fit"]))
    info: dict[str, Any] = {
        "arx_order": row["model"].na, "arx_states": row["arx_states"], "select": select,
        "weighted": weight is not None, "method": method, "refined": do_refine,
        "solver": fit.info.get("solver"), "regressor_cond": fit.info.get("cond"),
        "estimation_rows": fit.n_rows, "hsv": rinfo["hsv"][: order + 10].tolist(),
        "time_arx_s": t_fit,
        "low_band_modes": [{k: x for k, x in m.items() if k != "pole"} for m in low_modes],
        "added_modes": rinfo.get("modes", {}).get("added", []),
        "oe": oinfo,
    }
    return IdentificationResult(red, row["model"], table, v, info, fit)


def _arx_factorisation(est: Dataset, orders: list[int], arx_fit: ArxFit | None, solver: str,
                       progress: bool) -> tuple[ArxFit, list[int]]:
    """One ARX least-squares factorisation at the largest candidate order (eq. 3-4).

    When the excitation is not persistently exciting for the largest order (an exactly
    band-limited multisine oversampled 4x is numerically rank deficient at order 20),
    the next lower candidate is tried; the error is raised only when none is.
    """
    while True:
        try:
            return _arx_at(est, orders, arx_fit, solver, progress), orders
        except ModelError as exc:
            if arx_fit is not None or len(orders) == 1 or "persistently" not in str(exc):
                raise
            orders = orders[:-1]


def _arx_at(est: Dataset, orders: list[int], arx_fit: ArxFit | None, solver: str,
            progress: bool) -> ArxFit:
    nmax = orders[-1]
    short = min(e.n_samples for e in est.experiments)
    if short <= nmax + 1:
        raise ModelError(f"records too short: the shortest estimation record has {short} "
                         f"samples, ARX order {nmax} needs more than {nmax + 1}")
    if arx_fit is None:
        return fit_arx(est, nmax, solver=solver, progress=progress)
    if arx_fit.model.na != nmax or arx_fit.model.nb != nmax:
        raise ModelError(f"arx_fit has orders ({arx_fit.model.na}, {arx_fit.model.nb}); "
                         f"max(arx_orders) is {nmax}")
    if arx_fit.n_rows != sum(e.n_samples - nmax for e in est.experiments):
        raise ModelError("arx_fit was not computed on this dataset's estimation part")
    return arx_fit


def _reduction_weight(data: Dataset, weighted: bool) -> control.StateSpace | None:
    """Input weight of the reduction: the excitation spectrum (``None``: unweighted)."""
    if not weighted:
        return None
    if data.band_hz is None:
        raise ModelError("dataset has no band_hz (excitation band): cannot weight the "
                         "reduction by the excitation spectrum; store band_hz = [f_lo, f_hi] "
                         "in the dataset, or pass weighted=False to identify() (the CLI "
                         "'ftavc identify' does that by itself for such a file, with a "
                         "note; its --unweighted option forces it)")
    if data.band_hz[1] < 0.999 * data.rate_hz / 2 or data.band_hz[0] > 0:
        filt_order = int(data.meta.get("excitation_filter_order", 8))
        return excitation_weight(data.band_hz, data.rate_hz, data.n_inputs, filt_order)
    return None


def _best_candidate(table, fit, data, starts, order, weight, method, low_modes, select, est,
                    progress):
    """Realise, reduce and validate every candidate ARX order; the best by ``select``.

    The orders are compared as plain ``order``-state reductions; the weak low-band
    modes (``low_modes``) are then added to the selected one only (one residue fit
    instead of one per candidate).
    """
    nmax = fit.model.na
    it = table
    if progress:
        from tqdm import tqdm
        it = tqdm(table, desc="realise, reduce, validate", unit="order")
    best = None
    for row in it:
        arx = fit.model if row["order"] == nmax else row["model"]
        row["model"] = ArxModel(arx.A, arx.B, data.dt, data.input_labels, data.output_labels,
                                arx.info)
        got = _candidate(row, data, starts, order, weight, method, [], est)
        if got is None:
            continue
        red, rinfo, v = got
        key = {"fit": -row["val_fit_mean"], "aic": row["aic"], "bic": row["bic"],
               "fpe": row["fpe"]}[select]
        if best is None or key < best[0]:
            best = (key, row, red, rinfo, v)
    if best is None:
        notes = "; ".join(f"n={r['order']}: {r.get('note', '?')}" for r in table)
        raise ModelError(f"no candidate ARX order gave a stable {order}-state model ({notes})")
    if low_modes:  # the weak low modes are added to the selected order only
        row = best[1]
        with_modes = _candidate(row, data, starts, order, weight, method, low_modes, est)
        if with_modes is not None:
            return (row, *with_modes)
    return best[1:]


def _oe_step(red, rinfo, row, data, starts, order, weight, method, low_modes, est, band):
    """Output-error refinement of the low-band poles; spurious added modes dropped.

    :func:`ftavc.sysid.oe.refine_low_poles` moves the poles; an *added* mode that it
    reports as spurious (no gain on the held-out low band) is removed from ``low_modes``
    and the candidate rebuilt (the main model gets its states back), then refined again.
    Returns the model, the reduction info, its validation and the refinement record.
    """
    from .oe import refine_low_poles

    out, oinfo = refine_low_poles(red, data, starts, band)
    added = [m for m in low_modes if round(m["f_hz"], 3) in row.get("added_modes_hz", [])]
    bad = [m for m in added if any(abs(f / m["f_hz"] - 1) < 0.02
                                   for f in oinfo.get("spurious_hz", []))]
    if bad:
        keep = [m for m in low_modes if m not in bad]
        got = _candidate(row, data, starts, order, weight, method, keep, est)
        if got is not None:
            red, rinfo, _ = got
            out, again = refine_low_poles(red, data, starts, band, prune=False)
            oinfo = {**again, "first_pass": oinfo,
                     "dropped_hz": [round(m["f_hz"], 3) for m in bad]}
    mp = float(np.abs(np.linalg.eigvals(np.asarray(out.A))).max())
    if mp >= 1:  # cannot happen with the bounds (zeta > 0); kept as a guard
        return red, rinfo, validate_model(red, data, starts), {**oinfo, "rejected": mp}
    return out, {**rinfo, "max_pole": mp}, validate_model(out, data, starts), oinfo


def _candidate(row, data, starts, order, weight, method, low_modes, est):
    """One ARX order: realisation (eq. 4-2), weighted reduction, low modes, validation."""
    ss = row["model"].statespace()
    rho = float(np.abs(np.linalg.eigvals(np.asarray(ss.A))).max())
    row.update(arx_states=ss.nstates, arx_max_pole=rho, val_fit_mean=None, val_fit_min=None)
    if rho >= 1:
        row["note"] = "ARX model unstable: skipped"
        return None
    if ss.nstates < order:
        row["note"] = f"ARX realisation has {ss.nstates} < {order} states: skipped"
        return None
    try:
        red, rinfo = _reduce_with_low_modes(ss, order, weight, method, low_modes, est, row)
    except ModelError as exc:
        row["note"] = f"reduction failed: {exc}"
        return None
    if not rinfo["stable"]:
        row["note"] = f"reduced model unstable (max |z| = {rinfo['max_pole']:.6f}): skipped"
        return None
    v = validate_model(red, data, starts)
    row["val_fit_mean"] = float(np.nanmean(v["fit"]))
    row["val_fit_min"] = float(np.nanmin(v["fit"]))
    return red, rinfo, v


def _reduce_with_low_modes(ss, order, weight, method, low_modes, est, row):
    """Reduce to ``order`` states, or to ``order - 2 k`` plus the ``k`` missing low modes."""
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
    return red, rinfo


def _choose_feedthrough(free, zero, data, starts, mode, v_free=None):
    """Keep ``D`` only when the held-out data support it (``feedthrough="auto"``).

    ``zero`` is the same model with ``D = 0`` and ``C`` refitted by output-error least
    squares on the estimation data (made here when ``None``). Returns the chosen model,
    its validation and a record of both fits.
    """
    from .modal import refine_io

    v_free = validate_model(free, data, starts) if v_free is None else v_free
    f_free = float(np.nanmedian(v_free["fit"]))
    rec: dict[str, Any] = {"mode": mode, "val_fit_median_with_D": f_free,
                           "D_norm_fitted": float(np.linalg.norm(np.asarray(free.D)))}
    if mode == "free":
        rec["kept"] = True
        return free, v_free, rec
    if zero is None:
        zero, _ = refine_io(free, data, starts, direct=False, fit_b=False)
    v_zero = validate_model(zero, data, starts)
    f_zero = float(np.nanmedian(v_zero["fit"]))
    keep = mode == "auto" and f_free >= f_zero + D_TOLERANCE_PTS
    rec.update(val_fit_median_without_D=f_zero, tolerance_pts=D_TOLERANCE_PTS, kept=keep)
    return (free, v_free, rec) if keep else (zero, v_zero, rec)


def _labelled(red: control.StateSpace, data: Dataset, order: int) -> control.StateSpace:
    return control.ss(red.A, red.B, red.C, red.D, data.dt, inputs=list(data.input_labels),
                      outputs=list(data.output_labels), name=f"identified{order}")


def _model_facts(model: control.StateSpace, data: Dataset, est: Dataset) -> dict[str, Any]:
    """Stability, feed-through size and share, resonances (against the truth if known)."""
    mp = float(np.abs(np.linalg.eigvals(np.asarray(model.A))).max())
    D = np.asarray(model.D)
    u = np.vstack([e.u for e in est.experiments])
    y = np.vstack([e.y for e in est.experiments])
    ystd = np.where(y.std(axis=0) > 0, y.std(axis=0), np.nan)
    info: dict[str, Any] = {
        "stable": mp < 1, "max_pole": mp, "D_norm": float(np.linalg.norm(D)),
        "D_rms_share": (np.std(u @ D.T, axis=0) / ystd).tolist(),
    }
    ftrue = data.meta.get("natural_frequencies_hz")
    fmax = data.band_hz[1] if data.band_hz else None
    if ftrue:
        nin = [f for f in ftrue if fmax is None or f <= fmax]
        info["resonances"] = compare_resonances(model, nin, fmax=fmax)
    f_id, z_id = resonances(model, fmax=fmax)
    info["identified_resonances_hz"] = f_id.tolist()
    info["identified_damping"] = z_id.tolist()
    return info


def _missing(red: control.StateSpace, modes: list[dict[str, Any]], tol: float = 0.03
             ) -> list[dict[str, Any]]:
    """Modes with no lightly damped pole of ``red`` within ``tol`` (relative)."""
    f, _ = resonances(red, zeta_max=0.25)
    return [m for m in modes if f.size == 0 or np.min(np.abs(f / m["f_hz"] - 1)) > tol]


def _subset(sys: control.StateSpace, pairs: Sequence[int]) -> control.StateSpace:
    ins = list(sys.input_labels)
    outs = list(sys.output_labels)
    ii = input_indices(sys, "d")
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
    ``pairs`` (original pair numbers in ``.name`` and the report). The fitted
    feed-through is kept (``feedthrough="free"``): the studies use the dissertation's
    ``D != 0`` model and its Beard-Jones feed-through path (eq. 3-14..3-16).

    Cost (one BLAS thread): ``quick=False`` records 60 s per experiment (7 x 150 000
    samples), tries ARX orders 12/16/20 and runs the low-band mode search, the
    output-error pole refinement and the refit (all nine peaks within 0.3 % on the six
    seeds measured in docs/sysid.md): about 8-14 s CPU on the shared 2-core machine
    (5 s with fixed poles).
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
        res = identify(ds, order=order, arx_orders=(10,), low_band=None, feedthrough="free")
    else:
        ds = run_experiment(seed=seed, duration=60.0, setup=setup)
        res = identify(ds, order=order, feedthrough="free")
    report = res.fit_table()
    report["pairs"] = [p + 1 for p in pairs]
    report["quick"] = bool(quick)
    return _subset(res.model, pairs), _subset(true_plant(setup), pairs), report
