"""All four switching checks against a supervisor's minimum dwell: :class:`SwitchingReport`,
:func:`check_switching_stability`."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass

from .._json import jsonable
from .._validation import check_positive
from ..exceptions import ModelError
from .dwell import dwell_time_bound
from .falsify import falsify_switching
from .loops import closed_loop_modes
from .lyapunov import common_lyapunov
from .records import mode_stability
from .systems import NOT_PROVEN, PROVEN, UNSTABLE, SwitchedSystem


@dataclass
class SwitchingReport:
    """All four checks for one controller library and supervisor dwell."""

    system: SwitchedSystem
    min_dwell: float
    checks: dict
    verdict: str
    message: str
    #: where ``min_dwell`` came from: ``"argument"``, ``"supervisor.min_dwell"`` (the
    #: dwell the supervisor enforces) or ``"supervisor.debounce"`` (fallback; a
    #: debounce does not enforce a dwell between switches of different faults)
    dwell_source: str = "argument"

    def summary(self) -> dict:
        """JSON-safe dictionary (``json.dumps`` works on it)."""
        out = {"verdict": self.verdict, "message": self.message,
               "min_dwell_s": self.min_dwell, "dwell_source": self.dwell_source,
               "system": jsonable(self.system.info),
               "loops": self.system.names,
               "checks": {k: v.summary() for k, v in self.checks.items()}}
        return jsonable(out)

    def to_json(self, **kw) -> str:
        return json.dumps(self.summary(), **kw)

    def report(self) -> str:
        """Short printable report."""
        info = self.system.info
        dom = info.get("time_domain", "discrete" if self.system.discrete else "continuous")
        lines = [f"switching stability: {self.verdict}", f"  {self.message}",
                 f"  dwell {self.min_dwell * 1e3:.4g} ms from {self.dwell_source}",
                 f"  {len(self.system)} loops ({info.get('scenario', '-')}, {dom})"]
        for k, c in self.checks.items():
            lines.append(f"  ({k}) {c.name:<18} {c.verdict:<14} {c.message}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.report()


def check_switching_stability(plant, library=None, min_dwell: float | None = None, *,
                              scenario: str = "reconfiguration", dt: float | None = None,
                              controller_init: str = "reset", supervisor=None,
                              monitored: Sequence[int] | None = None, max_length: int = 4,
                              solver: str | None = None, lmi_max_states: int = 80,
                              dwell_lmi: bool | None = None) -> SwitchingReport:
    """Run checks (a)-(d) and compare the configured minimum dwell with the bound.

    Parameters
    ----------
    plant : StateSpace or SwitchedSystem
        The plant (with ``library``), or an already built :class:`SwitchedSystem`.
    library : mapping FaultMode -> StateSpace
    min_dwell : float, optional
        Minimum time [s] between switches the supervisor guarantees. Default: the
        ``supervisor``'s ``min_dwell`` if it is > 0 (the dwell its automaton enforces,
        ``ftavc.supervisor.Supervisor``), else its ``debounce``. An explicit value wins.
        The source is reported in ``SwitchingReport.dwell_source``.
    scenario, dt, controller_init, monitored
        See :func:`closed_loop_modes`.
    max_length : int
        Longest cycle of the falsification search.
    lmi_max_states : int
        Largest loop for the CQLF LMI (a 40-state beam takes minutes with Clarabel).
    dwell_lmi : bool, optional
        LMI refinement of the dwell bound (default: small problems only, see
        :func:`dwell_time_bound`).

    Returns
    -------
    SwitchingReport
        ``verdict``: "proven" (CQLF, or ``min_dwell >= tau*``), "unstable" (a loop or a
        dwell-constrained sequence is unstable), "not proven" otherwise.
    """
    if isinstance(plant, SwitchedSystem):
        system = plant
    else:
        if library is None:
            raise ModelError("give the controller library")
        system = closed_loop_modes(plant, library, scenario, dt=dt,
                                   controller_init=controller_init, monitored=monitored)
    source = "argument"
    if min_dwell is None:
        if supervisor is None:
            raise ModelError("give min_dwell or a supervisor (its min_dwell or debounce is used)")
        enforced = float(getattr(supervisor, "min_dwell", 0.0) or 0.0)
        if enforced > 0:
            min_dwell, source = enforced, "supervisor.min_dwell"
        else:
            min_dwell, source = float(supervisor.debounce), "supervisor.debounce"
    check_positive(min_dwell, "min_dwell")
    a = mode_stability(system)
    b = common_lyapunov(system, solver=solver, max_states=lmi_max_states)
    c = dwell_time_bound(system, common_P=b.data.get("P") if b.verdict == PROVEN else None,
                         use_lmi=dwell_lmi)
    d = falsify_switching(system, min_dwell, max_length=max_length)
    checks = {"a": a, "b": b, "c": c, "d": d}
    tau = c.details.get("tau_seconds")
    if UNSTABLE in (a.verdict, d.verdict):
        verdict = UNSTABLE
        msg = (a.message if a.verdict == UNSTABLE else d.message)
    elif b.verdict == PROVEN:
        verdict = PROVEN
        msg = "common quadratic Lyapunov function: stable under arbitrary switching"
    elif tau is not None and min_dwell >= tau:
        verdict = PROVEN
        msg = (f"configured minimum dwell {min_dwell * 1e3:.4g} ms >= guaranteed bound "
               f"{tau * 1e3:.4g} ms")
    else:
        verdict = NOT_PROVEN
        msg = (f"configured minimum dwell {min_dwell * 1e3:.4g} ms < guaranteed bound "
               f"{tau * 1e3:.4g} ms; no CQLF ({b.verdict}); falsification found no "
               "unstable sequence")
    if source == "supervisor.debounce" and verdict != UNSTABLE and b.verdict != PROVEN:
        msg += (" (dwell taken from the supervisor's debounce, which does not enforce a "
                "minimum time between switches: set Supervisor(min_dwell=...))")
    return SwitchingReport(system, float(min_dwell), checks, verdict, msg, source)
