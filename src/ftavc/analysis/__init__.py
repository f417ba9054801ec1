"""Analysis of the fault-tolerant loop: stability under switching (:mod:`.switching`).

* :func:`closed_loop_modes` -- the switched system over (plant fault configuration,
  active controller) pairs, with the simulator's jump map at controller switches.
* :func:`mode_stability`, :func:`common_lyapunov`, :func:`dwell_time_bound`,
  :func:`falsify_switching` -- checks (a)-(d), each a :class:`CheckRecord` with a verdict
  "proven" / "not proven" / "unstable".
* :func:`check_switching_stability` -- all of them against a supervisor's minimum dwell.

The LMI checks need the optional dependency ``cvxpy``; without it they report
"not checked: cvxpy missing" and the rest still runs.
"""

from .switching import (
    CheckRecord,
    LoopMode,
    SwitchedSystem,
    SwitchingReport,
    check_switching_stability,
    closed_loop_modes,
    common_lyapunov,
    cvxpy_available,
    dwell_time_bound,
    falsify_switching,
    mode_stability,
)

__all__ = [
    "CheckRecord",
    "LoopMode",
    "SwitchedSystem",
    "SwitchingReport",
    "check_switching_stability",
    "closed_loop_modes",
    "common_lyapunov",
    "cvxpy_available",
    "dwell_time_bound",
    "falsify_switching",
    "mode_stability",
]
