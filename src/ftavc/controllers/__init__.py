"""Controllers: Levine-Athans static output feedback, H2, and the controller library.

* :func:`output_feedback` -- optimal constant-gain output feedback ``u = -K y``
  (eq. 2-4/2-5, 3-5/3-6), continuous or discrete by ``sys.dt``.
* :func:`state_weight` -- ``Q`` of eq. 2-5 from the sensor and modal penalties.
"""

from .output_feedback import (
    OutputFeedbackResult,
    check_stabilisable,
    collocation_matrix,
    output_feedback,
    static_controller,
)
from .weights import check_weight, modal_selector, state_weight

__all__ = [
    "OutputFeedbackResult",
    "check_stabilisable",
    "check_weight",
    "collocation_matrix",
    "modal_selector",
    "output_feedback",
    "state_weight",
    "static_controller",
]
