"""Portable Riccati / Lyapunov solves of :mod:`ftavc.lti` against calling scipy directly.

Run: ``python benchmarks/lti_solvers.py``. For the m1 beam's design problems (the 48-state
eq. 4-13 completion of the 1 kHz anti-aliased 20-mode beam, an 80-state discrete DARE and an
80-state Stein equation at 5 kHz) prints time, relative residual and the ratio
``ftavc.lti / scipy``. The wrapper does more work (preconditioning, checks, a Newton step
when needed); the point is that it succeeds with residual ~1e-15 where the plain call fails
or is 1e3..1e6 less accurate, at a small constant factor.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import time  # noqa: E402

import numpy as np  # noqa: E402
import scipy.linalg as sla  # noqa: E402

from ftavc.lti import (  # noqa: E402
    dare_residual,
    lyapunov_residual,
    solve_dare,
    solve_lyapunov,
)
from ftavc.models import add_antialiasing, discretize, preset  # noqa: E402


def _time(fn, repeat: int = 3):
    best, out, err = np.inf, None, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        try:
            out = fn()
        except Exception as exc:  # noqa: BLE001 - a failure is a result here
            err = exc
        best = min(best, time.perf_counter() - t0)
    return best, out, err


def _completion_problem():
    """The 48-state dual LQR of the 1 kHz anti-aliased beam (captured from the design)."""
    import ftavc.fdi.bj_design as bjd
    from ftavc.fdi import design_beard_jones

    got = {}
    orig = bjd._lqr_dual

    def spy(Ao, Co, Qo, Ro, discrete):
        got["p"] = (Ao.T, Co.T, Qo, Ro)
        return orig(Ao, Co, Qo, Ro, discrete)

    bjd._lqr_dual = spy
    try:
        design_beard_jones(discretize(add_antialiasing(preset("m1", n_modes=20).statespace(),
                                                       600.0, 4), 1e-3), [0, 1])
    finally:
        bjd._lqr_dual = orig
    return got["p"]


def _row(name, n, t_ours, r_ours, t_ref, r_ref, err):
    ref = f"{'FAILED: ' + str(err)[:40]:>44s}" if err is not None else (
        f"{t_ref * 1e3:9.2f} ms  res {r_ref:8.1e}")
    print(f"{name:34s} n={n:3d}  lti {t_ours * 1e3:9.2f} ms  res {r_ours:8.1e} | scipy {ref}"
          + ("" if err is not None else f"  ratio {t_ours / t_ref:5.2f}"))


def main() -> None:
    print("one BLAS thread; timings on a shared machine are indicative")
    A, B, Q, R = _completion_problem()
    n, m = B.shape
    Z = np.zeros((n, m))
    t1, (X, info), _ = _time(lambda: solve_dare(A, B, Q, R))
    t2, Xs, err = _time(lambda: sla.solve_discrete_are(A, B, Q, R))
    _row("BJ completion DARE (eq. 4-13)", n, t1, info.residual, t2,
         dare_residual(A, B, Q, R, Z, Xs) if err is None else np.nan, err)
    sysd = discretize(preset("m1", n_modes=40).statespace()[:, ["u1", "u2", "u3"]], 2e-4)
    A2, B2 = np.asarray(sysd.A), np.asarray(sysd.B)
    n2 = A2.shape[0]
    Q2, R2 = np.eye(n2), np.eye(3)
    t1, (X, info), _ = _time(lambda: solve_dare(A2, B2, Q2, R2))
    t2, Xs, err = _time(lambda: sla.solve_discrete_are(A2, B2, Q2, R2))
    _row("DARE 40-mode beam, 5 kHz", n2, t1, info.residual, t2,
         dare_residual(A2, B2, Q2, R2, np.zeros((n2, 3)), Xs) if err is None else np.nan, err)
    BB = B2 @ B2.T
    t1, Xl, _ = _time(lambda: solve_lyapunov(A2, BB, True))
    t2, Xs, err = _time(lambda: sla.solve_discrete_lyapunov(A2, BB))
    _row("Stein (Gramian) 40-mode, 5 kHz", n2, t1, lyapunov_residual(A2, BB, Xl, True), t2,
         lyapunov_residual(A2, BB, Xs, True) if err is None else np.nan, err)


if __name__ == "__main__":
    main()
