"""Rank and zero decisions that do not depend on rounding luck (issue 12).

The nominal relative tolerance decides, but a normalised singular value within a guard factor
(default 100) of it means there is no clear gap: a :class:`~ftavc.exceptions.DesignError`
names the singular values instead of returning a rank that may flip with the 16th digit on
another CPU or BLAS kernel.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..exceptions import DesignError

__all__ = ["GAP_BAND", "gap_rank", "is_negligible"]

#: Guard band of the rank decisions: a normalised singular value within this factor of the
#: tolerance (above or below) is "no clear gap".
GAP_BAND = 100.0


def gap_rank(
    sv: Sequence[float] | np.ndarray, tol: float, what: str, *, scale: float | None = None,
    band: float = GAP_BAND,
) -> int:
    """Number of singular values above ``tol * scale`` (default ``scale = sv[0]``), refusing
    when the decision is not clear.

    Parameters
    ----------
    sv : singular values (any order)
    tol : nominal relative tolerance
    what : the matrix, named in the error (e.g. ``"C F"``)
    scale : reference size (default the largest singular value)
    band : guard factor: every ``sv / scale`` must lie outside ``[tol / band, tol * band]``

    Raises
    ------
    DesignError
        A normalised singular value falls in the guard band: the rank depends on rounding.
        The message lists the normalised singular values.
    """
    v = np.sort(np.abs(np.asarray(sv, float)))[::-1]
    if v.size == 0:
        return 0
    ref = float(v[0]) if scale is None else float(scale)
    if ref <= 0:
        return 0
    r = v / ref
    amb = (r > tol / band) & (r < tol * band)
    if np.any(amb):
        raise DesignError(
            f"rank of {what} is not clear: normalised singular values "
            f"{', '.join(f'{x:.3g}' for x in r)} have no gap around the tolerance {tol:g} "
            f"(guard band x{band:g}); the decision would depend on rounding"
        )
    return int(np.sum(r > tol))


def is_negligible(value: float, scale: float, tol: float, what: str, *,
                  band: float = GAP_BAND) -> bool:
    """``value <= tol * scale`` with the guard band of :func:`gap_rank` (one value)."""
    if scale <= 0:
        return True
    return gap_rank([value], tol, what, scale=scale, band=band) == 0
