"""ftavc.lti: the one home of dt-aware LTI helpers.

* :func:`sample_time`, :func:`is_discrete` - python-control's ``dt`` read in one place
  (``dt=True`` refused with a named error);
* :func:`balance`, :func:`scale_state` - exact power-of-two diagonal balancing;
* :func:`stability`, :func:`classify` - one stability record for continuous and discrete;
* :func:`zoh` - exact zero-order hold;
* :func:`solve_care`, :func:`solve_dare` - the portable Riccati path (SLICOT SB02OD / SB02MD,
  scipy fallback, preconditioning, residual check, :class:`RiccatiInfo`);
* :func:`solve_lyapunov` - Lyapunov / Stein with balancing and residual check;
* :func:`gap_rank`, :func:`is_negligible` - rank decisions with a guard band.

Import from here, not from the submodules::

    from ftavc.lti import sample_time, solve_care
"""

from __future__ import annotations

from ._balance import balance, scale_state
from ._discretize import zoh
from ._lyapunov import lyapunov_residual, solve_lyapunov
from ._rank import GAP_BAND, gap_rank, is_negligible
from ._riccati import RiccatiInfo, care_residual, dare_residual, solve_care, solve_dare
from ._stability import classify, stability
from ._time import is_discrete, sample_time

__all__ = [
    "GAP_BAND",
    "RiccatiInfo",
    "balance",
    "care_residual",
    "classify",
    "dare_residual",
    "gap_rank",
    "is_discrete",
    "is_negligible",
    "lyapunov_residual",
    "sample_time",
    "scale_state",
    "solve_care",
    "solve_dare",
    "solve_lyapunov",
    "stability",
    "zoh",
]
