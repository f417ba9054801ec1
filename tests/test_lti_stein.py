"""The blocked triangular Stein solver (ftavc.lti._stein) against the column recursion and
the equation itself, on random and on z = 1-crowded spectra (the sampled structures)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from ftavc.lti._schur_lyap import _stein, _stein_dual
from ftavc.lti._stein import stein_triangular


def _triangular(n: int, crowd: bool, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    if crowd:  # lightly damped modes sampled fast: eigenvalues within 1e-3 of z = 1
        w = rng.uniform(1e-3, 3e-2, n // 2)
        z = np.exp(-1e-4 * w + 1j * w)
        A = sla.block_diag(*[np.array([[e.real, -e.imag], [e.imag, e.real]]) for e in z])
        Q = sla.qr(rng.standard_normal(A.shape))[0]
        A = Q @ A @ Q.T
    else:
        A = rng.standard_normal((n, n))
        A *= 0.97 / np.max(np.abs(np.linalg.eigvals(A)))
    T, Z = sla.schur(A, output="complex")
    C = rng.standard_normal(A.shape)
    return T, Z.conj().T @ (C @ C.T) @ Z


@pytest.mark.parametrize("n", [5, 32, 33, 70, 130])
@pytest.mark.parametrize("crowd", [False, True])
def test_blocked_equals_column_recursion(n, crowd):
    T, C = _triangular(n - n % 2 if crowd else n, crowd, n)
    z = np.diag(T)
    kappa = 1.0 / np.min(np.abs(1.0 - np.outer(z, z.conj())))  # the equation's conditioning
    tol = max(1e-12, 100 * np.finfo(float).eps * kappa)  # two stable orders: cond x eps apart
    for dual, ref in ((False, _stein), (True, _stein_dual)):
        Y = stein_triangular(T, C, dual=dual)
        Y0 = ref(T, C)
        assert np.linalg.norm(Y - Y0) <= tol * np.linalg.norm(Y0)
        Top = T.conj().T if dual else T
        res = np.linalg.norm(Top @ Y @ Top.conj().T - Y + C)
        res0 = np.linalg.norm(Top @ Y0 @ Top.conj().T - Y0 + C)
        assert res <= 10 * res0 + 1e-14 * np.linalg.norm(C)


def test_wrong_equation_is_caught():
    """Sabotage: the dual solution does not solve the primal equation (the check can fail)."""
    T, C = _triangular(70, False, 1)
    Y = stein_triangular(T, C, dual=True)
    assert np.linalg.norm(T @ Y @ T.conj().T - Y + C) > 1e-3 * np.linalg.norm(C)


def test_singular_equation_raises():
    T = np.triu(np.ones((40, 40), complex)) * 0.1
    T[np.diag_indices(40)] = 0.5
    T[20, 20] = 1.0  # z conj(z) = 1
    with pytest.raises(np.linalg.LinAlgError, match="singular Stein"):
        stein_triangular(T, np.eye(40, dtype=complex))
