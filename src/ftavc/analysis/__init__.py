"""Analysis of the fault-tolerant loop: stability under switching.

Modules:

* :mod:`.systems` -- :class:`SwitchedSystem` / :class:`LoopMode`, the verdict vocabulary;
* :mod:`.loops` -- :func:`closed_loop_modes`: the switched system over (plant fault
  configuration, active controller) pairs, with the simulator's jump map at controller
  switches (loops built by :func:`ftavc.lti.interconnect.closed_loop`);
* :mod:`.records`, :mod:`.lyapunov`, :mod:`.dwell`, :mod:`.falsify` -- checks (a)-(d):
  :func:`mode_stability`, :func:`common_lyapunov`, :func:`dwell_time_bound`,
  :func:`falsify_switching`, each a :class:`CheckRecord` with a verdict
  "proven" / "not proven" / "unstable";
* :mod:`.report` -- :func:`check_switching_stability`: all of them against a supervisor's
  minimum dwell;
* :mod:`.library` -- :func:`switching_stability`: dwell bound and CQLF of a controller
  library's matched loops in one JSON-safe dict (the former
  ``ftavc.controllers.switching``).

:mod:`.switching` re-exports all of these (the historical import path). The LMI checks
need the optional dependency ``cvxpy``; without it they report
"not checked: cvxpy missing" and the rest still runs.
"""

from .dwell import dwell_time_bound
from .falsify import falsify_switching
from .library import switching_stability
from .loops import closed_loop_modes
from .lyapunov import common_lyapunov
from .records import CheckRecord, mode_stability
from .report import SwitchingReport, check_switching_stability
from .systems import LoopMode, SwitchedSystem, cvxpy_available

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
    "switching_stability",
]
