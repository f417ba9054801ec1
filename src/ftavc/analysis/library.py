"""Switching stability of a controller library in one call: :func:`switching_stability`.

The former ``ftavc.controllers.switching`` entry point (dwell time and common quadratic
Lyapunov function of the matched loops, controller states kept across a switch), now
computed by the checks of :mod:`ftavc.analysis` (:func:`closed_loop_modes` with
``scenario="matched"``, ``controller_init="keep"``; :func:`dwell_time_bound`;
:func:`common_lyapunov`) instead of a second implementation.
"""

from __future__ import annotations

from typing import Any

import control

from .._json import jsonable
from .dwell import dwell_time_bound
from .loops import closed_loop_modes
from .lyapunov import common_lyapunov
from .systems import PROVEN, UNSTABLE

__all__ = ["switching_stability"]


def switching_stability(library, plant: control.StateSpace | None = None) -> dict[str, Any]:
    """Dwell-time bound and common-Lyapunov test of the library's matched loops.

    Parameters
    ----------
    library : ControllerLibrary
        The :class:`ftavc.controllers.ControllerLibrary` (its ``plant``, ``dt`` and modes).
    plant : StateSpace, optional
        Evaluation plant (prepared by the library as for its other evaluations).

    Returns
    -------
    dict
        JSON-safe (:func:`ftavc._json.jsonable`): ``modes`` (controller mode names),
        ``discrete``, ``dwell_time`` (``dwell``: Liberzon bound in seconds, or samples when
        discrete with ``dwell_s`` in seconds; ``unit``; ``stable_modes``; ``mu``;
        ``lambda0_per_s``; ``method``) and ``cqlf`` (``status`` "proven" / "not proven" /
        "unstable" / "not checked: ...", ``margin`` = ``-max_i lambda_max(A_i'P + PA_i) /
        lambda_max(P)`` in the LMI's coordinates, positive when proven). Controllers of
        different orders cannot share a state: ``status`` says so and nothing is checked.
    """
    base = library.plant if plant is None else library._prepare_evaluation(plant)
    system = closed_loop_modes(base, library, "matched", controller_init="keep")
    disc = system.discrete
    out: dict[str, Any] = {"modes": [m.controller_mode.name for m in system.modes],
                           "discrete": disc}
    if len({m.n for m in system.modes}) != 1:
        out["status"] = "not applicable: controllers of different orders"
        return jsonable(out)
    c = dwell_time_bound(system)
    det = c.details
    if c.verdict == UNSTABLE:
        dw: dict[str, Any] = {"stable_modes": False, "dwell": None}
    else:
        dw = {"stable_modes": True, "unit": "samples" if disc else "s",
              "dwell": det["tau_samples"] if disc else det["tau_seconds"],
              "mu": det["mu"], "lambda0_per_s": det["lambda0_per_s"], "method": det["method"]}
        if disc:
            dw["dwell_s"] = dw["dwell"] * system.dt
    out["dwell_time"] = dw
    b = common_lyapunov(system)
    worst = b.details.get("worst_lyapunov_margin")
    out["cqlf"] = {"status": b.verdict, "message": b.message,
                   "margin": None if worst is None else -worst,
                   "proven": b.verdict == PROVEN}
    return jsonable(out)
