"""Stability of the switched fault-tolerant loop: checked, not hoped for.

The dissertation (Ch. II "Stability of Fault-Tolerant Control", Ch. III) leaves the
stability of the switched loop open: "the existence of a common quadratic Lyapunov
function for a switched system is still lacking" and "demonstrated (although not proven)
that the system is stable when switching ... slower than the system dynamics". This
package builds the switched system the simulator actually runs and checks it four ways:

(a) :func:`mode_stability`       every closed loop stable (eigenvalues, margins);
(b) :func:`common_lyapunov`      a common quadratic Lyapunov function (LMI, cvxpy):
                                 proves stability under *arbitrary* switching;
(c) :func:`dwell_time_bound`     a guaranteed minimum dwell time from per-mode
                                 Lyapunov functions (Hespanha-Morse / Liberzon:
                                 ``tau > ln(mu) / lambda0``, jump maps included in mu);
(d) :func:`falsify_switching`    spectral radius of products over dwell-constrained
                                 periodic switching sequences: a value > 1 is a
                                 concrete destabilising sequence.

The switched system is over *pairs* (true plant fault configuration, active controller):
the supervisor sits in the old mode for the detection delay, so the loop "actuator u1
disconnected, nominal controller still active" is a mode of its own. The residual
generator (Beard-Jones filter, parity observers) is *excluded*: it runs in cascade (its
states never feed plant or controller, so the full closed-loop matrix is block
triangular and its spectrum is the loop's plus the filter's), and with strain-rate
sensing it has fixed, marginal eigenvalues at ``s = 0`` (``z = 1``) that no design can
move. No strict Lyapunov function exists for a system with a marginal block, and none
is needed: the loop's stability is a property of the plant-controller block; the
filter's boundedness is an input-output question (its ``s = 0`` modes integrate their
input, which the supervisor's DC block handles).
"""

from __future__ import annotations

from . import __all__ as _package_all
from .dwell import dwell_time_bound
from .falsify import falsify_switching
from .library import switching_stability
from .loops import closed_loop_modes
from .lyapunov import common_lyapunov
from .records import CheckRecord, mode_stability
from .report import SwitchingReport, check_switching_stability
from .systems import (
    CONTROLLER_INIT,
    NOT_PROVEN,
    PROVEN,
    SCENARIOS,
    UNSTABLE,
    LoopMode,
    SwitchedSystem,
    cvxpy_available,
)

__all__ = list(_package_all)

_ = (CONTROLLER_INIT, NOT_PROVEN, PROVEN, SCENARIOS, UNSTABLE)  # re-exported constants
_ = (CheckRecord, LoopMode, SwitchedSystem, SwitchingReport, check_switching_stability,
     closed_loop_modes, common_lyapunov, cvxpy_available, dwell_time_bound, falsify_switching,
     mode_stability, switching_stability)
