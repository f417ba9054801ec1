"""Check records and check (a): every loop stable (:func:`mode_stability`, one
:func:`ftavc.lti.stability` record per loop)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._json import jsonable
from ..lti import stability
from .systems import PROVEN, UNSTABLE, SwitchedSystem


@dataclass
class CheckRecord:
    """Result of one check: ``verdict`` in {"proven", "not proven", "unstable"} (or
    ``"not checked: ..."``), a one-line ``message`` and the numbers in ``details``.
    Matrices (e.g. the Lyapunov matrices) are kept in ``data``, outside the summary."""

    name: str
    verdict: str
    message: str
    details: dict = field(default_factory=dict)
    data: dict = field(default_factory=dict, repr=False)

    def summary(self) -> dict:
        return jsonable({"check": self.name, "verdict": self.verdict,
                          "message": self.message, **self.details})


def mode_stability(system: SwitchedSystem, tol: float = 1e-9) -> CheckRecord:
    """(a) Every loop stable: spectral abscissa < 0 (radius < 1 if discrete), margins.

    Continuous margin: decay rate ``-max Re(lambda)`` [1/s] and minimum damping ratio;
    discrete: ``1 - rho``.
    """
    rows = []
    worst = None
    for m in system.modes:
        ev = np.linalg.eigvals(m.A) if m.n else np.zeros(0)
        rec = stability(m.A, system.dt, eigenvalues=ev)
        margin = rec["margin"]
        if system.discrete:
            row = {"mode": m.name, "spectral_radius": rec["spectral_radius"], "margin": margin}
        else:
            absc = rec["max_real_part"]
            wn = np.abs(ev)
            zeta = float(np.min(np.where(wn > 0, -ev.real / np.where(wn > 0, wn, 1), 1.0),
                                initial=1.0))
            row = {"mode": m.name, "abscissa": absc, "margin": margin,
                   "min_damping_ratio": zeta}
        rows.append(row)
        if worst is None or margin < worst["margin"]:
            worst = row
    unstable = [r["mode"] for r in rows if r["margin"] <= tol]
    if unstable:
        # how fast: e-folding time of the fastest-growing unstable loop (continuous
        # [ms]; discrete: samples x dt) -- compare with the detection delay
        efold = {}
        for r in rows:
            if r["margin"] <= tol:
                if system.discrete:
                    grow = math.log(max(r["spectral_radius"], 1.0)) / system.dt
                else:
                    grow = -r["margin"]
                efold[r["mode"]] = 1e3 / grow if grow > 0 else math.inf
        worst = min(efold, key=efold.get)
        return CheckRecord("mode_stability", UNSTABLE,
                           f"{len(unstable)} of {len(rows)} loops unstable: {unstable} "
                           f"(fastest: {worst}, amplitude x e every {efold[worst]:.3g} ms)",
                           {"modes": rows, "unstable": unstable, "e_folding_ms": efold})
    unit = "" if system.discrete else " 1/s"
    return CheckRecord("mode_stability", PROVEN,
                       f"all {len(rows)} loops stable; smallest margin {worst['margin']:.4g}"
                       f"{unit} ({worst['mode']})", {"modes": rows, "unstable": []})
