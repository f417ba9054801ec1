"""Sample-time helpers: the one place that reads python-control's ``dt`` convention.

python-control encodes the time base in ``sys.dt``: ``0`` continuous, ``None`` unspecified
(treated as continuous here), a positive float the sample time in seconds, and ``True`` a
discrete system with an unspecified sample time. ``True`` is refused: every discrete model in
ftavc carries its sample time, because fault directions, ZOH and noise levels depend on it.
"""

from __future__ import annotations

import math
from typing import Any

from ..exceptions import ModelError

__all__ = ["is_discrete", "sample_time"]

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
