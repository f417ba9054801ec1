"""Design time of the 4-controller libraries (issue 3).

Prints, for the m1 beam with actuators u1, u2 monitored (modes none/u1/u2/u1+u2):

* SOF library (Levine-Athans, line search + Newton) at 6 and 40 states (3 / 20 modes),
  continuous; and sampled at 2 kHz with the 600 Hz 4-pole anti-aliasing filters
  (18 / 52 states);
* H2 library at 40 states (continuous, control.h2syn) and 52 states (discrete, own);
* the obvious alternatives for SOF: the plain fixed-step Anderson-Moore / Levine-Athans
  iteration ``K <- Kbar`` (no line search) and the same direction with the line search
  but without Newton steps, both capped at 500 iterations, as a time ratio and with
  the relative gradient they reach.

Run: ``python benchmarks/controller_library.py``. Target: 40-state SOF library <= 2 s.
"""

from __future__ import annotations

import time

import numpy as np

from ftavc.controllers import ControllerLibrary
from ftavc.models import add_antialiasing, discretize, preset

FS = 2000.0
FIXED = {"step": "fixed", "max_iter": 500}
NO_NEWTON = {"newton": False, "max_iter": 500}


def plant(n_modes: int, sampled: bool = False):
    s = preset("m1", n_modes=n_modes).statespace()
    return discretize(add_antialiasing(s, 600.0, 4), 1 / FS) if sampled else s


def timed(build, repeat: int = 3):
    best, lib = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        lib = build()
        best = min(best, time.perf_counter() - t0)
    return best, lib


def worst_rel(lib) -> float:
    return max(lib.record(m).get("rel_gradient", 0.0) for m in lib.modes)


def main() -> None:
    print(f"{'library':44s} {'states':>6s} {'time (s)':>9s} {'max rel grad':>13s} "
          f"{'iters':>12s}")
    rows = []
    for n_modes, sampled in ((3, False), (20, False), (3, True), (20, True)):
        p = plant(n_modes, sampled)
        t, lib = timed(lambda p=p: ControllerLibrary(p, (0, 1), "sof"))
        its = [lib.record(m)["iterations"] for m in lib.modes]
        label = f"SOF {'2 kHz + AA filters' if sampled else 'continuous'} ({n_modes} modes)"
        print(f"{label:44s} {p.nstates:6d} {t:9.3f} {worst_rel(lib):13.2e} {str(its):>12s}")
        rows.append((label, p, t))
        if not sampled:
            tf, libf = timed(lambda p=p: ControllerLibrary(p, (0, 1), "sof",
                                                           sof_options=FIXED), repeat=1)
            itsf = [libf.record(m)["iterations"] for m in libf.modes]
            stops = {libf.record(m)["stop_reason"] for m in libf.modes}
            print(f"{'  fixed-step iteration (alternative)':44s} {p.nstates:6d} {tf:9.3f} "
                  f"{worst_rel(libf):13.2e} {str(itsf):>12s}  ratio {tf / t:5.1f}x  "
                  f"{sorted(stops)}")
            tn, libn = timed(lambda p=p: ControllerLibrary(p, (0, 1), "sof",
                                                           sof_options=NO_NEWTON), repeat=1)
            itsn = [libn.record(m)["iterations"] for m in libn.modes]
            print(f"{'  line search, no Newton (alternative)':44s} {p.nstates:6d} {tn:9.3f} "
                  f"{worst_rel(libn):13.2e} {str(itsn):>12s}  ratio {tn / t:5.1f}x")
    for n_modes, sampled in ((20, False), (20, True)):
        p = plant(n_modes, sampled)
        t, lib = timed(lambda p=p: ControllerLibrary(p, (0, 1), "h2"), repeat=2)
        gap = max(abs(lib.record(m)["norm"] - lib.record(m)["optimal_norm"])
                  / lib.record(m)["norm"] for m in lib.modes)
        label = f"H2 {'2 kHz + AA filters (own DARE)' if sampled else 'continuous (h2syn)'}"
        print(f"{label:44s} {p.nstates:6d} {t:9.3f}   |norm-opt|/norm {gap:.1e}")
    t40 = rows[1][2]
    print(f"\n40-state SOF library: {t40:.3f} s (target <= 2 s: "
          f"{'met' if t40 <= 2.0 else 'NOT met'})")


if __name__ == "__main__":
    main()
