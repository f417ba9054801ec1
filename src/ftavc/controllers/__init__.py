"""Controllers: Levine-Athans static output feedback, H2, and the controller library.

* :func:`output_feedback` -- optimal constant-gain output feedback ``u = -K y``
  (eq. 2-4/2-5, 3-5/3-6), continuous or discrete by ``sys.dt``.
* :func:`state_weight` -- ``Q`` of eq. 2-5 from the sensor and modal penalties.
* :func:`h2_controller` / :func:`h2_design` -- H2-optimal dynamic output feedback
  (Chapter V), continuous (``control.h2syn``, guarded) or discrete (own, Riccati);
  :func:`generalized_plant` builds ``P`` from a beam model; :func:`h2_norm`.
* :func:`decentralised_h2` -- block-diagonal H2, one SISO loop per collocated pair.
* :class:`ControllerLibrary` -- one controller per fault mode, with spillover checks
  on an evaluation plant, frequency responses and figures.

Switching stability of a library is analysed in :mod:`ftavc.analysis`
(:func:`ftavc.analysis.switching_stability`, :func:`ftavc.analysis.check_switching_stability`).
"""

from .decentralised import decentralised_h2, decentralised_h2_design
from .h2 import closed_loop_lft, generalized_plant, h2_controller, h2_design, h2_norm
from .library import ControllerLibrary, closed_loop, loop_poles
from .output_feedback import (
    OutputFeedbackResult,
    check_stabilisable,
    collocation_matrix,
    output_feedback,
    static_controller,
    static_library,
)
from .weights import check_weight, modal_selector, state_weight

__all__ = [
    "ControllerLibrary",
    "OutputFeedbackResult",
    "check_stabilisable",
    "check_weight",
    "closed_loop",
    "closed_loop_lft",
    "collocation_matrix",
    "decentralised_h2",
    "decentralised_h2_design",
    "generalized_plant",
    "h2_controller",
    "h2_design",
    "h2_norm",
    "loop_poles",
    "modal_selector",
    "output_feedback",
    "state_weight",
    "static_controller",
    "static_library",
]
