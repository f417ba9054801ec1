"""Model-order reduction: truncation, static residualisation, balanced reduction.

* :func:`truncate` keeps a subset of states.
* :func:`residualize` removes states by static condensation (their derivative set to
  zero in continuous time, their value held in discrete time), which keeps the DC gain
  and produces a feed-through ``D = D - C_2 A_22^{-1} B_2`` (ct) or
  ``D + C_2 (I - A_22)^{-1} B_2`` (dt). On a strain-rate model in modal coordinates
  the static part of the removed modes' velocities is zero, so ``D`` stays 0 exactly;
  strain outputs, balanced residualisation and identified models give ``D != 0``.
* :func:`modal_reduction` applies either to whole structural modes of a beam.
* :func:`balanced_reduction` calls SLICOT (``AB09AD`` balanced truncation, ``AB09BD``
  singular-perturbation approximation) with ``dico`` taken from ``sys.dt``.
  python-control's ``balred`` always passes ``dico='C'`` and so silently reduces a
  discrete model as if it were continuous; this function does not.
"""

from __future__ import annotations

from collections.abc import Sequence

import control
import numpy as np
import slycot

from .._validation import check_statespace, is_discrete
from ..exceptions import ModelError
from ..lti import balance
from .beam import PiezoBeam

__all__ = ["balanced_reduction", "modal_reduction", "residualize", "truncate"]


def _check_keep(sys: control.StateSpace, keep: Sequence[int]) -> np.ndarray:
    idx = np.asarray(list(keep), dtype=int)
    if idx.size == 0:
        raise ModelError("keep must name at least one state")
    if np.any(idx < 0) or np.any(idx >= sys.nstates):
        raise ModelError(f"keep has a state index outside 0..{sys.nstates - 1}")
    if np.unique(idx).size != idx.size:
        raise ModelError("keep names a state twice")
    return idx


def _split(sys: control.StateSpace, keep: Sequence[int]):
    idx = _check_keep(sys, keep)
    rest = np.setdiff1d(np.arange(sys.nstates), idx)
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    return idx, rest, A, B, C, D


def _rebuild(sys, A, B, C, D, states) -> control.StateSpace:
    return control.ss(
        A, B, C, D, sys.dt, inputs=list(sys.input_labels), outputs=list(sys.output_labels),
        states=states, name=f"{sys.name}_r",
    )


def truncate(sys: control.StateSpace, keep: Sequence[int]) -> control.StateSpace:
    """Keep only the states ``keep`` (no correction of the DC gain)."""
    check_statespace(sys)
    idx, _, A, B, C, D = _split(sys, keep)
    labels = [sys.state_labels[i] for i in idx]
    return _rebuild(sys, A[np.ix_(idx, idx)], B[idx], C[:, idx], D, labels)


def residualize(sys: control.StateSpace, keep: Sequence[int]) -> control.StateSpace:
    """Remove the states not in ``keep`` by static condensation (see module docstring)."""
    check_statespace(sys)
    idx, rest, A, B, C, D = _split(sys, keep)
    A11, A12 = A[np.ix_(idx, idx)], A[np.ix_(idx, rest)]
    A21, A22 = A[np.ix_(rest, idx)], A[np.ix_(rest, rest)]
    B1, B2, C1, C2 = B[idx], B[rest], C[:, idx], C[:, rest]
    if rest.size == 0:
        return truncate(sys, keep)
    M = (np.eye(rest.size) - A22) if is_discrete(sys) else -A22
    cond = np.linalg.cond(M)
    if not np.isfinite(cond) or cond > 1e12:
        raise ModelError(
            f"residualize: the removed block is singular (condition number {cond:.2e}); "
            "choose other states to remove"
        )
    X = np.linalg.solve(M, np.hstack([A21, B2]))
    K21, KB = X[:, : idx.size], X[:, idx.size:]
    Ar = A11 + A12 @ K21
    Br = B1 + A12 @ KB
    Cr = C1 + C2 @ K21
    Dr = D + C2 @ KB
    labels = [sys.state_labels[i] for i in idx]
    return _rebuild(sys, Ar, Br, Cr, Dr, labels)


def modal_reduction(
    beam: PiezoBeam, keep_modes: int | Sequence[int], method: str = "residualize"
) -> control.StateSpace:
    """Reduce a beam model to some of its structural modes.

    Parameters
    ----------
    beam : PiezoBeam
    keep_modes : int or sequence of int
        The number of lowest modes to keep, or 1-based mode numbers.
    method : {"truncate", "residualize"}
        ``residualize`` adds the static contribution of the removed modes (eq. of
        static correction, the removed modes' accelerations and velocities set to 0).
    """
    sysm = beam.modal_statespace()
    n = beam.n_modes
    modes = list(range(1, keep_modes + 1)) if isinstance(keep_modes, int) else list(keep_modes)
    if not modes or min(modes) < 1 or max(modes) > n:
        raise ModelError(f"keep_modes must be between 1 and {n}, got {keep_modes!r}")
    keep = [m - 1 for m in modes] + [n + m - 1 for m in modes]
    if method == "truncate":
        return truncate(sysm, keep)
    if method == "residualize":
        return residualize(sysm, keep)
    raise ModelError(f"method must be 'truncate' or 'residualize', got {method!r}")


def _spa(sys: control.StateSpace, order: int, eq: str, dico: str):
    """Singular-perturbation approximation (continuous or discrete).

    slycot 0.7.1's ``ab09bd`` corrupts the heap (reproducible segmentation fault /
    ``free(): invalid next size``, seen with ``dico='D'`` at 24 states and with
    ``dico='C'`` above ~40 states), so SPA is done in two exact steps:
    square-root balanced truncation (AB09AD) to the minimal part (Hankel singular
    values above ``1e-13 * hsv[0]``), which is a balanced realization, then static
    residualisation of the weak balanced states (``dx2/dt = 0``, or
    ``x2[k+1] = x2[k]`` in discrete time).
    """
    n, m, p = sys.nstates, sys.ninputs, sys.noutputs
    A, B, C = (np.array(mat, dtype=float, order="F") for mat in (sys.A, sys.B, sys.C))
    hsv = slycot.ab09ad(dico, "B", eq, n, m, p, A.copy("F"), B.copy("F"), C.copy("F"), nr=n)[-1]
    k = max(order, int(np.sum(hsv > 1e-13 * hsv[0])))
    nk, Ak, Bk, Ck, _ = slycot.ab09ad(dico, "B", eq, n, m, p, A, B, C, nr=k)
    bal = control.ss(Ak[:nk, :nk], Bk[:nk], Ck[:, :nk], np.asarray(sys.D, float), sys.dt)
    red = residualize(bal, list(range(min(order, nk))))
    return red.nstates, np.asarray(red.A), np.asarray(red.B), np.asarray(red.C), \
        np.asarray(red.D), np.asarray(hsv)


def balanced_reduction(
    sys: control.StateSpace, order: int, method: str = "truncate", equilibrate: bool = False
) -> tuple[control.StateSpace, np.ndarray]:
    """Balanced reduction of a stable model, continuous or discrete by ``sys.dt``.

    Parameters
    ----------
    sys : StateSpace
        Stable model (all poles in the open left half plane / inside the unit circle).
    order : int
        Order of the reduced model.
    method : {"truncate", "residualize"}
        ``truncate``: square-root balanced truncation (SLICOT AB09AD), ``D`` unchanged;
        ``residualize``: singular perturbation approximation (SLICOT AB09AD balancing +
        static residualisation of the weak states; slycot's AB09BD wrapper corrupts
        memory), matches the DC gain, gives ``D != 0``.
    equilibrate : bool
        Let SLICOT scale ``(A, B, C)`` first. Off by default: with scaling, AB09BD
        (discrete SPA) was seen to return an unstable model from a stable 24-state beam
        model. The result is always checked: an unstable reduced model from a stable
        one is retried without scaling, then rejected.

    Returns
    -------
    reduced : StateSpace
    hsv : ndarray
        Hankel singular values of ``sys``.
    """
    check_statespace(sys)
    n, m, p = sys.nstates, sys.ninputs, sys.noutputs
    if not (1 <= order <= n):
        raise ModelError(f"order must be between 1 and {n}, got {order}")
    poles = np.linalg.eigvals(np.asarray(sys.A))
    dico = "D" if is_discrete(sys) else "C"
    unstable = np.abs(poles) >= 1 if dico == "D" else poles.real >= 0
    if np.any(unstable):
        raise ModelError(
            f"balanced_reduction needs a stable model; {int(unstable.sum())} poles are not stable "
            f"(e.g. {poles[unstable][0]:.4g})"
        )
    if method not in ("truncate", "residualize"):
        raise ModelError(f"method must be 'truncate' or 'residualize', got {method!r}")
    # diagonal pre-scaling of the states (a similarity: Hankel singular values are
    # unchanged in exact arithmetic); raw beam models have |C| ~ 1e14 with anti-aliasing
    # filters and SLICOT's Gramians lose ~2 digits without it
    scale = balance(np.asarray(sys.A, float))
    scaled = control.ss(
        np.asarray(sys.A) * (1 / scale)[:, None] * scale[None, :],
        np.asarray(sys.B) / scale[:, None], np.asarray(sys.C) * scale[None, :], sys.D, sys.dt,
    )
    for eq in (("S", "N") if equilibrate else ("N",)):
        A, B, C, D = (np.array(mat, dtype=float, order="F")
                      for mat in (scaled.A, scaled.B, scaled.C, scaled.D))
        if method == "truncate":
            nr, Ar, Br, Cr, hsv = slycot.ab09ad(dico, "B", eq, n, m, p, A, B, C, nr=order)
            Dr = np.asarray(sys.D, float)
        else:
            nr, Ar, Br, Cr, Dr, hsv = _spa(scaled, order, eq, dico)
        pr = np.linalg.eigvals(Ar[:nr, :nr])
        if np.all(np.abs(pr) < 1) if dico == "D" else np.all(pr.real < 0):
            break
    else:
        raise ModelError(
            f"balanced_reduction ({method}) returned an unstable model of order {nr}; "
            "try method='truncate' or another order"
        )
    if nr != order:
        raise ModelError(
            f"balanced_reduction: SLICOT returned order {nr} instead of {order} (the model is "
            "nearly non-minimal; ask for a lower order)"
        )
    red = control.ss(
        Ar[:nr, :nr], Br[:nr], Cr[:, :nr], Dr, sys.dt, inputs=list(sys.input_labels),
        outputs=list(sys.output_labels), name=f"{sys.name}_bal{nr}",
    )
    return red, np.asarray(hsv)
