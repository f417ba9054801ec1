"""Tests of ftavc.lti: sample time, balancing, stability record, ZOH, Riccati and Lyapunov.

References are independent: scipy / python-control on well-conditioned problems, the
defining equations (residuals), and closed-form scalar solutions.
"""

from __future__ import annotations

import gc

import control
import numpy as np
import pytest
import scipy.linalg as sla

from ftavc.exceptions import DesignError, ModelError
from ftavc.lti import (
    balance,
    care_residual,
    dare_residual,
    is_discrete,
    sample_time,
    scale_state,
    solve_care,
    solve_dare,
    solve_lyapunov,
    stability,
    zoh,
)
from ftavc.models import add_antialiasing, discretize, preset


def _rand(n, m, seed, discrete=False):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n)) / np.sqrt(n)
    if discrete:
        A = 0.9 * A / np.max(np.abs(np.linalg.eigvals(A)))
    B = rng.standard_normal((n, m))
    return A, B


# ---------------------------------------------------------------- sample time
def test_sample_time_and_dt_true():
    assert sample_time(control.ss(-1, 1, 1, 0)) is None
    assert sample_time(control.ss(0.5, 1, 1, 0, 0.01)) == 0.01
    assert sample_time(0) is None and sample_time(None) is None and sample_time(2e-4) == 2e-4
    assert is_discrete(control.ss(0.5, 1, 1, 0, 0.01)) and not is_discrete(control.ss(-1, 1, 1, 0))
    with pytest.raises(ModelError, match=r"dt=True \(unspecified sample time\) is not accepted"):
        sample_time(control.ss(0.5, 1, 1, 0, True))
    with pytest.raises(ModelError, match="dt=True"):
        is_discrete(control.ss(0.5, 1, 1, 0, True))
    with pytest.raises(ModelError, match=">= 0"):
        sample_time(-1.0)


# ---------------------------------------------------------------- balancing, stability, ZOH
def test_balance_is_exact_power_of_two_similarity():
    sys = preset("m1", n_modes=6).statespace()
    A, B, C = (np.asarray(m) for m in (sys.A, sys.B, sys.C))
    for t in (balance(A), balance(A, B, C)):
        assert np.all(np.log2(t) == np.round(np.log2(t)))
        As, Bs, Cs = scale_state(t, A, B, C)
        # exact: transforming back reproduces A bit for bit
        np.testing.assert_array_equal(As * t[:, None] / t[None, :], A)
        assert np.linalg.norm(As) < 1e-2 * np.linalg.norm(A)
        np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(As)),
                                   np.sort_complex(np.linalg.eigvals(A)), rtol=1e-9)


def test_stability_one_vocabulary():
    ct = stability(np.diag([-1.0, -3.0]))
    dtr = stability(np.diag([0.5, 0.2]), 0.1)
    for rec in (ct, dtr):
        assert {"stable", "margin", "decay_rate", "domain"} <= set(rec)
        assert rec["stable"] and rec["margin"] > 0
    assert ct["max_real_part"] == -1.0 and ct["margin"] == 1.0 and ct["decay_rate"] == 1.0
    assert dtr["spectral_radius"] == 0.5 and dtr["margin"] == 0.5
    assert dtr["decay_rate"] == pytest.approx(np.log(2) / 0.1)
    # a zero at s = 0 / z = 1 is marginal, never stable
    assert not stability(np.diag([0.0, -1.0]), tol=1e-9)["stable"]
    assert stability(np.diag([1.0, 0.5]), 1e-3, tol=1e-9)["n_marginal"] == 1
    assert not stability(np.diag([1.5]), 1e-3)["stable"]


def test_zoh_matches_python_control():
    sys = preset("m1", n_modes=4).statespace()
    Phi, Gam = zoh(sys.A, sys.B, 2e-4)
    ref = control.c2d(sys, 2e-4, "zoh")
    np.testing.assert_allclose(Phi, ref.A, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Gam, ref.B, rtol=1e-10, atol=1e-14 * np.abs(ref.B).max())
    # scalar closed form
    Phi1, Gam1 = zoh([[-2.0]], [[3.0]], 0.5)
    assert Phi1[0, 0] == pytest.approx(np.exp(-1.0), rel=1e-14)
    assert Gam1[0, 0] == pytest.approx(1.5 * (1 - np.exp(-1.0)), rel=1e-14)
    d = discretize(sys, 2e-4)
    np.testing.assert_allclose(d.B, ref.B, rtol=1e-10, atol=1e-14 * np.abs(ref.B).max())
    with pytest.raises(ModelError, match="positive"):
        zoh(sys.A, sys.B, 0.0)


# ---------------------------------------------------------------- Riccati
def test_care_scalar_closed_form_and_scipy():
    # a x + x a - x^2 b^2 / r + q = 0  ->  x = r (a + sqrt(a^2 + b^2 q / r)) / b^2
    a, b, q, r = 0.7, 2.0, 3.0, 0.5
    X, info = solve_care([[a]], [[b]], [[q]], [[r]], equation="scalar")
    assert X[0, 0] == pytest.approx(r * (a + np.sqrt(a * a + b * b * q / r)) / b**2, rel=1e-13)
    assert info.method.startswith("slycot.sb02od") and info.residual < 1e-14
    assert info.closed_loop_margin == pytest.approx(np.sqrt(a * a + b * b * q / r), rel=1e-12)
    A, B = _rand(8, 3, 1)
    S = 0.1 * np.random.default_rng(2).standard_normal((8, 3))
    X, info = solve_care(A, B, np.eye(8), np.eye(3), S)
    Xr = sla.solve_continuous_are(A, B, np.eye(8), np.eye(3), s=S)
    np.testing.assert_allclose(X, Xr, rtol=1e-9, atol=1e-10 * np.abs(Xr).max())
    assert care_residual(A, B, np.eye(8), np.eye(3), S, X) < 1e-12


def test_dare_against_scipy_with_cross_term():
    A, B = _rand(7, 2, 3, discrete=True)
    S = 0.05 * np.random.default_rng(4).standard_normal((7, 2))
    R = np.array([[2.0, 0.3], [0.3, 1.0]])
    X, info = solve_dare(A, B, np.eye(7), R, S)
    Xr = sla.solve_discrete_are(A, B, np.eye(7), R, s=S)
    np.testing.assert_allclose(X, Xr, rtol=1e-9, atol=1e-10 * np.abs(Xr).max())
    assert dare_residual(A, B, np.eye(7), R, S, X) < 1e-12
    K = np.linalg.solve(R + B.T @ X @ B, B.T @ X @ A + S.T)
    assert np.max(np.abs(np.linalg.eigvals(A - B @ K))) < 1
    assert info.as_dict()["method"] == info.method


def test_riccati_errors_name_the_equation():
    with pytest.raises(DesignError, match="my eq.*positive definite"):
        solve_care(np.eye(2), np.ones((2, 1)), np.eye(2), [[-1.0]], equation="my eq")
    # (A, B) not stabilisable: an unstable mode that B cannot reach
    A = np.diag([1.0, -1.0])
    B = np.array([[0.0], [1.0]])
    with pytest.raises(DesignError, match=r"eq\. X-1.*no stabilising solution of the CARE"):
        solve_care(A, B, np.eye(2), np.eye(1), equation="eq. X-1")
    with pytest.raises(DesignError, match="DARE"):
        solve_dare(np.diag([1.5, 0.2]), B, np.eye(2), np.eye(1))
    with pytest.raises(ModelError, match="non-finite"):
        solve_care(np.array([[np.nan]]), [[1.0]], [[1.0]], [[1.0]])


def test_48_state_antialiased_completion_designs():
    """The 1 kHz anti-aliased 20-mode beam: eq. 3-20 on 48 states (issue 12)."""
    from ftavc.fdi import design_beard_jones

    sys = add_antialiasing(preset("m1", n_modes=20).statespace(), 600.0, 4)
    bj = design_beard_jones(discretize(sys, 1e-3), [0, 1])
    rinfo = bj.info["riccati"]
    assert rinfo["residual"] < 1e-9 and rinfo["closed_loop_margin"] > 0
    assert bj.info["invariance_residual"] < 1e-9


def test_badly_scaled_dare_needs_preconditioning():
    """Input units 1e12 (R ~ 1e24) and a [q, qdot]-like state scale: solved and verified."""
    A, B = _rand(10, 2, 5, discrete=True)
    t = 2.0 ** np.arange(-20, 20, 4)
    Ab, Bb = A * t[:, None] / t[None, :], 1e12 * B * t[:, None]
    R = 1e24 * np.eye(2)
    # the cost x' x of the original coordinates is diag(t^-2) in the scaled ones
    Qb = np.diag(t**-2.0)
    X, info = solve_dare(Ab, Bb, Qb, R)
    assert info.residual < 1e-8
    K = np.linalg.solve(R + Bb.T @ X @ Bb, Bb.T @ X @ Ab)
    ev = np.linalg.eigvals(Ab - Bb @ K)
    Xr = sla.solve_discrete_are(A, B, np.eye(10), np.eye(2))  # well-scaled reference
    Kr = np.linalg.solve(np.eye(2) + B.T @ Xr @ B, B.T @ Xr @ A)
    np.testing.assert_allclose(np.sort(np.abs(ev)), np.sort(np.abs(np.linalg.eigvals(A - B @ Kr))),
                               rtol=1e-8)
    # the scaled problem spans 36 binary decades of state scale: agreement to 1e-6
    np.testing.assert_allclose(X * t[:, None] * t[None, :], Xr, rtol=1e-6,
                               atol=1e-8 * np.abs(Xr).max())


@pytest.mark.parametrize("repeat", range(3))
def test_slycot_sb02od_sb02md_memory_safe(repeat):
    """CONVENTIONS: slycot ab09bd corrupts memory; SB02OD / SB02MD with dico 'C' and 'D' are
    run many times on 5..60-state problems here (and the file is run repeatedly) with
    garbage collection in between: a corruption shows up as a crash or a wrong answer."""
    import slycot

    for k, n in enumerate((5, 24, 41, 60)):
        for disc in (False, True):
            A, B = _rand(n, 2, 100 * repeat + k, discrete=disc)
            A = A if disc else A - 1.5 * np.eye(n)  # well conditioned: errors mean corruption
            Q, R = np.eye(n), np.eye(2)
            for _ in range(3):
                X = slycot.sb02od(n, 2, np.array(A, order="F"), np.array(B, order="F"),
                                  np.array(Q, order="F"), np.array(R, order="F"),
                                  "D" if disc else "C")[0]
                # hinv='I': with the default 'D' a discrete sort='S' is reversed by SLICOT
                X2 = slycot.sb02md(n, np.array(A, order="F"), np.array(B @ B.T, order="F"),
                                   np.array(Q, order="F"), "D" if disc else "C", hinv="I")[0]
                res = dare_residual if disc else care_residual
                Z = np.zeros((n, 2))
                assert res(A, B, Q, R, Z, X) < 1e-10 and res(A, B, Q, R, Z, X2) < 1e-10
                gc.collect()


# ---------------------------------------------------------------- Lyapunov
@pytest.mark.parametrize("discrete", [False, True])
def test_lyapunov_against_scipy_and_residual(discrete):
    A, B = _rand(9, 2, 7, discrete=discrete)
    if not discrete:
        A = A - (np.max(np.linalg.eigvals(A).real) + 0.5) * np.eye(9)
    Q = B @ B.T
    X = solve_lyapunov(A, Q, discrete)
    ref = sla.solve_discrete_lyapunov(A, Q) if discrete else sla.solve_continuous_lyapunov(A, -Q)
    np.testing.assert_allclose(X, ref, rtol=1e-8, atol=1e-10 * np.abs(ref).max())
    R = A @ X @ A.T - X + Q if discrete else A @ X + X @ A.T + Q
    assert np.linalg.norm(R) < 1e-11 * np.linalg.norm(X)


def test_lyapunov_refuses_singular_equation():
    with pytest.raises(DesignError, match="Stein"):
        solve_lyapunov(np.diag([1.0, 0.5]), np.eye(2), True, equation="Stein test")
    with pytest.raises(DesignError, match="Gramian"):
        solve_lyapunov(np.diag([0.0, -1.0]), np.eye(2), False, equation="Gramian")
