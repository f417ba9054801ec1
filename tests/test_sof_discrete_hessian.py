"""The exact Hessian of the discrete Levine-Athans cost (issue 18: SOF at plate sizes).

:meth:`ftavc.controllers._sof_problem._Problem._hessian_discrete` uses the continuous
Hessian's form ``H = 2 (R_e (x) M + N + N^T)`` with ``m p`` Stein solves for ``dL`` (the
adjoint identity replaces the ``dP`` solves), in complex Schur coordinates or in the
eigenvector basis of the Schur factor. Checked against an independent reference: the
direct differentiation of the stationarity condition with *both* ``dL`` and ``dP`` solved
by ``scipy.linalg.solve_discrete_lyapunov`` (no code of ours), and against central
differences of the gradient; plus the fallback and a sabotaged coupling that the check
catches.
"""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg as sla

import ftavc.controllers._sof_problem as sof_problem
from ftavc.controllers import state_weight
from ftavc.controllers._sof_problem import _Problem
from ftavc.models import input_indices, plate_preset
from ftavc.models.signals import discretize
from test_sof_helpers import fd_hessian

DT = 2e-4


def _problem(states: int, working: list[int], diagonal: bool = False):
    P = discretize(plate_preset("plate4", n_modes=states // 2).statespace(), DT)
    iu, idist = input_indices(P, "u"), input_indices(P, "d")
    A, B, C = (np.asarray(x, float) for x in (P.A, P.B, P.C))
    Bu = B[:, [iu[w] for w in working]]
    Bd = B[:, idist]
    free = None
    K = np.zeros((len(working), C.shape[0]))
    for r, c in enumerate(working):
        K[r, c] = 0.02  # collocated velocity feedback, small: stabilising when sampled
    if diagonal:
        free = K != 0
    else:
        K = K + 0.002 * np.random.default_rng(3).standard_normal(K.shape)
    prob = _Problem(A, Bu, C, state_weight(P, 1.0), 1e-2 * np.eye(len(working)), Bd @ Bd.T,
                    True, free)
    return prob, K


def _reference_hessian(prob: _Problem, K: np.ndarray) -> np.ndarray:
    """``d vec(dJ/dK) / d vec(K)`` from the product rule on
    ``dJ/dK = 2 ((R + B^T P B) K C L C^T - B^T P A L C^T)`` with ``dL``, ``dP`` of every
    entry solved by scipy (balanced coordinates of ``prob``: ``K`` is unchanged by them)."""
    A, B, C, R = prob.A, prob.B, prob.C, prob.R
    Ac = A - B @ K @ C
    P = sla.solve_discrete_lyapunov(Ac.T, prob.Q + C.T @ K.T @ R @ K @ C)
    L = sla.solve_discrete_lyapunov(Ac, prob.X0)
    M = C @ L @ C.T
    Re = R + B.T @ P @ B
    m, p = K.shape
    cols = []
    for i in range(m):
        for j in range(p):
            Dl = np.zeros((m, p))
            Dl[i, j] = 1.0
            dA = -B @ Dl @ C
            dQ = C.T @ Dl.T @ R @ K @ C + C.T @ K.T @ R @ Dl @ C
            dL = sla.solve_discrete_lyapunov(Ac, dA @ L @ Ac.T + Ac @ L @ dA.T)
            dP = sla.solve_discrete_lyapunov(Ac.T, dA.T @ P @ Ac + Ac.T @ P @ dA + dQ)
            dG = (B.T @ dP @ B @ K @ M + Re @ (Dl @ M + K @ C @ dL @ C.T)
                  - B.T @ dP @ A @ L @ C.T - B.T @ P @ A @ dL @ C.T)
            cols.append(2.0 * dG.ravel())
    H = np.column_stack(cols)
    if prob.idx is not None:
        H = H[np.ix_(prob.idx, prob.idx)]
    return (H + H.T) / 2


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


@pytest.mark.parametrize("working,diagonal", [([0, 1, 2, 3], False), ([1, 2, 3], False),
                                              ([0, 2, 3], True)])
def test_discrete_hessian_matches_scipy_reference_and_finite_differences(working, diagonal):
    prob, K = _problem(40, working, diagonal)
    ev = prob.evaluate(K)
    assert ev is not None
    H_sch = prob.hessian(ev)
    prob.hessian_method = "eigen"
    H_eig = prob.hessian(ev)
    assert prob.hessian_paths == ["schur", "eigen"]
    H_ref = _reference_hessian(prob, K)
    # measured: reference 8e-14..9e-14, eigen 1.7e-15, finite differences 4e-8..5e-8
    assert _rel(H_sch, H_ref) <= 1e-10
    assert _rel(H_eig, H_sch) <= 1e-12
    assert _rel(H_sch, fd_hessian(prob, K, h=1e-7)) <= 1e-6
    np.testing.assert_allclose(H_sch, H_sch.T, rtol=0, atol=1e-12 * np.abs(H_sch).max())


def test_discrete_eigen_hessian_falls_back_on_an_ill_conditioned_basis(monkeypatch):
    prob, K = _problem(40, [1, 2, 3])
    prob.hessian_method = "eigen"
    ev = prob.evaluate(K)
    H_eig = prob.hessian(ev)
    monkeypatch.setattr(sof_problem, "EIG_COND_MAX", 0.5)
    H_fb = prob.hessian(ev)
    assert prob.hessian_paths == ["eigen", "schur"]
    assert _rel(H_fb, H_eig) <= 1e-10


@pytest.mark.parametrize("path", ["schur", "eigen"])
def test_sabotaged_discrete_coupling_is_caught(monkeypatch, path):
    """Half of each ``dL`` (Schur path) or of ``N`` (eigen path) fails the reference."""
    prob, K = _problem(40, [0, 1, 2, 3])
    prob.hessian_method = path
    ev = prob.evaluate(K)
    if path == "schur":
        real = sof_problem.stein_triangular
        monkeypatch.setattr(sof_problem, "stein_triangular", lambda *a, **k: 0.5 * real(*a, **k))
    else:
        real = sof_problem._coupling_eigen
        monkeypatch.setattr(sof_problem, "_coupling_eigen", lambda *a, **k: 0.5 * real(*a, **k))
    H_bad = prob.hessian(ev)
    monkeypatch.undo()
    assert _rel(H_bad, _reference_hessian(prob, K)) > 1e-2


def test_discrete_design_on_sampled_plate_is_stationary_by_scipy():
    """A noise-free discrete design (60-state plate at 5 kHz, u1 failed) ends where the
    gradient recomputed with scipy's solvers vanishes (relative 1e-6)."""
    from ftavc.controllers import output_feedback

    P = discretize(plate_preset("plate4", n_modes=30).statespace(), DT)
    Bd = np.asarray(P.B)[:, input_indices(P, "d")]
    sub = P[:, ["u2", "u3", "u4"]]
    Q = state_weight(P, 1.0)
    res = output_feedback(sub, Q, 1e-2 * np.eye(3), X0=Bd @ Bd.T, sensor_noise=None)
    assert res.converged
    A, B, C = (np.asarray(x, float) for x in (sub.A, sub.B, sub.C))
    K, R = res.gain, 1e-2 * np.eye(3)
    Ac = A - B @ K @ C
    Pm = sla.solve_discrete_lyapunov(Ac.T, Q + C.T @ K.T @ R @ K @ C)
    L = sla.solve_discrete_lyapunov(Ac, Bd @ Bd.T)
    t1 = (R + B.T @ Pm @ B) @ K @ C @ L @ C.T
    t2 = B.T @ Pm @ A @ L @ C.T
    assert np.linalg.norm(t1 - t2) <= 1e-6 * max(np.linalg.norm(t1), np.linalg.norm(t2))
    assert isinstance(sub, control.StateSpace) and sub.dt == DT
