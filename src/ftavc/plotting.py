"""Figure helpers shared by the CLI and the studies (matplotlib, Agg backend)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

STYLE = {
    "figure.dpi": 110,
    "savefig.dpi": 130,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "font.size": 9,
    "axes.titlesize": 10,
    "legend.fontsize": 8,
    "legend.frameon": False,
}


def figure(nrows: int = 1, ncols: int = 1, **kw):
    """A styled figure and axes (``plt.subplots`` with the project style)."""
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(nrows, ncols, **kw)
    return fig, axes


def save(fig, path: str | Path, formats: Sequence[str] = ("png",)) -> list[Path]:
    """Save ``fig`` as ``path`` with each suffix in ``formats``; close it; return paths."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    out = []
    with plt.rc_context(STYLE):
        fig.tight_layout()
        for fmt in formats:
            p = path.with_suffix("." + fmt.lstrip("."))
            fig.savefig(p)
            out.append(p)
    plt.close(fig)
    return out


def frf_db(H: np.ndarray) -> np.ndarray:
    """Magnitude in dB, floored to avoid log of zero."""
    return 20 * np.log10(np.maximum(np.abs(H), 1e-300))
