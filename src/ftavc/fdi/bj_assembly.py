"""Beard-Jones design, last steps: the residual filter (eq. 3-7 / 4-3), the monitor (projected
residuals eq. 3-13, or ``mu_hat`` of the appended fault states eq. 3-16) and the design record.

The steps read the working record ``_Job`` of :mod:`ftavc.fdi.bj_design`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import control
import numpy as np

from ._linalg import stability_margin
from .bj_order import realization_error, to_model, working_realization
from .bj_records import BeardJonesFilter

REALIZATION_TOL = 1e-6
"""Detection order > 1: the filter is realised in the model's state coordinates when its
fault -> monitor transfer verifies to this relative error (raw and balanced models: ~2e-10),
otherwise in the design's staircase basis if that verifies better (an orthogonally mixed
52-state anti-aliased beam: 1.0 in its coordinates, 1.6e-4 in the staircase basis). A clear
gap, so the choice does not flip with rounding."""

if TYPE_CHECKING:  # pragma: no cover
    from .bj_design import _Job


def _monitor_rows(job: _Job, P_res: np.ndarray, Cfilt: np.ndarray, Dfilt: np.ndarray,
                  T_r: np.ndarray | None = None):
    """Monitored signals: projected residual in fault units (eq. 3-13), or the fault-state
    estimate ``mu_hat`` scaled to fault units for appended faults (eq. 3-16)."""
    mon_idx = [i for i, f in enumerate(job.flist) if f.monitored]
    orders = job.rep.detection_orders
    Cm = np.zeros((len(mon_idx), job.n))
    Dm = np.zeros((len(mon_idx), Dfilt.shape[1]))
    for row, i in enumerate(mon_idx):
        f = job.flist[i]
        if f.augmented:
            d_i = job.delta[int(sum(orders[:i]))]
            a = f.alpha
            c = (1.0 - d_i) / (a - d_i) if job.discrete else d_i / (d_i - a)
            if T_r is None:
                Cm[row, f.mu_state] = c
            else:  # mu_hat = e_mu^T x_hat = e_mu^T T_r x_r
                Cm[row] = c * T_r[f.mu_state]
        else:
            Cm[row] = P_res[i] @ Cfilt
            Dm[row] = P_res[i] @ Dfilt
    return mon_idx, Cm, Dm


def _realization(job: _Job, G: np.ndarray, Lp: np.ndarray, basis: str):
    """``(G, B_u, B_y, C, state labels, T_r)`` of the residual filter in the model's state
    coordinates (``T_r = None``) or in the design's staircase basis (detection order > 1,
    :func:`ftavc.fdi.bj_order.working_realization`, ``x_hat = T_r x_r``)."""
    mdl = job.mdl
    if basis == "model":
        return (G, mdl.Bk - Lp @ mdl.Dk, Lp, -mdl.C,
                [f"xhat_{lab}" for lab in mdl.state_labels], None)
    G_r, L_r, C_r, T_r, Ti_r = working_realization(job)
    return (G_r, Ti_r @ mdl.Bk - L_r @ mdl.Dk, L_r, -C_r,
            [f"xhat_w{j + 1}" for j in range(job.n)], T_r)


def _assemble(job: _Job) -> BeardJonesFilter:
    """Step 6: the residual filter (eq. 3-7 / 4-3), the monitor and the design model."""
    mdl, lay, p, k = job.mdl, job.lay, job.p, job.k
    G, Lp = job.checks["G"], job.checks["Lp"]
    names_all = job.rep.fault_names
    P_res = np.diag(1.0 / job.steady) @ job.CFp  # in balanced coords CF is coordinate-free
    Dfilt = np.hstack([-mdl.Dk, np.eye(p)])
    G, Bf, Bfilt_y, Cfilt, states, T_r = _realization(job, G, Lp, "model")
    mon_idx, Cm, Dm = _monitor_rows(job, P_res, Cfilt, Dfilt, T_r)
    if "T" in job.work:  # detection order > 1: the model's coordinates unless they fail
        err_m = realization_error(job, G, Bfilt_y, Cm, Dm)
        err_s = None
        if not err_m <= REALIZATION_TOL:
            alt = _realization(job, G, Lp, "staircase")
            alt_rows = _monitor_rows(job, P_res, alt[3], Dfilt, alt[5])
            err_s = realization_error(job, alt[0], alt[2], alt_rows[1], alt_rows[2])
        job.checks["realization_error"] = {"model": err_m, "staircase": err_s}
        if err_s is not None and not err_m <= err_s:
            G, Bf, Bfilt_y, Cfilt, states, T_r = alt
            mon_idx, Cm, Dm = alt_rows
        job.checks["realization"] = "model" if T_r is None else "staircase"
    in_labels = [lay.input_labels[i] for i in lay.known] + list(lay.output_labels)
    Bfilt = np.hstack([Bf, Bfilt_y])
    dtarg = job.sys.dt if job.discrete else 0
    filt = control.ss(
        G, Bfilt, Cfilt, Dfilt, dtarg, inputs=in_labels,
        outputs=[f"r{j + 1}" for j in range(p)], states=states, name="beard_jones_residual",
    )
    mon = control.ss(
        G, Bfilt, Cm, Dm, dtarg, inputs=in_labels,
        outputs=[f"f{j + 1}" for j in range(len(mon_idx))], states=states,
        name="beard_jones_monitor",
    )
    design_model = control.ss(
        mdl.A, np.hstack([mdl.Bk, mdl.F]), mdl.C, np.hstack([mdl.Dk, np.zeros((p, k))]), dtarg,
        inputs=[lay.input_labels[i] for i in lay.known] + [f"fault_{nm}" for nm in names_all],
        outputs=list(lay.output_labels), states=list(mdl.state_labels), name="bj_design_model",
    )
    return BeardJonesFilter(
        gain=Lp, invariant_zero_gain=to_model(job.work, job.L_s),
        completion_gain=to_model(job.work, job.E_s),
        fault_directions=mdl.F, fault_names=[names_all[i] for i in mon_idx],
        all_fault_names=list(names_all), detection_eigenvalues=job.delta,
        fixed_eigenvalues=job.fixed_actual, fixed_classification=job.fixed_cls,
        movable_eigenvalues=job.movable, projection=P_res, filter=filt, monitor=mon,
        design_model=design_model, analysis=job.rep, Q=job.Q_model, R=job.R_model,
        alpha={f.name: float(f.alpha) for f in job.flist if f.augmented}, info={},
    )


def _record(job: _Job, bj: BeardJonesFilter, default_eigenvalues: bool, elapsed: float) -> None:
    """Step 7: the design record (``bj.info`` and ``bj.analysis.info``)."""
    c, rep, lay, s = job.checks, job.rep, job.lay, job.work["s"]
    fixed_actual, fixed_cls = job.fixed_actual, job.fixed_cls
    info: dict[str, Any] = {
        "equations": "L eq. 3-17/4-10, L' eq. 3-18/4-11, E by LQR eq. 3-19/3-20 (4-12/4-13)",
        "invariance_residual": c["invariance_residual"],
        "invariance_residual_balanced": c["invariance_residual_balanced"],
        "invariance_residual_before_refinement": job.inv_pre,
        "max_movable": c["max_movable"],
        "max_fixed": stability_margin(fixed_actual, job.discrete),
        "n_movable": int(job.n_obs),
        "n_fixed": int(fixed_actual.size),
        "n_detection": int(job.delta.size),
        "fixed_match_invariant_zeros": int(c["n_zero_match"]),
        "eigenvalue_bookkeeping": f"{c['consistency']}/{job.n}",
        "riccati_residual": job.riccati_res,
        "riccati": job.riccati_info,
        "staircase_tol": job.stair_tol,
        "weak_modes_deflated": int(job.n_weak),
        "origin_zero_directions_split": int(job.nz0),
        "gain_norm": float(np.linalg.norm(bj.gain, 2)),
        "cond_CF": float(job.sv[0] / job.sv[-1]),
        "balancing_scale_range": float(np.max(s) / np.min(s)),
        "steady_gain_per_fault": [float(v) for v in job.steady],
        "design_time_s": elapsed,
        "augmented_faults": [f.name for f in job.flist if f.augmented],
        "known_inputs": [lay.input_labels[i] for i in lay.known],
        "disturbance": lay.disturbance,
        "default_eigenvalues": default_eigenvalues,
        "invariance_residual_normalized": c["invariance_residual_normalized"],
        "n_not_stable_eigenvalues": c["n_bad_full"],
    }
    if c["n_bad_full"] > fixed_cls.count("marginal") + fixed_cls.count("unstable"):
        info["warning_eigenvalues"] = (
            f"{c['n_bad_full']} eigenvalue(s) of the full A - L'C are not strictly stable, "
            f"more than the {fixed_cls.count('marginal')} marginal fixed ones: G is far from "
            "normal (bookkeeping " + info["eigenvalue_bookkeeping"] + ")"
        )
    if c["n_zero_match"] != fixed_actual.size or fixed_actual.size != rep.fixed_eigenvalues.size:
        info["warning"] = (
            f"{fixed_actual.size} unobservable eigenvalue(s) in the design, "
            f"{rep.fixed_eigenvalues.size} invariant zero(s) predicted, "
            f"{c['n_zero_match']} matched"
        )
    bj.info.update(info)
    rep.info = bj.info
