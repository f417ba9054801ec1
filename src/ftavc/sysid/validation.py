"""Validation of identified models: fit %, VAF, H1 frequency responses, resonance peaks.

* :func:`fit_percent` — normalised RMS error fit, ``100 (1 - ||y - y_hat|| / ||y - mean y||)``
  per channel (the "fit %" of system-identification toolboxes).
* :func:`vaf` — variance accounted for, ``100 (1 - var(y - y_hat) / var(y))``.
* :func:`h1_estimate` — non-parametric FRF ``H1 = S_uy / S_uu`` and coherence from one
  experiment (scipy conventions: ``scipy.signal.csd(u, y)`` is ``E[U* Y]``, so
  ``H1 = csd(u, y) / welch(u)``), as measured in Figures 3-2 / 4-3 / 4-4.
* :func:`h1_mimo` — MIMO H1 from the cross-spectral matrices, ``H = S_yu S_uu^-1``, with
  the multiple coherence of every output, for experiments exciting several inputs at
  once; :func:`frf_estimates` gives one ``(f, H, coherence)`` per input for any mix of
  one-at-a-time and simultaneous experiments.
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

__all__ = ["compare_resonances", "fit_percent", "frf_estimates", "frf_figure", "h1_estimate",
           "h1_mimo", "resonances", "validate_model", "vaf"]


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
        yh = simulate(sys, e.u, start=k)  # from rest at sample 0, outputs from k on
        out.append({"excited": e.excited, "fit": fit_percent(e.y[k:], yh),
                    "vaf": vaf(e.y[k:], yh)})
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


def _segment_spectra(x: np.ndarray, nper: int):
    """Welch FFTs (Hann, 50 % overlap, mean removed) of the columns of ``x``, in batches."""
    step = nper - nper // 2
    frames = np.lib.stride_tricks.sliding_window_view(x, nper, axis=0)[::step]
    win = sig.get_window("hann", nper)
    batch = max(1, int(2e7 // (x.shape[1] * nper)))
    for i in range(0, frames.shape[0], batch):
        seg = frames[i:i + batch]  # (b, channels, nper)
        yield np.fft.rfft((seg - seg.mean(axis=2, keepdims=True)) * win, axis=2)


def h1_mimo(exp: Experiment, rate_hz: float, nperseg: int = 4096,
            inputs: Sequence[int] | None = None
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[int]]:
    """MIMO H1 estimate ``H = S_yu S_uu^-1`` and the multiple coherence of every output.

    For inputs excited simultaneously (independent or at least not fully coherent
    signals) the cross-spectral matrices ``S_uu = E[U U^H]`` (nu x nu) and
    ``S_yu = E[Y U^H]`` (ny x nu) are averaged over Welch segments; the multiple
    coherence of output ``i`` is ``(S_yu S_uu^-1 S_uy)_ii / S_yy,ii``. With one input it
    reduces to :func:`h1_estimate`.

    Parameters
    ----------
    inputs : sequence of int, optional
        Input columns to use (default: every column that is not identically zero).

    Returns
    -------
    f : (nf,) Hz; H : (nf, ny, k) complex; coherence : (nf, ny); inputs : the k columns.
    """
    if inputs is None:
        inputs = [j for j in range(exp.u.shape[1]) if np.any(exp.u[:, j] != 0)]
    inputs = list(inputs)
    if not inputs:
        raise ModelError("h1_mimo: no input is excited in this experiment")
    nper = int(min(nperseg, exp.n_samples))
    k = len(inputs)
    x = np.column_stack([exp.u[:, inputs], exp.y])
    f = np.fft.rfftfreq(nper, 1 / rate_hz)
    ny = exp.y.shape[1]
    Suu = np.zeros((f.size, k, k), complex)
    Syu = np.zeros((f.size, ny, k), complex)
    Syy = np.zeros((f.size, ny))
    for X in _segment_spectra(x, nper):
        U, Y = X[:, :k], X[:, k:]
        Suu += np.einsum("bif,bjf->fij", U, U.conj())
        Syu += np.einsum("bif,bjf->fij", Y, U.conj())
        Syy += np.einsum("bif,bif->fi", Y, Y.conj()).real
    ok = np.linalg.cond(Suu[1:]) < 1e12 if f.size > 1 else np.array([], bool)
    if f.size > 1 and not ok[(f[1:] > 0)].any():
        raise ModelError("h1_mimo: the input spectral matrix is singular at every frequency: "
                         "the excited inputs are fully coherent (e.g. copies of one signal)")
    H = np.full((f.size, ny, k), np.nan, complex)
    good = np.concatenate([[False], ok]) if f.size > 1 else np.zeros(f.size, bool)
    H[good] = np.linalg.solve(Suu[good].transpose(0, 2, 1).conj(),
                              Syu[good].transpose(0, 2, 1).conj()).transpose(0, 2, 1).conj()
    num = np.einsum("fik,fik->fi", H[good], Syu[good].conj()).real
    coh = np.full((f.size, ny), np.nan)
    coh[good] = num / np.where(Syy[good] > 0, Syy[good], np.nan)
    return f, H, coh, inputs


def frf_estimates(data: Dataset, nperseg: int = 4096, averages_per_input: float = 2
                  ) -> dict[str, list[tuple[np.ndarray, ...]]]:
    """Non-parametric FRFs of every excited input: ``{label: [(f, H (nf, ny), coh)...]}``.

    An experiment that names its excited input gives the single-input H1 of that input
    (:func:`h1_estimate`); one marked ``"all"`` (or unmarked) gives the MIMO H1 of every
    input it excites (:func:`h1_mimo`, multiple coherence per output). The ``k x k``
    input spectral matrix needs at least ``k`` segments to be invertible, so a MIMO
    estimate uses segments no longer than gives ``averages_per_input * k`` averages
    (coarser frequency lines than the one-at-a-time estimate of the same record).
    """
    out: dict[str, list[tuple[np.ndarray, ...]]] = {}
    labels = list(data.input_labels)
    for e in data.experiments:
        if e.excited in labels:
            j = labels.index(e.excited)
            out.setdefault(e.excited, []).append(h1_estimate(e, j, data.rate_hz, nperseg))
            continue
        k = int(np.sum(np.any(e.u != 0, axis=0)))
        nper = min(nperseg, int(2 * e.n_samples / (averages_per_input * max(k, 1) + 1)))
        try:
            f, H, coh, used = h1_mimo(e, data.rate_hz, max(nper, 16))
        except ModelError:
            continue
        for c, j in enumerate(used):
            out.setdefault(labels[j], []).append((f, H[:, :, c], coh))
    return out


def _measured(data: Dataset, input_label: str, nperseg: int) -> tuple[np.ndarray, ...]:
    est = frf_estimates(data, nperseg).get(input_label)
    if not est:
        raise ModelError(f"no experiment excites {input_label!r} (excited: "
                         f"{sorted({e.excited or '-' for e in data.experiments})})")
    return est[0]


def frf_figure(data: Dataset, models: dict[str, control.StateSpace], input_label: str,
               output_label: str, path: str | Path, fmax: float | None = None,
               nperseg: int = 8192, true_hz: Sequence[float] = (), log: bool = True,
               fmin: float | None = None) -> list[Path]:
    """Figures 3-2 / 4-3 / 4-4: measured (H1) and model FRF, magnitude, phase, coherence.

    Works with one-at-a-time and simultaneous excitation (:func:`frf_estimates`).
    ``log`` (default): logarithmic frequency axis from ``fmin`` (default 1 Hz or the
    first line); below a tenth of ``fmax`` the measured curve uses 8x longer Welch
    segments (a dense low-frequency grid for the first modes), the models are evaluated
    on a log-spaced grid (:func:`ftavc.plotting.freq_grid`).
    """
    from ..plotting import figure, freq_grid, frf_db, save

    if input_label not in data.input_labels:
        raise ModelError(f"frf_figure: no input {input_label!r} (has {list(data.input_labels)})")
    if output_label not in data.output_labels:
        raise ModelError(f"frf_figure: no output {output_label!r} (has "
                         f"{list(data.output_labels)})")
    k = list(data.output_labels).index(output_label)
    fmax = fmax or (data.band_hz[1] if data.band_hz else data.rate_hz / 2)
    n_short = min(e.n_samples for e in data.experiments)
    f, H, coh = _measured(data, input_label, min(nperseg, n_short))
    if log:
        lo_n = min(8 * nperseg, n_short)
        fl, Hl, cl = _measured(data, input_label, lo_n) if lo_n > nperseg else (f, H, coh)
        split = fmax / 10
        fmin = fmin or max(1.0, fl[1])
        a, b = (fl >= fmin) & (fl < split), (f >= split) & (f <= fmax)
        f, H, coh = (np.concatenate([fl[a], f[b]]), np.concatenate([Hl[a], H[b]]),
                     np.concatenate([cl[a], coh[b]]))
        fm = freq_grid(fmin, fmax, 2000)
    else:
        sel = (f > 0) & (f <= fmax)
        f, H, coh = f[sel], H[sel], coh[sel]
        fm = f
    fig, ax = figure(3, 1, figsize=(7, 7), sharex=True,
                     gridspec_kw={"height_ratios": [3, 2, 1]})
    ax[0].plot(f, frf_db(H[:, k]), "k-", lw=1.2, label="measured (H1)")
    ax[1].plot(f, np.degrees(np.angle(H[:, k])), "k-", lw=1.2)
    styles = ["r:", "b--", "g-."]
    for (name, m), st in zip(models.items(), styles):
        mi = list(m.input_labels).index(input_label)
        mo = list(m.output_labels).index(output_label)
        Hm = frequency_response(m, fm, inputs=[mi], outputs=[mo])[:, 0, 0]
        ax[0].plot(fm, frf_db(Hm), st, lw=1.4, label=name)
        ax[1].plot(fm, np.degrees(np.angle(Hm)), st, lw=1.4)
    for ft in true_hz:
        if ft <= fmax:
            for a in ax[:2]:
                a.axvline(ft, color="0.85", lw=0.6, zorder=0)
    ax[2].plot(f, coh[:, k], "k-", lw=1)
    if log:
        ax[2].set_xscale("log")
    ax[0].set_ylabel("|H| (dB re 1 V/V)")
    ax[1].set_ylabel("phase (deg)")
    ax[2].set_ylabel("coherence")
    ax[2].set_ylim(0, 1.05)
    ax[2].set_xlabel("frequency (Hz)")
    ax[0].set_title(f"{input_label} -> {output_label}: measured vs identified")
    ax[0].legend()
    return save(fig, path, ("png", "svg"))
