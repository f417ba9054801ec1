"""Sample-rate handling of the identification: decimation to the band of interest and back.

At 5 kHz the dynamics below the 600 Hz excitation band crowd near ``z = 1`` and an ARX
equation error is dominated by the part of the spectrum the excitation does not cover
(docs/sysid.md, "5 kHz"). :func:`ftavc.sysid.identify` therefore identifies at a
decimated rate when the band allows it and maps the model back:

1. :func:`decimation_factor` — ``q = floor(rate / (4 f_band))`` (``1`` at 2.5 kHz with a
   600 Hz band, ``2`` at 5 kHz): the new Nyquist frequency stays at least twice the band
   edge, so the excited band is far from the decimation filter.
2. :func:`decimate_dataset` — the same zero-phase 8th-order Butterworth low-pass at
   80 % of the new Nyquist frequency on inputs *and* outputs (an LTI map commutes with
   a filter applied to both sides, so the input-output relation in the band is
   unchanged), then every ``q``-th sample.
3. :func:`to_rate` — the model identified at ``q T`` is brought to ``T``: the poles by the
   principal ``q``-th root of ``A`` (the same continuous-time eigenvalues,
   ``z_T = z_{qT}^{1/q}``, computed in the real modal form so the result is real), the
   input matrix by the ZOH relation ``B_{qT} = (I + A_T + ... + A_T^{q-1}) B_T`` as a
   starting value, and then ``C, D`` (``D = 0`` with ``direct=False``) by output-error
   least squares on the full-rate estimation data for these fixed ``A, B``
   (:func:`ftavc.sysid.refine_io` with ``fit_b=False``: one linear problem). The ZOH
   relation is only approximately right (the decimated record is not a ZOH signal at
   ``q T``: a half-sample phase difference in the band), the refit of ``C, D`` absorbs it.
"""

from __future__ import annotations

from collections.abc import Sequence

import control
import numpy as np
import scipy.signal as sig

from ..exceptions import ModelError
from .dataset import Dataset, Experiment

__all__ = ["decimate_dataset", "decimation_factor", "estimate_band", "matrix_root", "to_rate",
           "with_band"]


def estimate_band(data: Dataset, power: float = 0.999) -> tuple[float, float] | None:
    """Excitation band ``(0, f_hi)`` of a recording without ``band_hz``, from its inputs.

    ``f_hi`` is the frequency below which ``power`` of the summed input power spectral
    density (Welch, every excited input of every experiment) lies. ``None`` when that
    is above 80 % of Nyquist (broadband excitation: no weighting, no decimation).
    """
    nper = int(min(4096, min(e.n_samples for e in data.experiments)))
    total = None
    for e in data.experiments:
        on = np.flatnonzero(np.any(e.u != 0, axis=0))
        if on.size == 0:
            continue
        f, P = sig.welch(e.u[:, on], fs=data.rate_hz, nperseg=nper, axis=0)
        total = P.sum(axis=1) if total is None else total + P.sum(axis=1)
    if total is None or not np.any(total > 0):
        return None
    c = np.cumsum(total) / total.sum()
    f_hi = float(f[int(np.searchsorted(c, power))])
    return None if f_hi > 0.8 * data.rate_hz / 2 else (0.0, f_hi)


def with_band(data: Dataset) -> Dataset:
    """``data`` with ``band_hz`` estimated by :func:`estimate_band` when it has none."""
    if data.band_hz is not None:
        return data
    band = estimate_band(data)
    if band is None:
        return data
    meta = {**data.meta, "band_hz_estimated": list(band)}
    return Dataset(data.experiments, data.rate_hz, data.input_labels, data.output_labels,
                   band, data.units, meta)


def decimation_factor(data: Dataset, decimate: int | str = "auto") -> int:
    """Decimation factor: ``"auto"`` -> ``floor(rate / (4 band_hi))`` (1 without a band)."""
    if decimate == "auto":
        if data.band_hz is None or data.band_hz[1] <= 0:
            return 1
        return max(1, int(np.floor(data.rate_hz / (4.0 * data.band_hz[1]) + 1e-9)))
    try:
        q = int(decimate)
    except (TypeError, ValueError):
        raise ModelError(f"decimate must be 'auto' or a positive integer, got {decimate!r}"
                         ) from None
    if q < 1 or q != decimate:
        raise ModelError(f"decimate must be 'auto' or a positive integer, got {decimate!r}")
    if q > 1 and data.band_hz is not None and data.band_hz[1] > 0.8 * data.rate_hz / (2 * q):
        raise ModelError(f"decimate={q}: the excitation band ends at {data.band_hz[1]:g} Hz, "
                         f"above 80 % of the decimated Nyquist frequency "
                         f"({data.rate_hz / (2 * q):g} Hz)")
    return q


def decimate_dataset(data: Dataset, q: int) -> Dataset:
    """Zero-phase low-pass (both ``u`` and ``y``) and every ``q``-th sample of every record."""
    if q == 1:
        return data
    sos = sig.butter(8, 0.8 * data.rate_hz / (2 * q), fs=data.rate_hz, output="sos")
    exps = []
    for e in data.experiments:
        if e.n_samples < 64 * q:
            raise ModelError(f"decimate={q}: a record of {e.n_samples} samples is too short")
        u = sig.sosfiltfilt(sos, e.u, axis=0)[::q]
        y = sig.sosfiltfilt(sos, e.y, axis=0)[::q]
        exps.append(Experiment(np.ascontiguousarray(u), np.ascontiguousarray(y), e.excited))
    meta = {**data.meta, "decimated_from_hz": data.rate_hz, "decimation": q}
    band = data.band_hz
    if band is not None:
        nyq = data.rate_hz / (2 * q)
        band = (min(band[0], 0.5 * nyq), min(band[1], nyq)) if band[0] < nyq else None
    return Dataset(tuple(exps), data.rate_hz / q, data.input_labels, data.output_labels,
                   band, data.units, meta)


def matrix_root(A: np.ndarray, q: int) -> tuple[np.ndarray, int]:
    """Real principal ``q``-th root of a (stable, discrete) ``A``: ``R^q = A``.

    Computed from the eigen-decomposition (conjugate pairs give conjugate roots, so the
    result is real to rounding); needs an eigenvector basis of condition below 1e10.
    A real *negative* pole (``z < 0``, at the Nyquist frequency of the slow rate: no
    continuous-time equivalent, no real root) is mapped to ``|z|^{1/q}`` (same decay,
    a component above the band that the refit of ``C, D`` then weighs); their number is
    returned. Checked: ``||R^q - A'|| <= 1e-8 ||A||`` with ``A'`` the modified ``A``.
    """
    A = np.asarray(A, float)
    lam, V = np.linalg.eig(A)
    if np.any(np.abs(lam) == 0):
        raise ModelError("to_rate: A has a pole at z = 0 (a pure delay): no q-th root")
    if not np.linalg.cond(V) < 1e10:
        raise ModelError("to_rate: A has no well-conditioned eigenvector basis (use "
                         "decimate=1)")
    neg = (lam.real < 0) & (np.abs(lam.imag) <= 1e-12 * np.abs(lam))
    lam = lam.astype(complex)
    lam_q = lam ** (1.0 / q)
    lam_q[neg] = np.abs(lam[neg]) ** (1.0 / q)
    Vi = np.linalg.inv(V)
    R = ((V * lam_q) @ Vi).real
    target = ((V * np.where(neg, np.abs(lam), lam)) @ Vi).real
    err = np.linalg.norm(np.linalg.matrix_power(R, q) - target)
    if err > 1e-8 * max(np.linalg.norm(A), 1.0):
        raise ModelError(f"to_rate: the {q}-th root of A is inaccurate (residual {err:.2e})")
    return R, int(neg.sum())


def to_rate(sys: control.StateSpace, q: int, data: Dataset, starts: Sequence[int] | None,
            direct: bool = True) -> control.StateSpace:
    """Map a model identified at ``q T`` to the rate of ``data`` (``T``); see module doc.

    ``starts[i]``: estimation samples of experiment ``i`` used by the refit of ``C, D``.
    """
    from .modal import refine_io

    if q == 1:
        return sys
    A2 = np.asarray(sys.A, float)
    A, _ = matrix_root(A2, q)
    S = sum(np.linalg.matrix_power(A, k) for k in range(q))
    B = np.linalg.solve(S, np.asarray(sys.B, float))
    init = control.ss(A, B, np.asarray(sys.C), np.asarray(sys.D), data.dt,
                      inputs=list(data.input_labels), outputs=list(data.output_labels),
                      name=sys.name)
    out, _ = refine_io(init, data, starts, direct=direct, fit_b=False)
    return out
