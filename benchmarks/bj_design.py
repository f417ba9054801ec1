"""Beard-Jones design time at plate sizes (issue 18 item 4: <= 60 s at 1000 states).

Plant: the ``plate4`` preset (0.5 x 0.4 x 2 mm aluminium plate, four collocated PZT pairs,
disturbance patch, strain-rate sensing), ``n`` modes -> ``2n`` states; actuators u1, u2
monitored, default Delta at 100 Hz. For 100 / 200 / 400 / 1000 states it prints, with one
BLAS thread:

* the design time of :func:`ftavc.fdi.design_beard_jones` (CPU and wall seconds), and the
  ratio to the obvious O(n^3) unit measured in the same run: one dense
  ``scipy.linalg.eig`` of the plant's ``A``;
* the defining properties: invariance residual ``|(A - L'C) W - W Delta| / |W|``, Riccati
  residual of the eq. 3-20 completion and its method, slowest movable eigenvalue;
* with ``--baseline``: the same design with the completion solved by the portable
  ``ftavc.lti.solve_care`` path (SLICOT SB02OD on the ``2n + m`` extended pencil, the
  path used before), and the relative difference of the two gains ``L'``.

Run: ``python benchmarks/bj_design.py`` (``--sizes 100 200``, ``--baseline``,
``--profile``: the top of a cProfile of the largest design). Times on a shared machine vary
by 2x; the CPU time of this process is the steadier number.
"""

from __future__ import annotations

import os

# one BLAS thread: on a shared 2-core machine a threaded LAPACK eigenvalue call on a
# 200 x 200 matrix was measured 25x slower (0.63 s against 0.026 s) from oversubscription
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import cProfile  # noqa: E402
import pstats  # noqa: E402
import time  # noqa: E402
from unittest import mock  # noqa: E402

import numpy as np  # noqa: E402
import scipy.linalg as sla  # noqa: E402

from ftavc.fdi import design_beard_jones  # noqa: E402
from ftavc.models import plate_preset  # noqa: E402


def _timed(fn):
    c0, w0 = time.process_time(), time.perf_counter()
    out = fn()
    return time.process_time() - c0, time.perf_counter() - w0, out


def _design(P):
    return design_beard_jones(P, ["u1", "u2"], detection_hz=100.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 200, 400, 1000])
    ap.add_argument("--baseline", action="store_true",
                    help="also time the SB02OD completion path (slow: ~2 min at 1000 states)")
    ap.add_argument("--profile", action="store_true", help="cProfile the largest design")
    args = ap.parse_args()
    print(f"plate4, strain-rate sensing, faults u1 u2; OPENBLAS_NUM_THREADS="
          f"{os.environ['OPENBLAS_NUM_THREADS']}; load average {os.getloadavg()[0]:.1f} on "
          f"{os.cpu_count()} cores")
    print(f"{'states':>6} {'cpu [s]':>8} {'wall [s]':>8} {'eig cpu':>8} {'ratio':>6} "
          f"{'invariance':>10} {'riccati':>8} {'max movable':>11}  method")
    rows = []
    for n in args.sizes:
        P = plate_preset("plate4", n_modes=n // 2).statespace()
        A = np.asarray(P.A)
        t_eig = min(_timed(lambda A=A: sla.eig(A))[0] for _ in range(2))
        cpu, wall, bj = _timed(lambda P=P: _design(P))
        info = bj.info
        rows.append((n, cpu))
        print(f"{P.nstates:>6} {cpu:>8.2f} {wall:>8.2f} {t_eig:>8.3f} {cpu / t_eig:>6.1f} "
              f"{info['invariance_residual']:>10.1e} {info['riccati_residual']:>8.1e} "
              f"{info['max_movable']:>11.4g}  {info['riccati']['method']}", flush=True)
        if args.baseline:
            with mock.patch("ftavc.fdi.bj_design.riccati_newton", return_value=None):
                cpu0, wall0, bj0 = _timed(lambda P=P: _design(P))
            rel = np.linalg.norm(bj.gain - bj0.gain) / np.linalg.norm(bj0.gain)
            print(f"{'':>6} {cpu0:>8.2f} {wall0:>8.2f} {'':>8} {cpu0 / t_eig:>6.1f} "
                  f"{bj0.info['invariance_residual']:>10.1e} "
                  f"{bj0.info['riccati_residual']:>8.1e} {'':>11}  "
                  f"{bj0.info['riccati']['method']} (baseline; |dL'|/|L'| = {rel:.1e})",
                  flush=True)
    if len(rows) > 1:
        (n0, t0), (n1, t1) = rows[-2], rows[-1]
        print(f"exponent between {n0} and {n1} states: {np.log(t1 / t0) / np.log(n1 / n0):.2f}")
    print("target: <= 60 s at 1000 states")
    if args.profile:
        P = plate_preset("plate4", n_modes=max(args.sizes) // 2).statespace()
        pr = cProfile.Profile(time.process_time)
        pr.runcall(_design, P)
        pstats.Stats(pr).sort_stats("tottime").print_stats(12)


if __name__ == "__main__":
    main()
