"""What every study run writes: ``timeseries.npz``, ``summary.json``, figures.

``timeseries.npz`` layout (one file per run; the primary run's is ``timeseries.npz``,
the others ``timeseries_<variant>.npz``):

==================  ==============  =====================================================
key                 shape           meaning
==================  ==============  =====================================================
``t``               (n,)            time (s)
``mode``            (n,) int        fault-mode code (bit k set = fault with bit k flagged)
``mode_codes``      (m,) int        the codes the run can take ...
``mode_names``      (m,) str        ... and their names (``none``, ``u1``, ``u1+u2``, ...)
``residual``        (n, k)          continuous residual per monitored fault
``threshold``       (k,)            detection thresholds
``discrete``        (n, k) bool     discrete residual vector (eq. 2-16 / 3-21)
``fault_active``    (n, k) bool     injected faults, one column per monitored fault
``fault_names``     (k,) str        fault names (``u1``, ``u2``, ``mass``)
``fault_bits``      (k,) int        the mode bit each fault column corresponds to
``y``               (n, ny)         sensor signals (V)
``u_cmd``           (n, nu)         actuator commands (V) when available
``u_applied``       (n, nu)         what reached the structure (V) when available
==================  ==============  =====================================================
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..plotting import figure, save

__all__ = ["REQUIRED_ARRAYS", "save_timeseries", "load_timeseries", "jsonable", "write_json",
           "run_figure"]

REQUIRED_ARRAYS = ("t", "mode", "mode_codes", "mode_names", "residual", "threshold",
                   "fault_active", "fault_names", "fault_bits")


def save_timeseries(path: str | Path, arrays: Mapping[str, Any]) -> Path:
    missing = [k for k in REQUIRED_ARRAYS if k not in arrays]
    if missing:
        raise ValueError(f"time series lacks {missing}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    out = {}
    for k, v in arrays.items():
        a = np.asarray(v)
        if a.dtype.kind in "OU":
            a = np.asarray([str(x) for x in np.ravel(a)], dtype=str).reshape(a.shape)
        out[k] = a
    np.savez_compressed(path, **out)
    return path


def save_timeseries_mat(path: str | Path, arrays: Mapping[str, Any]) -> Path:
    """The same arrays as a MATLAB ``.mat`` file (``scipy.io.savemat``, v5 format).

    Names are kept (``t``, ``mode``, ``residual``, ``fault_active``, ...); string arrays
    become MATLAB char matrices; booleans are stored as uint8.
    """
    import scipy.io

    path = Path(path)
    out = {}
    for k, v in arrays.items():
        a = np.asarray(v)
        if a.dtype.kind in "OU":
            a = np.asarray([str(x) for x in np.ravel(a)], dtype=str)
        elif a.dtype.kind == "b":
            a = a.astype(np.uint8)
        out[k] = a
    scipy.io.savemat(path, out, do_compression=True, oned_as="column")
    return path


def load_timeseries(path: str | Path) -> dict[str, np.ndarray]:
    with np.load(Path(path), allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def jsonable(obj: Any) -> Any:
    """Plain JSON types; non-finite floats become ``None``."""
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | set):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, complex | np.complexfloating):
        return {"re": jsonable(obj.real), "im": jsonable(obj.imag)}
    if obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, Path):
        return str(obj)
    return str(obj)


def write_json(path: str | Path, obj: Any) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(jsonable(obj), indent=2, allow_nan=False) + "\n",
                    encoding="utf-8")
    return path


def _decimate(n: int, limit: int = 8000) -> slice:
    return slice(None, None, max(1, n // limit))


def run_figure(arrays: Mapping[str, Any], title: str, path: str | Path,
               sensor: int = 0) -> list[Path]:
    """The dissertation's four-panel time history (Figures 2-5, 3-5, 3-8, 4-5, 5-9).

    (a) injected faults, (b) a sensor signal, (c) continuous residuals with thresholds,
    (d) fault mode.
    """
    t = np.asarray(arrays["t"])
    sl = _decimate(t.size)
    fa = np.asarray(arrays["fault_active"], float)
    names = [str(x) for x in arrays["fault_names"]]
    r = np.asarray(arrays["residual"], float)
    thr = np.atleast_1d(np.asarray(arrays["threshold"], float))
    mode = np.asarray(arrays["mode"])
    codes = [int(c) for c in arrays["mode_codes"]]
    mnames = [str(x) for x in arrays["mode_names"]]
    y = np.asarray(arrays.get("y", np.zeros((t.size, 0))), float)
    fig, ax = figure(4, 1, figsize=(7.5, 7.5), sharex=True)
    colors = ["C0", "C1", "C2", "C3", "C4", "C5"]
    for j, nm in enumerate(names):
        ax[0].step(t[sl], fa[sl, j] * (1 - 0.08 * j), where="post", color=colors[j % 6],
                   label=nm)
    ax[0].set_ylabel("fault injected")
    ax[0].set_ylim(-0.1, 1.2)
    ax[0].set_yticks([0, 1], ["off", "on"])  # traces offset slightly so they stay apart
    ax[0].legend(ncol=max(1, len(names)), loc="upper left")
    ax[0].set_title(title)
    if y.size:
        ax[1].plot(t[sl], y[sl, sensor], lw=0.6, color="0.25")
        ax[1].set_ylabel(f"sensor y{sensor + 1} (V)")
    for j, nm in enumerate(names):
        if r.size:
            ax[2].plot(t[sl], r[sl, j], lw=0.8, color=colors[j % 6], label=f"r {nm}")
        if j < thr.size:
            ax[2].axhline(thr[j], color=colors[j % 6], ls="--", lw=0.8)
    ax[2].set_ylabel("continuous residual")
    if r.size and thr.size and np.all(np.isfinite(r)) and np.all(np.isfinite(thr)):
        top = float(np.max(np.abs(r)))
        low = float(np.min(thr))
        if low > 0 and top / low > 10:  # keep every threshold crossing visible
            if float(np.min(r)) >= 0:
                ax[2].set_yscale("log")
                ax[2].set_ylim(bottom=low / 30)
            else:
                ax[2].set_yscale("symlog", linthresh=low)
    ax[2].legend(ncol=max(1, len(names)), loc="upper left")
    pos = {c: i for i, c in enumerate(codes)}
    ax[3].step(t[sl], [pos.get(int(c), -1) for c in mode[sl]], where="post", color="k")
    ax[3].set_yticks(range(len(codes)), mnames)
    ax[3].set_ylim(-0.5, len(codes) - 0.5)
    ax[3].set_ylabel("fault mode")
    ax[3].set_xlabel("time (s)")
    return save(fig, path, ("png",))
