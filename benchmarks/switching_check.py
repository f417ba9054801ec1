"""Stability under switching of the beam's SOF controller libraries (ftavc.analysis).

Runs checks (a)-(d) on the three-pair beam (``preset("m1")``, 3 and 20 modes) with
two Levine-Athans SOF libraries over {none, u1, u2, u1+u2}: the project's
``ControllerLibrary`` with its defaults (R = 1e-2, X0 = B_d B_d^T) and a lower-gain one
(R = 1, X0 = I), against the supervisor's debounce (2 ms), clear debounce (50 ms) and
probing dwell (0.3 s). When a detection-delay loop is unstable, the matched loops are
checked on their own too. ``--quick`` skips the 40-state CQLF LMI (minutes).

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
from ftavc.controllers import (
    ControllerLibrary,
    output_feedback,
    state_weight,
    static_controller,
)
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


def run_one(P, lib, n_modes, kind, t_lib, sup, quick) -> dict:
    t0 = time.perf_counter()
    system = closed_loop_modes(P, lib, "reconfiguration")
    t_loops = time.perf_counter() - t0
    lmi_max = 12 if quick else 80
    t0 = time.perf_counter()
    rep = check_switching_stability(system, min_dwell=sup.debounce, lmi_max_states=lmi_max)
    t_all = time.perf_counter() - t0
    print(f"\n=== {kind}: beam m1, {n_modes} modes ({2 * n_modes} plant states) ===")
    print(f"library design {t_lib:.2f} s, {len(system)} loops built in {t_loops * 1e3:.1f} ms")
    print(rep.report())
    print(f"all checks: {t_all:.2f} s "
          f"(CQLF {rep.checks['b'].details.get('solve_time_s', 0.0):.2f} s, "
          f"falsification {rep.checks['d'].details['time_s']:.2f} s, "
          f"{rep.checks['d'].details['n_products']} products)")
    res = {**rep.summary(), "library_design_s": t_lib, "checks_s": t_all}
    if rep.checks["a"].verdict == "unstable":
        matched = closed_loop_modes(P, lib, "matched")
        t0 = time.perf_counter()
        rm = check_switching_stability(matched, min_dwell=sup.debounce, lmi_max_states=lmi_max)
        print(f"-- matched loops only ({time.perf_counter() - t0:.2f} s):")
        print(rm.report())
        res["matched"] = rm.summary()
        return res
    tau = rep.checks["c"].details["tau_seconds"]
    for label, dwell in (("debounce", sup.debounce), ("clear_debounce", sup.clear_debounce),
                         ("probing dwell", sup.probing.dwell)):
        print(f"  supervisor {label:<15} {dwell * 1e3:7.1f} ms  vs guaranteed "
              f"{tau * 1e3:.1f} ms: {'>= bound' if dwell >= tau else '< bound'}")
    c_pm = dwell_time_bound(system, use_lmi=False)
    print(f"  per-mode bound (no CQLF) {c_pm.details['tau_seconds'] * 1e3:.1f} ms "
          f"(mu = {c_pm.details['mu']:.4g}, {c_pm.details['method']})")
    s_all = closed_loop_modes(P, lib, "all")
    d_all = falsify_switching(s_all, sup.debounce, max_length=3)
    print(f"  scenario 'all' ({len(s_all)} loops, wrong isolation too): {d_all.message}")
    bad = smallest_falsified_free_dwell(system, max(c_pm.details["tau_seconds"], 1e-3))
    print(f"  largest dwell with an unstable sequence found (grid to the per-mode bound): {bad}")
    res["per_mode_tau_s"] = c_pm.details["tau_seconds"]
    return res


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="skip the 40-state CQLF LMI")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    sup = Supervisor(threshold=1.0)
    out = {}
    for kind in ("ControllerLibrary", "lowgain"):
        for n_modes in (3, 20):
            P = preset("m1", n_modes=n_modes).statespace()
            t0 = time.perf_counter()
            if kind == "ControllerLibrary":
                lib = ControllerLibrary(P, monitored=(0, 1))
                lib = {m: lib[m] for m in lib}
            else:
                lib = sof_library(P)
            t_lib = time.perf_counter() - t0
            key = f"{kind}_m1_{n_modes}"
            out[key] = run_one(P, lib, n_modes, kind, t_lib, sup, args.quick)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
