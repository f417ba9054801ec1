"""Controller library of a parametric-fault study: one controller per plant case (Ch. VI).

:func:`design_controller_library` designs one Levine-Athans static output-feedback
controller per case of a system library (eq. 6-12, 6-13): the nominal beam and, e.g.,
the beam with an added mass. The library is duck-typed (anything with ``cases``, each
with ``name`` and ``statespace()``, such as :class:`ftavc.fdi.parametric.SystemLibrary`),
so that this module depends on the model layer only.
"""

from __future__ import annotations

from typing import Any

import control
import numpy as np

from ..exceptions import DesignError
from ..models.signals import input_indices

__all__ = ["design_controller_library"]


def design_controller_library(
    library: Any, Ws: Any = 1.0, Wm: Any = None, R: Any = 1.0, **options: Any
) -> tuple[dict[str, control.StateSpace], dict[str, dict]]:
    """One Levine-Athans output-feedback controller per case (eq. 6-12, 6-13).

    Parameters
    ----------
    library : SystemLibrary-like
        ``library.cases``: named plant cases with ``statespace()`` (inputs ``d.., u..``).
    Ws, Wm, R : weights of eq. 2-5 / 3-6 (sensor, modal, control).
    **options : passed to :func:`ftavc.controllers.output_feedback`.

    Returns
    -------
    (controllers, records)
        ``controllers[name]``: a 0-state StateSpace ``y1..ym -> u1..um`` with ``D = -K``
        (project convention); ``records[name]``: the design record (``converged``,
        cost, closed-loop ``abscissa``, verified < 0: each controller stabilises its case).
    """
    from .output_feedback import output_feedback, static_controller
    from .weights import state_weight

    ctrl: dict[str, control.StateSpace] = {}
    recs: dict[str, dict] = {}
    for c in library.cases:
        sys = c.statespace()
        Q = state_weight(sys, Ws=Ws, Wm=Wm)
        res = output_feedback(sys, Q, R, **options)
        iu = input_indices(sys, "u")
        K = np.asarray(res.gain)
        Acl = np.asarray(sys.A) - np.asarray(sys.B)[:, iu] @ K @ np.asarray(sys.C)
        rec = dict(res.record)
        rec["abscissa"] = float(np.max(np.linalg.eigvals(Acl).real))
        if rec["abscissa"] >= 0:
            raise DesignError(f"controller for case {c.name!r} does not stabilise its model "
                              f"(closed-loop abscissa {rec['abscissa']:.3g}, eq. 6-12)")
        ctrl[c.name] = static_controller(
            K, inputs=list(sys.output_labels), outputs=[sys.input_labels[i] for i in iu],
            name=f"sof_{c.name}",
        )
        recs[c.name] = rec
    return ctrl, recs
