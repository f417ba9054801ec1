"""Stability under switching of the beam's SOF controller library (ftavc.analysis).

Runs checks (a)-(d) on the three-pair beam (``preset("m1")``, 3 and 20 modes) with the
Levine-Athans SOF library over {none, u1, u2, u1+u2}, against the supervisor's
debounce (2 ms), clear debounce (50 ms) and probing dwell (0.3 s). Prints the numbers
and the timings; ``--quick`` skips the 40-state CQLF LMI (minutes with Clarabel).

    python benchmarks/switching_check.py [--quick] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from ftavc.analysis import (
    check_switching_stability,
    closed_loop_modes,
    dwell_time_bound,
    falsify_switching,
)
from ftavc.controllers import output_feedback, state_weight, static_controller
from ftavc.models import input_indices, preset
from ftavc.modes import all_modes
from ftavc.supervisor import Supervisor


def sof_library(P):
    iu = input_indices(P, "u")
    lib = {}
    for mode in all_modes((0, 1)):
        work = mode.working(3)
        res = output_feedback(P[:, [iu[i] for i in work]], state_weight(P, Ws=1.0), R=1.0)
        K = np.zeros((3, 3))
        K[work] = res.gain
        lib[mode] = static_controller(K)
    return lib


def smallest_falsified_free_dwell(system, hi, n=12):
    """Largest dwell at which the search still finds an unstable sequence (bisection
    on a log grid; ``None`` if none is found even at 1/1000 of ``hi``)."""
    grid = np.geomspace(hi * 1e-3, hi, n)
    bad = [h for h in grid if falsify_switching(system, h, max_length=3).verdict == "unstable"]
    return max(bad) if bad else None


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="skip the 40-state CQLF LMI")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    sup = Supervisor(threshold=1.0)
    out = {}
    for n_modes in (3, 20):
        P = preset("m1", n_modes=n_modes).statespace()
        t0 = time.perf_counter()
        lib = sof_library(P)
        t_lib = time.perf_counter() - t0
        t0 = time.perf_counter()
        system = closed_loop_modes(P, lib, "reconfiguration")
        t_loops = time.perf_counter() - t0
        t0 = time.perf_counter()
        lmi_max = 12 if args.quick else 80
        rep = check_switching_stability(system, min_dwell=sup.debounce, lmi_max_states=lmi_max)
        t_all = time.perf_counter() - t0
        print(f"\n=== beam m1, {n_modes} modes ({2 * n_modes} plant states), SOF library ===")
        print(f"library design {t_lib:.2f} s, {len(system)} loops built in {t_loops * 1e3:.1f} ms")
        print(rep.report())
        print(f"all checks: {t_all:.2f} s "
              f"(CQLF {rep.checks['b'].details.get('solve_time_s', 0.0):.2f} s, "
              f"dwell {rep.checks['c'].details['time_s']:.2f} s, "
              f"falsification {rep.checks['d'].details['time_s']:.2f} s, "
              f"{rep.checks['d'].details['n_products']} products)")
        tau = rep.checks["c"].details["tau_seconds"]
        for label, dwell in (("debounce", sup.debounce), ("clear_debounce", sup.clear_debounce),
                             ("probing dwell", sup.probing.dwell)):
            print(f"  supervisor {label:<15} {dwell * 1e3:7.1f} ms  vs guaranteed "
                  f"{tau * 1e3:.1f} ms: {'>= bound' if dwell >= tau else '< bound'}")
        for init in ("keep", "bumpless"):
            s2 = closed_loop_modes(P, lib, "reconfiguration", controller_init=init)
            c2 = dwell_time_bound(s2, use_lmi=False)
            print(f"  controller_init={init!r}: per-mode bound (no CQLF) "
                  f"{c2.details['tau_seconds'] * 1e3:.1f} ms (static gains: no controller "
                  "state, same as reset)")
        s_all = closed_loop_modes(P, lib, "all")
        c_all = dwell_time_bound(s_all, use_lmi=False)
        d_all = falsify_switching(s_all, sup.debounce, max_length=3)
        print(f"  scenario 'all' ({len(s_all)} loops, wrong isolation too): per-mode bound "
              f"{c_all.details['tau_seconds'] * 1e3:.1f} ms; falsification: {d_all.message}")
        bad = smallest_falsified_free_dwell(system, max(tau, 1e-3))
        print(f"  largest dwell with an unstable sequence found (grid to the bound): {bad}")
        out[f"m1_{n_modes}"] = {**rep.summary(), "all_scenario_tau_s": c_all.details["tau_seconds"],
                                "library_design_s": t_lib, "checks_s": t_all}
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
