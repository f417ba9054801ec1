"""Weights of the output-feedback cost (eq. 2-5 / 3-6).

.. math::

    J = \\int_0^\\infty \\Big( x^T \\begin{bmatrix} C \\\\ [I\\;0] \\end{bmatrix}^T
        \\begin{bmatrix} W_s & 0 \\\\ 0 & W_m \\end{bmatrix}
        \\begin{bmatrix} C \\\\ [I\\;0] \\end{bmatrix} x + u^T R u \\Big) dt      (2-5)

``W_s`` penalises the sensor signals ``y = C x`` (eq. 3-6 keeps only this term) and
``W_m`` the generalised coordinates ``q`` (the ``[I 0]`` block picks ``q`` out of
``x = [q, qdot, ...]``). :func:`state_weight` builds ``Q = C^T W_s C + [I 0]^T W_m [I 0]``.
"""

from __future__ import annotations

import control
import numpy as np

from .._validation import as_matrix
from ..exceptions import ModelError

__all__ = ["check_weight", "modal_selector", "state_weight"]


def check_weight(
    W: object, name: str, size: int, *, positive: bool = False, rtol: float = 1e-10
) -> np.ndarray:
    """Return ``W`` as a symmetric ``size x size`` matrix, or raise :class:`ModelError`.

    A scalar means ``W * I``, a vector a diagonal matrix. ``positive=True`` demands
    positive definiteness (control weights ``R``), otherwise semi-definiteness.
    Asymmetry beyond rounding and negative eigenvalues (relative to the largest
    magnitude) are rejected with a message naming ``name`` and the eigenvalue.
    """
    arr = np.asarray(W, dtype=float)
    if arr.ndim == 0:
        arr = float(arr) * np.eye(size)
    elif arr.ndim == 1:
        if arr.size != size:
            raise ModelError(f"{name} must have {size} diagonal entries, got {arr.size}")
        arr = np.diag(arr)
    arr = as_matrix(arr, name, (size, size))
    scale = max(float(np.max(np.abs(arr))) if arr.size else 0.0, np.finfo(float).tiny)
    if np.max(np.abs(arr - arr.T), initial=0.0) > 1e-9 * scale:
        raise ModelError(f"{name} must be symmetric")
    arr = (arr + arr.T) / 2
    if size == 0:
        return arr
    eig = np.linalg.eigvalsh(arr)
    if positive:
        if eig[0] <= rtol * scale or np.max(np.abs(arr)) == 0:
            raise ModelError(
                f"{name} must be positive definite, smallest eigenvalue is {eig[0]:.3g}"
            )
    elif eig[0] < -rtol * scale:
        raise ModelError(
            f"{name} is indefinite: smallest eigenvalue {eig[0]:.3g} < 0 "
            "(weights must be positive semi-definite)"
        )
    return arr


def _n_coordinates(sys: control.StateSpace) -> int | None:
    """Number of generalised coordinates ``q1..qN`` (or ``eta1..etaN``) leading the state."""
    labels = list(sys.state_labels)
    for prefix in ("q", "eta"):
        k = 0
        while k < len(labels) and labels[k] == f"{prefix}{k + 1}":
            k += 1
        if k:
            return k
    return None


def modal_selector(n_states: int, n_modes: int) -> np.ndarray:
    """The ``[I 0]`` block of eq. 2-5: ``n_modes x n_states`` picking ``q`` out of ``x``."""
    if not 0 < n_modes <= n_states:
        raise ModelError(f"n_modes must be in 1..{n_states}, got {n_modes}")
    return np.eye(n_modes, n_states)


def state_weight(
    sys: control.StateSpace | np.ndarray,
    Ws: object = 1.0,
    Wm: object | None = None,
    *,
    n_modes: int | None = None,
    n_states: int | None = None,
) -> np.ndarray:
    """State weight ``Q = C^T W_s C + [I 0]^T W_m [I 0]`` of eq. 2-5 (eq. 3-6 if ``Wm`` is None).

    Parameters
    ----------
    sys : StateSpace or array
        The plant (its ``C`` is used; the number of coordinates ``q`` is read from the
        state labels ``q1..qN`` / ``eta1..etaN``), or the output matrix ``C`` itself.
    Ws : scalar, vector or matrix
        Sensor penalty (``p x p``), positive semi-definite. Scalar -> ``Ws * I``.
    Wm : scalar, vector or matrix, optional
        Modal penalty on ``q`` (``N x N``), positive semi-definite.
    n_modes : int, optional
        Number of coordinates ``q`` when they cannot be read from labels.
    n_states : int, optional
        State dimension when ``sys`` is a matrix ``C`` (defaults to ``C.shape[1]``).

    Returns
    -------
    ndarray
        ``n x n`` symmetric positive semi-definite ``Q``.

    Examples
    --------
    >>> from ftavc.models import preset
    >>> sys = preset("m1", n_modes=3).statespace()
    >>> Q = state_weight(sys, Ws=1.0, Wm=1e3)
    >>> Q.shape
    (6, 6)
    """
    if isinstance(sys, control.StateSpace):
        C = np.asarray(sys.C, float)
        n = sys.nstates
        nq = n_modes if n_modes is not None else _n_coordinates(sys)
    else:
        C = as_matrix(sys, "C")
        n = C.shape[1] if n_states is None else int(n_states)
        if C.shape[1] != n:
            raise ModelError(f"C has {C.shape[1]} columns but n_states = {n}")
        nq = n_modes
    Ws_m = check_weight(Ws, "Ws", C.shape[0])
    Q = C.T @ Ws_m @ C
    if Wm is not None:
        if nq is None:
            raise ModelError(
                "Wm given but the number of modal coordinates is unknown: pass n_modes "
                "(state labels are not q1..qN)"
            )
        Wm_m = check_weight(Wm, "Wm", int(nq))
        S = modal_selector(n, int(nq))
        Q = Q + S.T @ Wm_m @ S
    return (Q + Q.T) / 2
