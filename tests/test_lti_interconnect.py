"""ftavc.lti.closed_loop against python-control's own interconnect (an independent
implementation of the same block diagram)."""

from __future__ import annotations

import control
import numpy as np
import pytest

from ftavc.exceptions import ModelError
from ftavc.lti.interconnect import closed_loop, label_indices


def _plant(rng, n=6, dt=None, feedthrough=True):
    A = rng.standard_normal((n, n)) - 3.0 * np.eye(n)
    if dt is not None:
        A = A / (1.5 * np.max(np.abs(np.linalg.eigvals(A))))
    B = rng.standard_normal((n, 3))
    C = rng.standard_normal((2, n))
    D = 0.3 * rng.standard_normal((2, 3)) if feedthrough else np.zeros((2, 3))
    kw = {"inputs": ["d", "u1", "u2"], "outputs": ["y1", "y2"]}
    return control.ss(A, B, C, D, dt, **kw) if dt else control.ss(A, B, C, D, **kw)


def _controller(rng, nk=3, dt=None, direct=0.4):
    A = rng.standard_normal((nk, nk)) - 4.0 * np.eye(nk)
    if dt is not None:
        A = A / (1.5 * np.max(np.abs(np.linalg.eigvals(A))))
    B, C = rng.standard_normal((nk, 2)), rng.standard_normal((2, nk))
    D = direct * rng.standard_normal((2, 2))
    kw = {"inputs": ["y1", "y2"], "outputs": ["u1", "u2"]}
    return control.ss(A, B, C, D, dt, **kw) if dt else control.ss(A, B, C, D, **kw)


def _monitor(rng, dt=None):
    A = -2.0 * np.eye(2) if dt is None else 0.5 * np.eye(2)
    B, C, D = rng.standard_normal((2, 4)), rng.standard_normal((2, 2)), rng.standard_normal((2, 4))
    kw = {"inputs": ["u1", "u2", "y1", "y2"], "outputs": ["f1", "f2"]}
    return control.ss(A, B, C, D, dt, **kw) if dt else control.ss(A, B, C, D, **kw)


def _reference(P, K, M):
    """The same loop with control.interconnect (summing junction for p)."""
    Pn = control.ss(P.A, P.B, P.C, P.D, P.dt, inputs=["d", "ua1", "ua2"],
                    outputs=["y1", "y2"], name="P")
    Kn = control.ss(K.A, K.B, K.C, K.D, K.dt, inputs=["y1", "y2"], outputs=["u1", "u2"],
                    name="K")
    Mn = control.ss(M.A, M.B, M.C, M.D, M.dt, inputs=["u1", "u2", "y1", "y2"],
                    outputs=["f1", "f2"], name="M")
    s1 = control.summing_junction(inputs=["u1", "p1"], output="ua1", dt=P.dt, name="s1")
    s2 = control.summing_junction(inputs=["u2", "p2"], output="ua2", dt=P.dt, name="s2")
    return control.interconnect([Pn, Kn, Mn, s1, s2], inplist=["d", "p1", "p2"],
                                outlist=["y1", "y2", "u1", "u2", "f1", "f2"], dt=P.dt)


def _frf(sys, w, dt):
    s = np.exp(1j * w * dt) if dt else 1j * w
    A, B, C, D = (np.asarray(M, float) for M in (sys.A, sys.B, sys.C, sys.D))
    return np.stack([C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B) + D for z in s])


@pytest.mark.parametrize("dt", [None, 1e-3])
def test_matches_control_interconnect(dt):
    """python-control refuses algebraic loops, so the controller is strictly proper here
    (the plant keeps its feed-through); the algebraic loop is tested below."""
    rng = np.random.default_rng(7)
    P, K, M = _plant(rng, dt=dt), _controller(rng, dt=dt, direct=0.0), _monitor(rng, dt=dt)
    cl = closed_loop(P, K, M, actuator_faults=True)
    ref = _reference(P, K, M)
    assert list(cl.input_labels) == ["d", "p1", "p2"]
    assert list(cl.output_labels) == ["y1", "y2", "u1", "u2", "f1", "f2"]
    assert cl.nstates == P.nstates + K.nstates + M.nstates
    w = np.array([0.1, 1.0, 7.0, 40.0])
    H, Href = _frf(cl, w, dt), _frf(ref, w, dt)
    assert np.max(np.abs(H - Href)) <= 1e-10 * np.max(np.abs(Href))
    ev = np.sort_complex(np.linalg.eigvals(np.asarray(cl.A)))
    ev_ref = np.sort_complex(np.linalg.eigvals(np.asarray(ref.A)))
    assert np.allclose(ev, ev_ref, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("dt", [None, 1e-3])
def test_algebraic_loop_matches_frequency_domain_identity(dt):
    """With D_u != 0 and D_k != 0: y = (I - P_yu K)^-1 (P_yd d + P_yu p), u_c = K y, at
    every frequency, from the plant's and controller's own responses."""
    rng = np.random.default_rng(11)
    P, K = _plant(rng, dt=dt), _controller(rng, dt=dt)
    cl = closed_loop(P, K, actuator_faults=True)
    w = np.array([0.3, 2.0, 15.0])
    H, HP, HK = _frf(cl, w, dt), _frf(P, w, dt), _frf(K, w, dt)
    for Hk, Pk, Kk in zip(H, HP, HK, strict=True):
        Pyd, Pyu = Pk[:, :1], Pk[:, 1:]
        Y = np.linalg.solve(np.eye(2) - Pyu @ Kk, np.hstack([Pyd, Pyu]))
        ref = np.vstack([Y, Kk @ Y])
        assert np.max(np.abs(Hk - ref)) <= 1e-10 * np.max(np.abs(ref))


def test_static_gain_and_label_wiring_by_name():
    rng = np.random.default_rng(3)
    P = _plant(rng, feedthrough=False)
    Kmat = np.array([[1.0, 0.0], [0.0, 2.0]])
    # controller reading y2 then y1, commanding u2 then u1: wired by label, not position
    K = control.ss([], [], [], -Kmat, inputs=["y2", "y1"], outputs=["u2", "u1"])
    cl = closed_loop(P, K, command_outputs=False)
    Kplant = -np.array([[2.0, 0.0], [0.0, 1.0]])  # u1 = -2 y1, u2 = -1 y2
    A_ref = np.asarray(P.A) + np.asarray(P.B)[:, 1:] @ Kplant @ np.asarray(P.C)
    assert np.allclose(cl.A, A_ref, rtol=1e-13, atol=1e-13)
    assert list(cl.output_labels) == ["y1", "y2"]


def test_errors_name_the_problem():
    rng = np.random.default_rng(1)
    P = _plant(rng)
    with pytest.raises(ModelError, match="time base"):
        closed_loop(P, _controller(rng, dt=1e-3))
    K = control.ss([], [], [], np.zeros((2, 2)), inputs=["y1", "y9"], outputs=["u1", "u2"])
    with pytest.raises(ModelError, match="y9"):
        closed_loop(P, K)
    # D_u D_k = I: the algebraic loop has no solution
    P1 = control.ss([[-1.0]], [[0.0, 1.0]], [[1.0]], [[0.0, 1.0]], inputs=["d", "u1"],
                    outputs=["y1"])
    K1 = control.ss([], [], [], [[1.0]], inputs=["y1"], outputs=["u1"])
    with pytest.raises(ModelError, match="ill-posed"):
        closed_loop(P1, K1)


def test_label_indices_is_strict():
    assert label_indices(["d", "dA1", "d2", "u1", "u"], "d") == [0, 2]
    assert label_indices(["u1", "u10", "uc1"], "u") == [0, 1]
