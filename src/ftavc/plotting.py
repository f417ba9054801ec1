"""The one plotting style of ftavc, and helpers every figure uses (matplotlib, Agg backend).

Every figure of the package (studies, CLI, identification, libraries) is drawn with
:func:`figure` inside the :func:`style` context (or a function decorated with
:func:`styled`) and written by :func:`save`, so fonts, grids, legends and resolution
agree. Frequency-response figures use :func:`freq_grid` (log-spaced points, dense at low
frequency), :func:`frf_axes` (logarithmic frequency axis, labelled in Hz),
:func:`mark_band` (the excitation / disturbance band) and
:func:`mark_natural_frequencies` (labelled lines). :func:`mode_label` turns fault-mode
names into words ("no fault", "u1 failed", "u1+u2 failed").
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import transforms  # noqa: E402

__all__ = ["STYLE", "style", "styled", "figure", "save", "frf_db", "freq_grid", "frf_axes",
           "mark_band", "mark_natural_frequencies", "mode_label", "legend",
           "natural_frequencies_of", "RESIDUAL_UNIT"]

#: Unit of a continuous residual and its thresholds: the residual of a detection filter
#: is an estimate of the fault signal, so it is measured in units of the fault input.
RESIDUAL_UNIT = "fault units"

STYLE: dict[str, Any] = {
    "figure.dpi": 110,
    "savefig.dpi": 130,
    "axes.grid": True,
    "axes.grid.which": "both",
    "grid.alpha": 0.3,
    "grid.linewidth": 0.5,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "font.size": 9,
    "axes.titlesize": 10,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "legend.frameon": True,
    "legend.framealpha": 0.85,
    "legend.edgecolor": "0.8",
    "lines.linewidth": 1.1,
    "svg.hashsalt": "ftavc",  # deterministic SVG ids: same figure, same bytes
}


@contextlib.contextmanager
def style() -> Iterator[None]:
    """Context in which every matplotlib call uses the ftavc style (``rc_context``)."""
    with plt.rc_context(STYLE):
        yield


def styled(fn: Callable) -> Callable:
    """Decorator: run a figure-building function inside :func:`style`."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with style():
            return fn(*args, **kwargs)

    return wrapper


def figure(nrows: int = 1, ncols: int = 1, **kw):
    """A styled figure and axes (``plt.subplots`` with the project style)."""
    with style():
        fig, axes = plt.subplots(nrows, ncols, **kw)
    return fig, axes


def save(fig, path: str | Path, formats: Sequence[str] = ("png",)) -> list[Path]:
    """Save ``fig`` as ``path`` with each suffix in ``formats``; close it; return paths.

    The bounding box is tight, so a legend placed outside the axes is kept.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    out = []
    with style():
        fig.tight_layout()
        for fmt in formats:
            p = path.with_suffix("." + fmt.lstrip("."))
            fig.savefig(p, bbox_inches="tight", metadata=_metadata(fmt))
            out.append(p)
    plt.close(fig)
    return out


def _metadata(fmt: str) -> dict | None:
    # no creation date / software version in the file: same data, same bytes
    fmt = fmt.lstrip(".").lower()
    if fmt == "svg":
        return {"Date": None}
    if fmt == "pdf":
        return {"CreationDate": None}
    return None


def frf_db(H: np.ndarray) -> np.ndarray:
    """Magnitude in dB (``20 log10 |H|``), floored to avoid the log of zero."""
    return 20 * np.log10(np.maximum(np.abs(H), 1e-300))


def freq_grid(fmin: float, fmax: float, n: int = 2000) -> np.ndarray:
    """``n`` log-spaced frequencies (Hz) from ``fmin`` to ``fmax``: dense at low frequency.

    A linear grid of the same size leaves the first beam modes (6.5 and 26 Hz) a few
    points each; log spacing gives every decade the same number of points.
    """
    if not 0 < fmin < fmax:
        raise ValueError(f"freq_grid: need 0 < fmin < fmax, got {fmin}, {fmax}")
    return np.geomspace(float(fmin), float(fmax), int(n))


def frf_axes(ax, ylabel: str = "|H| (dB re 1 V/V)", log: bool = True) -> None:
    """Label a frequency-response axis: frequency in Hz, logarithmic by default."""
    if log:
        ax.set_xscale("log")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel(ylabel)


def mark_band(ax, lo: float, hi: float, label: str | None = None,
              color: str = "C2") -> None:
    """Shade the excitation / disturbance band ``[lo, hi]`` Hz and name it in the legend."""
    xmin = ax.get_xlim()[0] if ax.get_xscale() == "log" else lo
    lo_ = max(lo, xmin) if ax.get_xscale() == "log" else lo
    if label is None:
        label = f"disturbance band {lo:g}-{hi:g} Hz"
    ax.axvspan(lo_, hi, color=color, alpha=0.08, lw=0, zorder=0, label=label)


def mark_natural_frequencies(ax, freqs_hz: Sequence[float], fmax: float | None = None,
                             label: str = "natural frequencies", numbers: bool = True,
                             max_labels: int = 12) -> None:
    """Thin vertical lines at ``freqs_hz``, each labelled with its value (Hz) at the top.

    One legend entry (``label``) for all lines; at most ``max_labels`` numbers are written
    (the lowest ones) so the top of the axes stays readable.
    """
    fs = [float(f) for f in freqs_hz if np.isfinite(f) and f > 0
          and (fmax is None or f <= fmax)]
    if not fs:
        return
    trans = transforms.blended_transform_factory(ax.transData, ax.transAxes)
    for i, f in enumerate(fs):
        ax.axvline(f, color="0.55", lw=0.6, ls=":", zorder=0.5,
                   label=label if i == 0 else None)
        if numbers and i < max_labels:
            ax.text(f, 1.0, f" {f:.3g}", transform=trans, rotation=90, va="bottom",
                    ha="center", fontsize=6.5, color="0.35", clip_on=False)


_MODE_WORDS = {"none": "no fault", "nominal": "nominal", "open loop": "open loop",
               "open_loop": "open loop"}


def mode_label(name: str) -> str:
    """Readable name of a fault mode: ``none`` -> "no fault", ``u1+u2`` -> "u1+u2 failed".

    Actuator modes (``u1``, ``u1+u2``) read "... failed"; other names (parametric cases such
    as ``added_mass``) get their underscores replaced by spaces.
    """
    s = str(name)
    if s in _MODE_WORDS:
        return _MODE_WORDS[s]
    parts = s.split("+")
    if all(p.startswith("u") and p[1:].isdigit() for p in parts):
        return f"{s} failed"
    return s.replace("_", " ")


def legend(ax, outside: bool = False, **kw):
    """A legend that covers no data: outside to the right, or ``loc="best"`` with a frame."""
    if outside:
        kw.setdefault("loc", "upper left")
        kw.setdefault("bbox_to_anchor", (1.01, 1.0))
        kw.setdefault("borderaxespad", 0.0)
    else:
        kw.setdefault("loc", "best")
    kw.setdefault("framealpha", 0.85)
    return ax.legend(**kw)


def natural_frequencies_of(sys, max_damping: float = 0.3) -> list[float]:
    """Natural frequencies (Hz) of the lightly damped poles of an LTI ``sys`` (ct or dt).

    Poles with damping ratio above ``max_damping`` (anti-aliasing filters, real poles) are
    left out; each conjugate pair is counted once.
    """
    A = np.asarray(sys.A, float)
    if A.size == 0:
        return []
    p = np.linalg.eigvals(A)
    dt = sys.dt if sys.isdtime(strict=True) else None
    if dt:
        p = p[np.abs(p) > 0]
        p = np.log(p.astype(complex)) / float(dt)
    p = p[p.imag > 0]
    wn = np.abs(p)
    zeta = -p.real / np.maximum(wn, 1e-300)
    keep = (zeta < max_damping) & (wn > 0)
    return sorted(float(w / (2 * np.pi)) for w in wn[keep])
