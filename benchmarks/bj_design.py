"""Beard-Jones design time for 6, 40 and 200 states (m1 beam, 3 / 20 / 100 modes).

Run: ``python benchmarks/bj_design.py``. Prints the design time of
:func:`ftavc.fdi.design_beard_jones` (continuous and direct discrete-time at 5 kHz),
the invariance residual ``|(A - L'C) F - F Delta| / |F|``, the slowest movable
eigenvalue, and, as the obvious alternative, the time of a plain Kalman-type observer
gain of the same size (scipy CARE on the full pair), with the ratio.
"""

from __future__ import annotations

import os

# one BLAS thread: on a shared 2-core machine a threaded LAPACK eigenvalue call on a
# 200 x 200 matrix was measured 25x slower (0.63 s against 0.026 s) from oversubscription
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import time  # noqa: E402
from functools import partial  # noqa: E402

import numpy as np  # noqa: E402
import scipy.linalg as sla  # noqa: E402

from ftavc.fdi import design_beard_jones  # noqa: E402
from ftavc.models import discretize, preset  # noqa: E402


def _best(fn, repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _plain_observer(As: np.ndarray, Cs: np.ndarray, discrete: bool) -> None:
    """The obvious alternative: one Riccati equation for a full-order observer gain."""
    solve = sla.solve_discrete_are if discrete else sla.solve_continuous_are
    try:
        solve(As.T, Cs.T, np.eye(As.shape[0]), np.eye(Cs.shape[0]))
    except (np.linalg.LinAlgError, ValueError):
        pass


def main() -> None:
    print(f"{'states':>6} {'domain':>6} {'design [s]':>11} {'CARE/DARE obs [s]':>18} "
          f"{'ratio':>6} {'invariance':>10} {'max movable':>12} {'fixed':>24}")
    for modes in (3, 20, 100):
        ct = preset("m1", n_modes=modes).statespace()
        for sys in (ct, discretize(ct, 2e-4)):
            dom = "dt" if sys.isdtime() else "ct"
            repeat = 5 if modes < 100 else 2
            bj = design_beard_jones(sys, [0, 1])
            t_bj = _best(lambda s=sys: design_beard_jones(s, [0, 1]), repeat)
            A, C = np.asarray(sys.A), np.asarray(sys.C)
            n = A.shape[0]
            s = sla.matrix_balance(A, permute=False, separate=True)[1][0]
            As, Cs = (A * s[None, :]) / s[:, None], C * s[None, :]

            plain = partial(_plain_observer, As, Cs, sys.isdtime())
            t_obs = _best(plain, repeat)
            fixed = ", ".join(f"{z.real:.3g}" for z in bj.fixed_eigenvalues)
            print(f"{n:>6} {dom:>6} {t_bj:>11.4f} {t_obs:>18.4f} {t_bj / t_obs:>6.1f} "
                  f"{bj.info['invariance_residual']:>10.1e} {bj.info['max_movable']:>12.5g} "
                  f"{fixed:>24}")
    print("target: <= 1 s at 40 states")


if __name__ == "__main__":
    main()
