"""Recursive blocked quasi-triangular Sylvester / Lyapunov solver vs LAPACK and scipy."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.linalg.lapack import dtrsyl

from ftavc.lti._schur_lyap import LyapunovPair, lyap_residual
from ftavc.lti._sylvester import trlyap, trsyl

TOL = 1e-10  # relative agreement with LAPACK dtrsyl / scipy (both backward stable)


def _schur(n: int, seed: int, shift: float) -> np.ndarray:
    """Real Schur factor with many 2x2 blocks (lightly damped complex pairs)."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n)) - shift * np.eye(n)
    return sla.schur(A, output="real")[0]


@pytest.mark.parametrize("ta,tb", [("N", "N"), ("N", "T"), ("T", "N"), ("T", "T")])
@pytest.mark.parametrize("m,n", [(7, 130), (130, 9), (150, 150), (3, 3)])
def test_trsyl_matches_lapack(ta, tb, m, n):
    A = _schur(m, 1, 0.0) if m > 3 else np.triu(np.ones((m, m))) + np.eye(m)
    B = _schur(n, 2, -4.0 * np.sqrt(n))  # eigenvalues of B far from those of -A
    C = np.random.default_rng(3).standard_normal((m, n))
    X = trsyl(A, B, C, ta, tb, leaf=16)
    X0, scale, info = dtrsyl(A, B, C, trana=ta, tranb=tb)
    assert info >= 0 and scale == 1.0
    assert np.linalg.norm(X - X0) <= TOL * np.linalg.norm(X0)
    opA = A.T if ta == "T" else A
    opB = B.T if tb == "T" else B
    res = np.linalg.norm(opA @ X + X @ opB - C)
    assert res <= 1e-12 * (np.linalg.norm(opA) + np.linalg.norm(opB)) * np.linalg.norm(X)


def test_split_never_cuts_a_2x2_block():
    T = _schur(40, 4, 0.0)
    pairs = np.flatnonzero(np.diag(T, -1) != 0)
    assert pairs.size > 5  # the test needs complex pairs
    for leaf in (2, 3, 5, 8):  # leaves this small force splits next to every block
        C = np.random.default_rng(leaf).standard_normal((40, 40))
        X = trsyl(T, T + 20 * np.eye(40), C, "N", "N", leaf=leaf)
        X0 = sla.solve_sylvester(T, T + 20 * np.eye(40), C)
        assert np.linalg.norm(X - X0) <= 1e-9 * np.linalg.norm(X0)


@pytest.mark.parametrize("dual", [False, True])
@pytest.mark.parametrize("n", [5, 64, 65, 203])
def test_trlyap_matches_scipy(dual, n):
    rng = np.random.default_rng(n)
    A = rng.standard_normal((n, n)) - 1.5 * np.sqrt(n) * np.eye(n)  # stable
    T, Z = sla.schur(A, output="real")
    Q = rng.standard_normal((n, n))
    Q = Q @ Q.T
    Y = trlyap(T, Z.T @ Q @ Z, dual=dual, leaf=16)
    X = Z @ Y @ Z.T
    ref = sla.solve_continuous_lyapunov(A.T if dual else A, Q)  # A X + X A^T = Q
    assert np.linalg.norm(X - ref) <= TOL * np.linalg.norm(ref)
    assert np.allclose(Y, Y.T, rtol=0, atol=0)


def test_lyapunov_pair_residual_on_a_lightly_damped_structure():
    # 60 lightly damped modes spanning three decades: the beam/plate shape of A
    w = np.logspace(1, 4, 60)
    A = np.zeros((120, 120))
    for k, wk in enumerate(w):
        A[2 * k:2 * k + 2, 2 * k:2 * k + 2] = [[0, 1], [-wk**2, -2 * 0.01 * wk]]
    M = np.linalg.qr(np.random.default_rng(0).standard_normal((120, 120)))[0]
    A = M @ A @ M.T
    Q = np.eye(120)
    pair = LyapunovPair(A, False)
    for dual in (False, True):
        X = pair.cost_matrix(Q) if dual else pair.covariance(Q)
        assert lyap_residual(A, X, Q, False, transpose=dual) < 1e-13


def test_bad_arguments_raise():
    T = np.eye(3)
    with pytest.raises(ValueError, match="trana"):
        trsyl(T, T, np.ones((3, 3)), "X", "N")
    with pytest.raises(ValueError, match="shapes"):
        trsyl(T, T, np.ones((3, 2)))
    with pytest.raises(ValueError, match="shapes"):
        trlyap(T, np.ones((2, 2)))


def test_scaled_leaf_falls_back_to_lapack(monkeypatch):
    """A leaf that dtrsyl has to scale (near overflow) sends the whole problem to dtrsyl,
    whose scale is divided out: the answer is still the solution."""
    import ftavc.lti._sylvester as syl

    calls = {"n": 0}
    real = syl.dtrsyl

    def scaled(A, B, C, trana="N", tranb="N"):
        X, scale, info = real(A, B, C, trana=trana, tranb=tranb)
        calls["n"] += 1
        return X * 0.5, 0.5 * scale, info  # what LAPACK returns when it must scale

    monkeypatch.setattr(syl, "dtrsyl", scaled)
    T = _schur(90, 5, 12.0)
    C = np.random.default_rng(9).standard_normal((90, 90))
    C = C + C.T
    Y = trlyap(T, C, leaf=16)
    assert calls["n"] >= 2  # one leaf, then the whole problem
    assert np.linalg.norm(T @ Y + Y @ T.T - C) <= 1e-12 * np.linalg.norm(C)
