"""Figures of the studies: the four-panel time history and the frequency-response figures.

Each figure has a builder that returns the matplotlib figure (``*_fig``, used by the
tests through matplotlib introspection) and a writer that saves it (``run_figure``,
``frf_modes_figure``, ``parametric_frf_figure``). All use the one style of
:mod:`ftavc.plotting`: units on every axis, legends that cover no data, readable mode
names, logarithmic frequency axes with the disturbance band and natural frequencies
marked.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..models import frequency_response, input_indices
from ..plotting import (
    RESIDUAL_UNIT,
    figure,
    freq_grid,
    frf_axes,
    frf_db,
    legend,
    mark_band,
    mark_natural_frequencies,
    mode_label,
    save,
    styled,
)

__all__ = ["run_figure", "timeseries_fig", "frf_modes_figure", "frf_modes_fig",
           "parametric_frf_figure", "parametric_frf_fig", "beam_frf_figure", "beam_frf_fig",
           "labelled_frf_fig", "labelled_frf_figure", "alpha_sweep_fig", "alpha_sweep_figure",
           "clean_title"]

COLORS = ("C0", "C1", "C2", "C3", "C4", "C5")


def _decimate(n: int, limit: int = 8000) -> slice:
    return slice(None, None, max(1, n // limit))


def clean_title(title: str) -> str:
    """A figure title without internal run tags: ``"demo [main]"`` -> ``"demo"``,
    ``"m3 [noisy]"`` -> ``"m3, run 'noisy'"``."""
    m = re.fullmatch(r"(.*?)\s*\[([^\]]+)\]\s*", str(title))
    if not m:
        return str(title)
    head, run = m.group(1), m.group(2)
    return head if run == "main" else f"{head}, run '{run}'"


def _intervals(t: np.ndarray, on: np.ndarray) -> list[tuple[float, float]]:
    """``(start, width)`` of every interval where ``on`` is true (for ``broken_barh``)."""
    on = np.asarray(on, bool)
    if not on.any():
        return []
    d = np.diff(np.concatenate(([0], on.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    tt = np.append(t, t[-1] + (t[-1] - t[-2] if t.size > 1 else 0.0))
    return [(float(tt[a]), float(tt[b] - tt[a])) for a, b in zip(starts, ends)]


def _residual_scale(ax, r: np.ndarray, thr: np.ndarray) -> None:
    """Log (or symlog) residual axis when the residual spans many decades above threshold."""
    if not (r.size and thr.size and np.all(np.isfinite(r)) and np.all(np.isfinite(thr))):
        return
    top, low = float(np.max(np.abs(r))), float(np.min(thr))
    if low > 0 and top / low > 10:  # keep every threshold crossing visible
        if float(np.min(r)) >= 0:
            ax.set_yscale("log")
            ax.set_ylim(bottom=low / 30)
        else:
            ax.set_yscale("symlog", linthresh=low)


@styled
def timeseries_fig(arrays: Mapping[str, Any], title: str, sensor: int = 0):
    """The dissertation's four-panel time history (Figures 2-5, 3-5, 3-8, 4-5, 5-9).

    (a) injected faults, one row per fault, a bar while it is on; (b) a sensor signal
    (V); (c) continuous residuals with their thresholds (fault units; both in the
    legend); (d) the fault mode the supervisor declared, in words.
    """
    t = np.asarray(arrays["t"], float)
    sl = _decimate(t.size)
    fa = np.asarray(arrays["fault_active"], bool).reshape(t.size, -1)
    names = [str(x) for x in arrays["fault_names"]]
    r = np.asarray(arrays["residual"], float).reshape(t.size, -1)
    thr = np.atleast_1d(np.asarray(arrays["threshold"], float))
    mode = np.asarray(arrays["mode"])
    codes = [int(c) for c in arrays["mode_codes"]]
    mnames = [mode_label(str(x)) for x in arrays["mode_names"]]
    y = np.asarray(arrays.get("y", np.zeros((t.size, 0))), float).reshape(t.size, -1)
    fig, ax = figure(4, 1, figsize=(8.0, 7.5), sharex=True,
                     gridspec_kw={"height_ratios": [1, 2, 2.5, 1.4]})
    for j, nm in enumerate(names):
        spans = _intervals(t, fa[:, j])
        ax[0].broken_barh(spans, (j - 0.3, 0.6), color=COLORS[j % 6],
                          label=f"{nm} fault injected")
    ax[0].set_yticks(range(len(names)), names)
    ax[0].set_ylim(-0.6, max(len(names), 1) - 0.4)
    ax[0].set_ylabel("fault on")
    ax[0].grid(axis="y", visible=False)
    ax[0].set_title(clean_title(title))
    legend(ax[0], outside=True)
    if y.size:
        ax[1].plot(t[sl], y[sl, sensor], lw=0.6, color="0.25", label=f"sensor y{sensor + 1}")
        legend(ax[1], outside=True)
    ax[1].set_ylabel(f"y{sensor + 1} (V)")
    for j, nm in enumerate(names):
        if r.size:
            ax[2].plot(t[sl], r[sl, j], lw=0.8, color=COLORS[j % 6], label=f"residual {nm}")
        if j < thr.size:
            ax[2].axhline(thr[j], color=COLORS[j % 6], ls="--", lw=0.9,
                          label=f"threshold {nm} ({thr[j]:.3g})")
    ax[2].set_ylabel(f"residual ({RESIDUAL_UNIT})")
    _residual_scale(ax[2], r, thr)
    legend(ax[2], outside=True)
    pos = {c: i for i, c in enumerate(codes)}
    ax[3].step(t[sl], [pos.get(int(c), -1) for c in mode[sl]], where="post", color="k",
               label="declared mode")
    ax[3].set_yticks(range(len(codes)), mnames)
    ax[3].set_ylim(-0.5, len(codes) - 0.5)
    ax[3].set_ylabel("fault mode")
    ax[3].set_xlabel("time (s)")
    ax[3].set_xlim(float(t[0]), float(t[-1]))
    legend(ax[3], outside=True)
    return fig


def run_figure(arrays: Mapping[str, Any], title: str, path: str | Path,
               sensor: int = 0) -> list[Path]:
    """Write :func:`timeseries_fig` of a run's arrays to ``path`` (PNG); returns the files."""
    return save(timeseries_fig(arrays, title, sensor), path, ("png",))


def _decorate_frf(ax, f: np.ndarray, ylabel: str, title: str,
                  band_hz: Sequence[float] | None, natural_hz: Sequence[float],
                  natural_label: str = "natural frequencies") -> None:
    """The common finish of every FRF figure: log frequency axis, the disturbance band
    and the labelled natural frequencies, title, legend outside the axes."""
    frf_axes(ax, ylabel)
    ax.set_xlim(float(f[0]), float(f[-1]))
    if band_hz is not None:
        mark_band(ax, float(band_hz[0]), min(float(band_hz[1]), float(f[-1])),
                  label=f"disturbance band {band_hz[0]:g}-{band_hz[1]:g} Hz")
    mark_natural_frequencies(ax, natural_hz, float(f[-1]), label=natural_label)
    ax.set_title(title, pad=18)
    legend(ax, outside=True)


@styled
def frf_modes_fig(f: np.ndarray, H: Mapping[str, np.ndarray], title: str,
                  band_hz: Sequence[float] | None = None,
                  natural_hz: Sequence[float] = (),
                  ylabel: str = "|d -> y1| (dB re 1 V/V)"):
    """Closed-loop frequency responses, one line per fault mode (Figures 2-2, 3-3, 5-11).

    ``H`` maps mode names (``open loop``, ``none``, ``u1``, ...) to responses on ``f`` (Hz);
    the legend reads "open loop", "no fault", "u1 failed", ...
    """
    f = np.asarray(f, float)
    fig, ax = figure(figsize=(8.0, 4.2))
    for k, v in H.items():
        ol = k in ("open loop", "open_loop")
        ax.plot(f, frf_db(v), lw=1.4 if ol else 1.0, color="0.4" if ol else None,
                ls="--" if ol else "-", label=mode_label(k))
    _decorate_frf(ax, f, ylabel, title, band_hz, natural_hz)
    return fig


def frf_modes_figure(f, H, title: str, path: str | Path, band_hz=None,
                     natural_hz: Sequence[float] = ()) -> list[Path]:
    """Write :func:`frf_modes_fig` to ``path`` (PNG); returns the files."""
    return save(frf_modes_fig(f, H, title, band_hz, natural_hz), path, ("png",))


@styled
def parametric_frf_fig(f: np.ndarray, curves: Mapping[str, tuple[np.ndarray, np.ndarray]],
                       title: str, band_hz: Sequence[float] | None = None,
                       natural_hz: Sequence[float] = ()):
    """Figure 6-2: for each system case, open loop (dashed) and with its own controller.

    ``curves`` maps a case name (``nominal``, ``added_mass``) to ``(H_open, H_closed)``.
    """
    f = np.asarray(f, float)
    fig, ax = figure(figsize=(8.0, 4.2))
    for i, (case, (Ho, Hc)) in enumerate(curves.items()):
        nm = mode_label(case)
        ax.plot(f, frf_db(Ho), ls="--", color=f"C{i}", lw=1.0, label=f"{nm}, open loop")
        ax.plot(f, frf_db(Hc), color=f"C{i}", lw=1.3, label=f"{nm}, its controller")
    _decorate_frf(ax, f, "|d -> y1| (dB re 1 V/V)", title, band_hz, natural_hz,
                  natural_label="natural frequencies (nominal)")
    return fig


def parametric_frf_figure(f, curves, title: str, path: str | Path, band_hz=None,
                          natural_hz: Sequence[float] = ()) -> list[Path]:
    """Write :func:`parametric_frf_fig` to ``path`` (PNG); returns the files."""
    return save(parametric_frf_fig(f, curves, title, band_hz, natural_hz), path, ("png",))


@styled
def beam_frf_figure(beam, out: str | Path, fmax: float = 2000.0,
                    stem: str = "frf_disturbance", fmin: float = 1.0,
                    formats: Sequence[str] = ("png", "svg")) -> list[Path]:
    """Disturbance -> every sensor magnitude (dB) of a piezo ``beam`` (``ftavc model --out``).

    Log frequency axis on a log-spaced grid, natural frequencies marked and labelled.
    Returns the written files.
    """
    fig = beam_frf_fig(beam, fmax=fmax, fmin=fmin)
    return save(fig, Path(out) / stem, formats)


@styled
def beam_frf_fig(beam, fmax: float = 2000.0, fmin: float = 1.0):
    """The figure of :func:`beam_frf_figure`, not saved (for tests and notebooks)."""
    sys = beam.statespace()
    f = freq_grid(fmin, fmax, 3000)
    d = input_indices(sys, "d")
    H = frequency_response(sys, f, inputs=d[:1])
    fig, ax = figure(figsize=(7.5, 4))
    for k in range(sys.noutputs):
        ax.plot(f, frf_db(H[:, k, 0]), lw=1, label=f"d -> {sys.output_labels[k]}")
    frf_axes(ax, "|H| (dB re 1 V/V)")
    ax.set_xlim(fmin, fmax)
    mark_natural_frequencies(ax, beam.natural_frequencies_hz, fmax)
    ax.set_title(f"{beam.n_modes}-mode piezo beam: disturbance -> sensors "
                 f"({beam.sensing.replace('_', '-')} sensing)", pad=18)
    legend(ax, outside=True)
    return fig


@styled
def labelled_frf_fig(f: np.ndarray, curves: Mapping[str, np.ndarray], title: str,
                     natural_hz: Sequence[float] = (),
                     ylabel: str = "|d -> y1| (dB re 1 V/V)"):
    """Frequency responses labelled as given (``"open loop"`` dashed grey): e.g. the
    nominal controller with and without the modal weight ``W_m`` of eq. 2-5."""
    f = np.asarray(f, float)
    fig, ax = figure(figsize=(8.0, 4.2))
    for k, v in curves.items():
        ol = k == "open loop"
        ax.plot(f, frf_db(v), lw=1.4 if ol else 1.1, color="0.4" if ol else None,
                ls="--" if ol else "-", label=k)
    _decorate_frf(ax, f, ylabel, title, None, natural_hz)
    return fig


def labelled_frf_figure(f, curves, title: str, path: str | Path,
                        natural_hz: Sequence[float] = ()) -> list[Path]:
    """Write :func:`labelled_frf_fig` to ``path`` (PNG); returns the files."""
    return save(labelled_frf_fig(f, curves, title, natural_hz), path, ("png",))


@styled
def alpha_sweep_fig(sweep: Mapping[str, Any], onset: float, target_hz: Sequence[float]):
    """The forgetting rate ``alpha`` of eq. 6-8: convergence time and estimate noise per
    ``alpha`` (log axes, left) and the mode-1 frequency estimate over time (right)."""
    a = np.asarray(sweep["alphas"], float)
    conv = np.asarray(sweep["convergence_s"], float)
    noise = np.asarray(sweep["noise_pct"], float)
    fig, (ax, ax2) = figure(1, 2, figsize=(11.0, 4.0))
    ax.plot(a, np.where(np.isfinite(conv), conv, np.nan), "o-", color="C0",
            label=f"convergence time ({100 * sweep['rel_tol']:g} % band)")
    ax.set_xscale("log")
    ax.set_xlabel("forgetting rate alpha (1/s)")
    ax.set_ylabel("convergence time after the fault (s)", color="C0")
    ax.set_xticks(a, [f"{x:g}" for x in a])
    axn = ax.twinx()
    axn.plot(a, noise, "s--", color="C3", label="estimate noise (std, fault-free)")
    axn.set_ylabel("std of f_hat / f - 1, fault-free (%)", color="C3")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = axn.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper center", fontsize="small", framealpha=0.9)
    ax.set_title("RLS forgetting rate: speed vs noise")
    t = np.asarray(sweep["t"], float)
    sl = _decimate(t.size)
    for i, (al, fh) in enumerate(zip(a, sweep["frequencies_hz"])):
        ax2.plot(t[sl], np.asarray(fh)[sl, 0], lw=0.9, color=f"C{i % 10}",
                 label=f"alpha = {al:g} 1/s")
    ax2.axhline(float(target_hz[0]), color="k", ls=":", lw=1, label="faulty model, mode 1")
    ax2.axvline(onset, color="0.5", ls="--", lw=1, label="fault onset")
    ax2.set_xlabel("time (s)")
    ax2.set_ylabel("mode-1 frequency estimate (Hz)")
    lo, hi = float(target_hz[0]) * 0.85, float(target_hz[0]) * 1.25
    ax2.set_ylim(lo, hi)
    legend(ax2, outside=True)
    ax2.set_title("mode-1 estimate over time")
    return fig


def alpha_sweep_figure(sweep, onset: float, target_hz, path: str | Path) -> list[Path]:
    """Write :func:`alpha_sweep_fig` to ``path`` (PNG); returns the files."""
    return save(alpha_sweep_fig(sweep, onset, target_hz), path, ("png",))
