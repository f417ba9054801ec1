"""Input checks shared by every module.

Each check raises :class:`ftavc.exceptions.ModelError` with a sentence that names the
argument (``name``) and the reason, so that bad input never fails silently. The size
guard (:func:`check_memory` with the estimates :func:`array_bytes` and
:func:`beam_model_bytes`) raises :class:`ftavc.exceptions.ResourceError` naming the
estimate and the machine's available memory, before anything is allocated.

python-control is imported only where a StateSpace is checked, so that importing this
module (and ``ftavc.cli``) stays light.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .exceptions import ModelError, ResourceError

if TYPE_CHECKING:  # pragma: no cover
    import control

__all__ = [
    "array_bytes",
    "as_matrix",
    "as_vector",
    "available_memory",
    "beam_model_bytes",
    "check_finite",
    "check_memory",
    "check_positive",
    "check_statespace",
    "format_bytes",
    "is_discrete",
    "sample_time",
]


def check_finite(value: np.ndarray, name: str) -> np.ndarray:
    """Raise if ``value`` has a NaN or infinite entry."""
    arr = np.asarray(value)
    if arr.size and not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ModelError(f"{name} has a non-finite entry at index {tuple(int(i) for i in bad)}")
    return arr


def as_matrix(
    value: object, name: str, shape: tuple[int | None, int | None] | None = None
) -> np.ndarray:
    """Convert to a finite 2-D float array, checking its shape.

    ``shape`` entries that are ``None`` are not checked.
    """
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:
        arr = arr.reshape(-1, 1) if shape is None or shape[1] == 1 else arr.reshape(1, -1)
    if arr.ndim != 2:
        raise ModelError(f"{name} must be a 2-D matrix, got an array with {arr.ndim} dimensions")
    if shape is not None:
        for axis, want in enumerate(shape):
            if want is not None and arr.shape[axis] != want:
                raise ModelError(
                    f"{name} must have shape {tuple('*' if s is None else s for s in shape)}, "
                    f"got {arr.shape}"
                )
    check_finite(arr, name)
    return arr


def as_vector(value: object, name: str, length: int | None = None) -> np.ndarray:
    """Convert to a finite 1-D float array, checking its length."""
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.ndim != 1:
        raise ModelError(f"{name} must be a vector, got shape {arr.shape}")
    if length is not None and arr.size != length:
        raise ModelError(f"{name} must have {length} entries, got {arr.size}")
    check_finite(arr, name)
    return arr


def check_positive(value: float | Sequence[float], name: str, *, allow_zero: bool = False) -> None:
    """Raise unless every entry of ``value`` is finite and > 0 (or >= 0)."""
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"{name} must be finite, got {value!r}")
    if allow_zero:
        if np.any(arr < 0):
            raise ModelError(f"{name} must be non-negative, got {value!r}")
    elif np.any(arr <= 0):
        raise ModelError(f"{name} must be positive, got {value!r}")


# sample time: implemented here (foundation layer), public home ftavc.lti
_DT_TRUE = "dt=True (unspecified sample time) is not accepted; give the sample time in seconds"


def sample_time(sys: Any) -> float | None:
    """Sample time in seconds of ``sys`` (or of a bare ``dt`` value); ``None`` if continuous.

    Parameters
    ----------
    sys : StateSpace, TransferFunction, or the ``dt`` value itself (``0``, ``None``, ``False``,
        a positive number)

    Returns
    -------
    float or None
        ``None`` for continuous time (``dt`` of ``0``, ``None`` or ``False``), else ``float(dt)``.

    Raises
    ------
    ModelError
        For ``dt=True`` (discrete with unspecified sample time), a negative, NaN or infinite
        ``dt``, or a ``dt`` that is not a number.
    """
    dt = getattr(sys, "dt", sys)
    if dt is None or dt is False:
        return None
    if dt is True:
        raise ModelError(_DT_TRUE)
    try:
        value = float(dt)
    except (TypeError, ValueError):
        raise ModelError(f"dt must be a number of seconds, 0 or None, got {dt!r}") from None
    if not math.isfinite(value) or value < 0:
        raise ModelError(f"dt must be finite and >= 0 (0 = continuous), got {dt!r}")
    return None if value == 0 else value


def is_discrete(sys: Any) -> bool:
    """True for a discrete-time ``sys`` with a sample time (see :func:`sample_time`).

    Raises :class:`~ftavc.exceptions.ModelError` for ``dt=True``.
    """
    return sample_time(sys) is not None


def check_statespace(sys: object, name: str = "sys") -> control.StateSpace:
    """Return ``sys`` as a StateSpace with finite matrices, or raise.

    Accepts python-control ``StateSpace`` objects (the project's model type at every
    API boundary).
    """
    import control

    if not isinstance(sys, control.StateSpace):
        raise ModelError(
            f"{name} must be a python-control StateSpace, got {type(sys).__name__}"
        )
    for label, mat in (("A", sys.A), ("B", sys.B), ("C", sys.C), ("D", sys.D)):
        check_finite(np.asarray(mat), f"{name}.{label}")
    if sys.nstates == 0:
        raise ModelError(f"{name} has no states")
    return sys


# --------------------------------------------------------------------------------------
# Size guard
# --------------------------------------------------------------------------------------

def format_bytes(n: float) -> str:
    """``1536 -> '1.5 KiB'`` (binary units)."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} PiB"  # pragma: no cover


def available_memory() -> int | None:
    """Memory available to a new allocation, in bytes (``MemAvailable`` on Linux).

    Falls back to ``os.sysconf`` (free physical pages); ``None`` if unknown.
    """
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return None


def array_bytes(*shapes: Sequence[int] | int, itemsize: int = 8) -> int:
    """Bytes of float64 (``itemsize``) arrays of the given shapes (an int = a vector)."""
    total = 0
    for shp in shapes:
        n = 1
        for d in np.atleast_1d(np.asarray(shp, dtype=np.int64)):
            n *= int(d)
        total += n * itemsize
    return total


def beam_model_bytes(n_modes: int) -> int:
    """Peak memory estimate of building an ``n_modes`` beam model and its StateSpace.

    Four ``n x n`` matrices (mass, stiffness, damping, eigenvectors) plus three
    ``2n x 2n`` ones (``A``, the block-assembly temporary and python-control's copy).
    """
    n = int(n_modes)
    return array_bytes(*([(n, n)] * 4 + [(2 * n, 2 * n)] * 3))


def check_memory(nbytes: int, what: str, fraction: float = 0.8) -> None:
    """Raise :class:`ResourceError` if ``nbytes`` exceeds ``fraction`` of the available memory.

    The message names both numbers, e.g. ``"a 100000-mode beam model needs about
    1.2 TiB, more than the 18.6 GiB this machine has available"``. Unknown available
    memory passes.
    """
    avail = available_memory()
    if avail is not None and nbytes > fraction * avail:
        raise ResourceError(f"{what} needs about {format_bytes(nbytes)}, more than the "
                            f"{format_bytes(fraction * avail)} this machine has available "
                            f"({fraction:.0%} of {format_bytes(avail)} free memory)")
