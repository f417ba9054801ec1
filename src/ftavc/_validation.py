"""Input checks shared by every module.

Each check raises :class:`ftavc.exceptions.ModelError` with a sentence that names the
argument (``name``) and the reason, so that bad input never fails silently.
"""

from __future__ import annotations

from collections.abc import Sequence

import control
import numpy as np

from .exceptions import ModelError

__all__ = [
    "as_matrix",
    "as_vector",
    "check_finite",
    "check_positive",
    "check_statespace",
    "is_discrete",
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


def is_discrete(sys: control.StateSpace) -> bool:
    """True for a discrete-time system (``dt`` is a positive number or ``True``)."""
    dt = sys.dt
    return dt is not None and dt is not False and dt != 0


def check_statespace(sys: object, name: str = "sys") -> control.StateSpace:
    """Return ``sys`` as a StateSpace with finite matrices, or raise.

    Accepts python-control ``StateSpace`` objects (the project's model type at every
    API boundary).
    """
    if not isinstance(sys, control.StateSpace):
        raise ModelError(
            f"{name} must be a python-control StateSpace, got {type(sys).__name__}"
        )
    for label, mat in (("A", sys.A), ("B", sys.B), ("C", sys.C), ("D", sys.D)):
        check_finite(np.asarray(mat), f"{name}.{label}")
    if sys.nstates == 0:
        raise ModelError(f"{name} has no states")
    return sys
