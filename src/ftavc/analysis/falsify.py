"""Check (d): search for a destabilising dwell-constrained periodic switching sequence."""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Sequence

import numpy as np

from .._validation import check_positive
from .records import CheckRecord, mode_stability
from .systems import NOT_PROVEN, UNSTABLE, SwitchedSystem


def _cycles(n_modes: int, edges: set, max_len: int):
    """Cycles (i1..ik) along allowed edges, one representative per rotation."""
    for k in range(2, max_len + 1):
        for seq in itertools.product(range(n_modes), repeat=k):
            if seq[0] != min(seq):
                continue
            if any((seq[t], seq[(t + 1) % k]) not in edges for t in range(k)):
                continue
            rots = [seq[t:] + seq[:t] for t in range(k)]
            if seq != min(rots) or any(seq == rots[t] for t in range(1, k)):
                continue  # not canonical, or a repetition of a shorter cycle
            yield seq


def falsify_switching(system: SwitchedSystem, min_dwell: float, *, max_length: int = 4,
                      dwell_multiples: Sequence[float] = (1.0, 1.5, 2.0, 3.0),
                      tol: float = 1e-9) -> CheckRecord:
    """(d) Search for a destabilising dwell-constrained periodic switching sequence.

    For every cycle of allowed transitions ``i1 -> i2 -> ... -> ik -> i1`` (k = 2 ..
    ``max_length``) and every hold ``h = c * min_dwell`` (``c`` in ``dwell_multiples``;
    same hold in every mode of the cycle, and independent holds for 2-cycles), the
    monodromy matrix ``M = J_{k1} Phi_k(h) ... J_{21} Phi_1(h)`` is formed
    (``Phi = expm(A h)``, or ``A^N`` for discrete loops with ``N = round(h / dt)``,
    at least 1 sample). ``rho(M) > 1`` means that periodic switching grows without
    bound: an *unstable switching sequence*, reported with the sequence and holds.

    Verdict "unstable" if one is found, else "not proven" (a search is not a proof).
    """
    name = "falsify_switching"
    check_positive(min_dwell, "min_dwell")
    edges = set(system.allowed())
    if system.discrete:
        base = max(1, int(round(min_dwell / system.dt)))
        holds = sorted({max(base, int(round(c * base))) for c in dwell_multiples})
        to_s = system.dt
    else:
        holds = sorted({float(c * min_dwell) for c in dwell_multiples})
        to_s = 1.0
    a = mode_stability(system)
    t0 = time.perf_counter()
    phis = {(i, h): system.transition(i, h) for i in range(len(system)) for h in holds}
    worst = {"rho": -1.0, "growth_per_s": -math.inf}
    n_checked = 0
    unstable = None
    for seq in _cycles(len(system), edges, max_length):
        k = len(seq)
        hold_sets = [tuple([h] * k) for h in holds]
        if k == 2:
            hold_sets = [hs for hs in itertools.product(holds, repeat=2)]
        for hs in hold_sets:
            M = np.eye(system.modes[seq[0]].n)
            for t in range(k):
                i, j = seq[t], seq[(t + 1) % k]
                M = system.jump(i, j) @ (phis[(i, hs[t])] @ M)
            rho = float(np.max(np.abs(np.linalg.eigvals(M))))
            n_checked += 1
            period = sum(hs) * to_s
            growth = math.log(max(rho, 1e-300)) / period
            if growth > worst["growth_per_s"]:
                worst = {"rho": rho, "sequence": [system.modes[i].name for i in seq],
                         "holds_s": [h * to_s for h in hs], "growth_per_s": growth}
            if rho > 1 + tol and (unstable is None or growth > unstable["growth_per_s"]):
                unstable = {"rho": rho, "sequence": [system.modes[i].name for i in seq],
                            "holds_s": [h * to_s for h in hs], "growth_per_s": growth}
    det = {"min_dwell_s": float(min_dwell), "holds_s": [h * to_s for h in holds],
           "max_length": max_length, "n_products": n_checked, "worst": worst,
           "time_s": time.perf_counter() - t0}
    if a.verdict == UNSTABLE:
        det["unstable_sequence"] = {"sequence": a.details["unstable"][:1], "rho": None}
        return CheckRecord(name, UNSTABLE, "a loop is unstable by itself: " + a.message, det)
    if unstable is not None:
        det["unstable_sequence"] = unstable
        seq = " -> ".join(unstable["sequence"])
        return CheckRecord(name, UNSTABLE,
                           f"unstable switching sequence found: {seq} (holds "
                           f"{[round(h * 1e3, 4) for h in unstable['holds_s']]} ms, "
                           f"rho = {unstable['rho']:.6g})", det)
    return CheckRecord(name, NOT_PROVEN,
                       f"no unstable sequence among {n_checked} dwell-constrained cycles "
                       f"(worst growth {worst['growth_per_s']:.4g} 1/s, rho = {worst['rho']:.6g}: "
                       f"{' -> '.join(worst.get('sequence', []))})",
                       det)
