"""Validation of identified models: fit %, VAF, H1 frequency responses, resonance peaks.

* :func:`fit_percent` — normalised RMS error fit, ``100 (1 - ||y - y_hat|| / ||y - mean y||)``
  per channel (the "fit %" of system-identification toolboxes).
* :func:`vaf` — variance accounted for, ``100 (1 - var(y - y_hat) / var(y))``.
* :func:`h1_estimate` — non-parametric FRF ``H1 = S_uy / S_uu`` and coherence from one
  experiment (scipy conventions: ``scipy.signal.csd(u, y)`` is ``E[U* Y]``, so
  ``H1 = csd(u, y) / welch(u)``), as measured in Figures 3-2 / 4-3 / 4-4.
* :func:`resonances` — natural frequencies and damping ratios of a model's lightly
  damped poles (``s = ln(z) / T``, ``f_n = |s| / 2 pi``); :func:`compare_resonances`
  lists the identified peaks next to the true ones.
* :func:`frf_figure` — measured (H1) vs model magnitude and phase, with coherence.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import control
import numpy as np
import scipy.signal as sig

from .._validation import is_discrete
from ..exceptions import ModelError
from ..models import frequency_response
from .dataset import Dataset, Experiment
from .simulate import simulate

__all__ = ["compare_resonances", "fit_percent", "frf_figure", "h1_estimate", "resonances",
           "validate_model", "vaf"]


def fit_percent(y: np.ndarray, y_hat: np.ndarray) -> np.ndarray:
    """NRMSE fit per column, percent (100 = perfect, 0 = as good as the mean)."""
    y = np.atleast_2d(np.asarray(y, float).T).T
    y_hat = np.atleast_2d(np.asarray(y_hat, float).T).T
    den = np.linalg.norm(y - y.mean(axis=0), axis=0)
    return 100 * (1 - np.linalg.norm(y - y_hat, axis=0) / np.where(den > 0, den, np.nan))


def vaf(y: np.ndarray, y_hat: np.ndarray) -> np.ndarray:
    """Variance accounted for per column, percent."""
    y = np.atleast_2d(np.asarray(y, float).T).T
    y_hat = np.atleast_2d(np.asarray(y_hat, float).T).T
    v = np.var(y, axis=0)
    return 100 * (1 - np.var(y - y_hat, axis=0) / np.where(v > 0, v, np.nan))


def validate_model(sys: control.StateSpace, data: Dataset, start: Sequence[int] | int = 0
                   ) -> dict[str, Any]:
    """Simulate ``sys`` on every experiment of ``data``; fit % and VAF after sample ``start``.

    The simulation starts from rest at sample 0 and uses the inputs only, so when
    ``start`` marks the beginning of held-out data (the estimation part preceding it),
    the scores are true simulation scores on validation data with the transient gone.

    Returns ``{"experiments": [{"excited", "fit", "vaf"}...], "fit": (n_exp, ny)}``.
    """
    if not is_discrete(sys):
        raise ModelError("validate_model needs a discrete-time model")
    if abs(float(sys.dt) - data.dt) > 1e-12 * data.dt:
        raise ModelError(f"model dt {sys.dt} differs from the data's {data.dt}")
    starts = [start] * len(data.experiments) if np.ndim(start) == 0 else list(start)
    out = []
    for e, k in zip(data.experiments, starts):
        yh = simulate(sys, e.u)
        out.append({"excited": e.excited, "fit": fit_percent(e.y[k:], yh[k:]),
                    "vaf": vaf(e.y[k:], yh[k:])})
    return {"experiments": out, "fit": np.array([o["fit"] for o in out]),
            "vaf": np.array([o["vaf"] for o in out])}


def h1_estimate(exp: Experiment, input_index: int, rate_hz: float, nperseg: int = 4096
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """H1 estimate ``S_uy / S_uu`` and coherence from input ``input_index`` to every output.

    Returns ``f`` (Hz), ``H`` (nf, ny) complex, ``coherence`` (nf, ny).
    """
    u = exp.u[:, input_index]
    if np.allclose(u, 0):
        raise ModelError(f"input {input_index} is not excited in this experiment")
    nper = int(min(nperseg, exp.n_samples))
    # Welch averaging as scipy.signal.welch / csd (Hann window, 50 % overlap, constant
    # detrend per segment), but one FFT per channel and segment shared by S_uu, S_yy and
    # S_uy (scipy's csd and welch would transform u and y three times). The density
    # scaling cancels in H1 and the coherence.
    step = nper - nper // 2
    x = np.column_stack([u, exp.y])  # (N, 1 + ny)
    frames = np.lib.stride_tricks.sliding_window_view(x, nper, axis=0)[::step]
    win = sig.get_window("hann", nper)
    f = np.fft.rfftfreq(nper, 1 / rate_hz)
    X = np.empty((frames.shape[0], x.shape[1], f.size), complex)
    for i in range(frames.shape[0]):  # per segment: bounded memory
        seg = frames[i]
        X[i] = np.fft.rfft((seg - seg.mean(axis=1, keepdims=True)) * win, axis=1)
    U = X[:, 0]
    Suu = np.mean(np.abs(U) ** 2, axis=0)  # (nf,)
    Syy = np.mean(np.abs(X[:, 1:]) ** 2, axis=0).T  # (nf, ny)
    Suy = np.mean(np.conj(U)[:, None, :] * X[:, 1:], axis=0).T
    H = Suy / Suu[:, None]
    coh = np.abs(Suy) ** 2 / (Suu[:, None] * Syy)
    return f, H, coh


def resonances(sys: control.StateSpace, fmax: float | None = None, zeta_max: float = 0.3
               ) -> tuple[np.ndarray, np.ndarray]:
    """Natural frequencies (Hz, ascending) and damping ratios of lightly damped poles.

    Continuous or discrete model (``s = ln z / T``); only poles with positive imaginary
    part, damping ratio below ``zeta_max`` and ``f_n <= fmax`` are listed.
    """
    p = np.linalg.eigvals(np.asarray(sys.A)).astype(complex)
    if is_discrete(sys):
        p = np.log(p) / float(sys.dt)
    wn = np.abs(p)
    with np.errstate(invalid="ignore", divide="ignore"):
        zeta = -p.real / wn
    keep = (p.imag > 0) & (zeta < zeta_max)
    if fmax is not None:
        keep &= wn / (2 * np.pi) <= fmax
    f = wn[keep] / (2 * np.pi)
    o = np.argsort(f)
    return f[o], zeta[keep][o]


def compare_resonances(identified: control.StateSpace, true_hz: Sequence[float],
                       fmax: float | None = None) -> list[dict[str, Any]]:
    """For each true natural frequency, the nearest identified resonance and the error %.

    ``true_hz`` are the true model's natural frequencies (e.g. the first nine). A row
    is ``matched`` when the nearest resonance is within 10 %; otherwise the model has
    no resonance for that mode (the nearest one belongs to another mode).
    """
    f, z = resonances(identified, fmax=fmax)
    rows = []
    for ft in true_hz:
        if f.size == 0:
            rows.append({"true_hz": float(ft), "identified_hz": None, "zeta": None,
                         "error_pct": None, "matched": False})
            continue
        i = int(np.argmin(np.abs(f - ft)))
        err = float(100 * (f[i] / ft - 1))
        rows.append({"true_hz": float(ft), "identified_hz": float(f[i]), "zeta": float(z[i]),
                     "error_pct": err, "matched": abs(err) <= 10.0})
    return rows


def frf_figure(data: Dataset, models: dict[str, control.StateSpace], input_label: str,
               output_label: str, path: str | Path, fmax: float | None = None,
               nperseg: int = 8192, true_hz: Sequence[float] = ()) -> list[Path]:
    """Figures 3-2 / 4-3 / 4-4: measured (H1) and model FRF, magnitude, phase, coherence."""
    from ..plotting import figure, frf_db, save

    j = list(data.input_labels).index(input_label)
    k = list(data.output_labels).index(output_label)
    exp = next((e for e in data.experiments if e.excited == input_label), None)
    if exp is None:
        raise ModelError(f"no experiment excites {input_label!r}")
    f, H, coh = h1_estimate(exp, j, data.rate_hz, nperseg)
    fmax = fmax or (data.band_hz[1] if data.band_hz else data.rate_hz / 2)
    sel = (f > 0) & (f <= fmax)
    fig, ax = figure(3, 1, figsize=(7, 7), sharex=True,
                     gridspec_kw={"height_ratios": [3, 2, 1]})
    ax[0].plot(f[sel], frf_db(H[sel, k]), "k-", lw=1.2, label="measured (H1)")
    ax[1].plot(f[sel], np.degrees(np.angle(H[sel, k])), "k-", lw=1.2)
    styles = ["r:", "b--", "g-."]
    for (name, m), st in zip(models.items(), styles):
        mi = list(m.input_labels).index(input_label)
        mo = list(m.output_labels).index(output_label)
        Hm = frequency_response(m, f[sel], inputs=[mi], outputs=[mo])[:, 0, 0]
        ax[0].plot(f[sel], frf_db(Hm), st, lw=1.4, label=name)
        ax[1].plot(f[sel], np.degrees(np.angle(Hm)), st, lw=1.4)
    for ft in true_hz:
        if ft <= fmax:
            for a in ax[:2]:
                a.axvline(ft, color="0.85", lw=0.6, zorder=0)
    ax[2].plot(f[sel], coh[sel, k], "k-", lw=1)
    ax[0].set_ylabel("|H| (dB re 1 V/V)")
    ax[1].set_ylabel("phase (deg)")
    ax[2].set_ylabel("coherence")
    ax[2].set_ylim(0, 1.05)
    ax[2].set_xlabel("frequency (Hz)")
    ax[0].set_title(f"{input_label} -> {output_label}: measured vs identified")
    ax[0].legend()
    return save(fig, path, ("png", "svg"))
