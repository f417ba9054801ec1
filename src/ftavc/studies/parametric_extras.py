"""Extra measurements of the parametric study (Chapter VI): W_m, the alpha sweep, mass vs stiffness.

* :func:`modal_weight_effect` -- the modal weight ``W_m`` of eq. 2-5 / 6-13: the nominal
  controller designed with ``[parametric] compare_modal_weight`` against the study's
  (``[controller] modal_weight``, 0 = eq. 3-6), compared by the closed-loop H2 norm
  disturbance -> sensors, the resonance peaks of ``d -> y1`` and the damping ratios;
  :func:`loop_comparison` -- the same faults and detectors run in both loops.
* :func:`alpha_sweep` -- the forgetting rate ``alpha`` of eq. 6-8 (written ``alpha`` in
  eq. 3-15 too): continuous RLS re-run on the study's record for several ``alpha``;
  per ``alpha`` the convergence time to the faulty model's frequencies (1 % band) and
  the estimate noise (standard deviation of the relative frequency estimate over the
  fault-free part of the record).
* :func:`mass_vs_stiffness` -- can the two parametric faults be told apart: by RLS
  (angle between their frequency signatures), by Beard-Jones (angle between the
  output directions ``C f`` of their dominant ``Delta A`` directions, the residual
  directions of eq. 6-11).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.linalg as sla

from ..models import frequency_response, input_indices
from . import build

__all__ = ["alpha_sweep", "loop_comparison", "mass_vs_stiffness", "modal_weight_effect"]


def _closed_loop_d(sys, K):
    pu = build.select_io(sys, [sys.input_labels[j] for j in input_indices(sys, "d")
                               + input_indices(sys, "u")])
    return build.closed_loop(pu, K)


def _h2(cl) -> float:
    """H2 norm of a stable continuous ``cl`` (no feed-through): ``sqrt(tr C P C^T)``,
    ``A P + P A^T + B B^T = 0``."""
    A, B, C = (np.asarray(m, float) for m in (cl.A, cl.B, cl.C))
    P = sla.solve_continuous_lyapunov(A, -B @ B.T)
    return float(np.sqrt(max(np.trace(C @ P @ C.T), 0.0)))


def _damping(cl) -> np.ndarray:
    ev = np.linalg.eigvals(np.asarray(cl.A, float))
    ev = ev[ev.imag > 0]
    ev = ev[np.argsort(np.abs(ev))]
    return -ev.real / np.abs(ev)


def modal_weight_effect(lib, Ws: float, Wm_ref: float, Wm: float, R: float, f: np.ndarray,
                        natural_hz: Sequence[float]) -> tuple[dict[str, Any], dict]:
    """Nominal controller with ``W_m = Wm`` (eq. 2-5 / 6-13) against ``W_m = Wm_ref``
    (0: eq. 3-6), both Levine-Athans designs with the same ``W_s``, ``R``.

    Returns ``(metrics, curves)``: ``wm_modal_weight`` (``Wm``), ``wm_h2_ratio``
    (closed-loop H2 norm ``d -> y`` with ``Wm`` over ``Wm_ref``; < 1: more attenuation),
    ``wm_peak_reduction_db`` (per mode: peak of ``|d -> y1|`` within +-20 % of the
    natural frequency, reference minus ``Wm``, dB), ``wm_peak_reduction_db_max``,
    ``wm_damping_with`` / ``wm_damping_without`` (closed-loop damping ratios, modes in
    order), ``wm_gain_ratio`` (``||K||`` ratio: the price in control effort).
    ``curves`` maps a label to ``d -> y1`` on ``f`` (open loop, both loops).
    """
    from ..controllers.parametric_library import design_controller_library
    from ..fdi.parametric import SystemLibrary

    nominal = SystemLibrary([lib.nominal])
    with_wm, _ = design_controller_library(nominal, Ws=Ws, Wm=Wm or None, R=R)
    without, _ = design_controller_library(nominal, Ws=Ws, Wm=Wm_ref or None, R=R)
    sys = lib.statespace("nominal")
    cl1 = _closed_loop_d(sys, with_wm["nominal"])
    cl0 = _closed_loop_d(sys, without["nominal"])
    H1 = frequency_response(cl1, f, inputs=[0], outputs=[0])[:, 0, 0]
    H0 = frequency_response(cl0, f, inputs=[0], outputs=[0])[:, 0, 0]
    pu = build.select_io(sys, [sys.input_labels[j] for j in input_indices(sys, "d")])
    Hol = frequency_response(pu, f, inputs=[0], outputs=[0])[:, 0, 0]
    red = []
    for fn in natural_hz:
        band = (f >= 0.8 * fn) & (f <= 1.2 * fn)
        if not band.any():
            continue
        red.append(float(20 * np.log10(np.max(np.abs(H0[band])) / np.max(np.abs(H1[band])))))
    K1 = np.asarray(with_wm["nominal"].D, float)
    K0 = np.asarray(without["nominal"].D, float)
    metrics = {
        "wm_modal_weight": float(Wm),
        "wm_h2_ratio": _h2(cl1) / _h2(cl0),
        "wm_peak_reduction_db": red,
        "wm_peak_reduction_db_max": max(red) if red else 0.0,
        "wm_damping_with": [float(x) for x in _damping(cl1)],
        "wm_damping_without": [float(x) for x in _damping(cl0)],
        "wm_gain_ratio": float(np.linalg.norm(K1, 2) / max(np.linalg.norm(K0, 2), 1e-300)),
    }
    ref = "W_m = 0 (eq. 3-6)" if not Wm_ref else f"W_m = {Wm_ref:g} (eq. 2-5)"
    curves = {"open loop": Hol, ref: H0, f"W_m = {Wm:g} (eq. 2-5)": H1}
    return metrics, curves


def loop_comparison(ref: dict, other: dict, onset: float) -> dict[str, Any]:
    """The same faults and detectors on two loops (``run_parametric_scenario`` outputs):
    ``wm_y_rms_ratio`` (sensor RMS over ``[0.5, onset]``, fault-free, ``other`` over
    ``ref``; the time-domain face of the attenuation), ``wm_rls_delay_s`` /
    ``wm_bj_delay_s`` / ``wm_rls_final_mode`` / ``wm_bj_final_mode`` of ``other``."""
    def rms(out):
        run = out["base_run"]
        sel = (run.t >= 0.5) & (run.t < onset)
        return float(np.sqrt(np.mean(run.y[sel] ** 2)))

    return {"wm_y_rms_ratio": rms(other) / rms(ref),
            "wm_rls_delay_s": float(other["rls"]["delay"]),
            "wm_bj_delay_s": float(other["bj"]["delay"]),
            "wm_rls_final_mode": other["rls"]["final_mode"],
            "wm_bj_final_mode": other["bj"]["final_mode"]}


def _entry_time(t: np.ndarray, inside: np.ndarray, start: float, dwell: float) -> float:
    """First time after ``start`` from which ``inside`` holds for ``dwell`` seconds
    (minus ``start``; ``inf`` if never)."""
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    n = max(1, int(round(dwell / dt)))
    ok = inside & (t >= start)
    run = np.convolve(ok.astype(int), np.ones(n, int), mode="full")[: ok.size]
    k = np.flatnonzero(run >= n)
    return float(t[k[0] - n + 1] - start) if k.size else math.inf


def alpha_sweep(model, record, known: Sequence[str], dt: float, onset: float,
                target_hz: np.ndarray, nominal_hz: np.ndarray, alphas: Sequence[float],
                rel_tol: float = 0.02, dwell: float = 0.25) -> dict[str, Any]:
    """Continuous RLS (eq. 6-8) on one record for each forgetting rate ``alpha``.

    ``record``: the study's base run (controller nominal, plant changed at ``onset``),
    with ``y``, ``d`` (known disturbance drive) and ``u``. Per ``alpha``:

    * ``convergence_s``: time after ``onset`` at which every mode's frequency estimate
      has entered the ``rel_tol`` band (default 2 %, the RLS detector's threshold) of
      ``target_hz`` (the faulty model's) and stayed there for ``dwell`` seconds
      (``inf`` if never);
    * ``noise_pct``: the largest over modes of the standard deviation of
      ``f_hat / f_nominal - 1`` over the fault-free window ``[onset / 2, onset]``, in
      percent: the estimate noise the detector's threshold has to clear;
    * ``tail_noise_pct`` / ``bias_pct``: standard deviation and ``|median|`` of
      ``f_hat / f_target - 1`` over the last quarter of the record after ``onset``
      (largest over modes, %).
    """
    from ..fdi.rls import ContinuousRLS

    inputs = {**{lab: record.d[:, i] for i, lab in enumerate(known)},
              **{f"u{i + 1}": record.u[:, i] for i in range(record.u.shape[1])}}
    target = np.asarray(target_hz, float)
    out: dict[str, list] = {"convergence_s": [], "noise_pct": [], "tail_noise_pct": [],
                            "bias_pct": [], "frequencies_hz": []}
    for a in alphas:
        est = ContinuousRLS(model, alpha=float(a),
                            input_hold={lab: "zoh" for lab in known}).run(record.y, inputs, dt)
        fh = np.asarray(est.frequencies_hz)
        t = np.asarray(est.t)
        with np.errstate(invalid="ignore"):
            inside = np.all(np.abs(fh / target[None, :] - 1) <= rel_tol, axis=1)
        out["convergence_s"].append(_entry_time(t, inside, onset, dwell))
        pre = (t >= onset / 2) & (t < onset)
        rel0 = fh[pre] / np.asarray(nominal_hz, float)[None, :] - 1.0
        out["noise_pct"].append(float(100 * np.max(np.nanstd(rel0, axis=0))))
        tail = t >= t[-1] - 0.25 * (t[-1] - onset)
        rel = fh[tail] / target[None, :] - 1.0
        out["tail_noise_pct"].append(float(100 * np.max(np.nanstd(rel, axis=0))))
        out["bias_pct"].append(float(100 * np.max(np.abs(np.nanmedian(rel, axis=0)))))
        out["frequencies_hz"].append(fh)
    return {"alphas": [float(a) for a in alphas], "t": np.asarray(record.t),
            "rel_tol": rel_tol, "dwell": dwell, **out}


def mass_vs_stiffness(lib, mass: str, stiffness: str) -> dict[str, Any]:
    """Angles between the two parametric faults as RLS and Beard-Jones see them.

    * RLS: frequency signatures ``f_n'/f_n - 1`` of both cases; ``ms_rls_angle_deg``.
    * Beard-Jones: the dominant left singular vector ``f`` of each ``Delta A`` (the
      filter's fault direction) and its residual direction ``C f`` (eq. 6-11);
      ``ms_bj_output_angle_deg`` and ``ms_bj_output_cos``.
    """
    from ..fdi.parametric import delta_a

    sys0 = lib.statespace("nominal")
    C = np.asarray(sys0.C, float)
    f0 = lib["nominal"].natural_frequencies_hz
    sig, out = {}, {}
    for name in (mass, stiffness):
        sig[name] = lib[name].natural_frequencies_hz / f0 - 1.0
        U, _, _ = np.linalg.svd(delta_a(sys0, lib.statespace(name)))
        out[name] = C @ U[:, 0]

    def angle(a, b) -> tuple[float, float]:
        c = abs(float(a @ b)) / max(float(np.linalg.norm(a) * np.linalg.norm(b)), 1e-300)
        return float(np.degrees(np.arccos(min(1.0, c)))), c

    rls_deg, rls_cos = angle(sig[mass], sig[stiffness])
    bj_deg, bj_cos = angle(out[mass], out[stiffness])
    return {"ms_mass_signature": [float(x) for x in sig[mass]],
            "ms_stiffness_signature": [float(x) for x in sig[stiffness]],
            "ms_rls_angle_deg": rls_deg, "ms_rls_cos": rls_cos,
            "ms_bj_output_angle_deg": bj_deg, "ms_bj_output_cos": bj_cos}
