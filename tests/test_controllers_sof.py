"""Levine-Athans static output feedback: stationarity, monotone cost, stability, errors."""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg as sla
import slycot

from ftavc.controllers import ControllerLibrary, output_feedback, state_weight
from ftavc.exceptions import DesignError, ModelError
from ftavc.models import add_antialiasing, discretize, input_indices, preset

FS = 2000.0  # sample rate of the sampled-data studies (docs/controllers.md)


def _balanced(A, B, C, Q, X0):
    _, (s, _) = sla.matrix_balance(A, permute=False, separate=True)
    ti = 1 / s
    return (ti[:, None] * A * s, ti[:, None] * B, C * s, s[:, None] * Q * s,
            ti[:, None] * X0 * ti[None, :])


def _independent_rel_gradient(A, B, C, Q, R, X0, K, discrete, V=None):
    """Stationarity residual from solvers other than the design's own.

    Discrete with white sensor noise of covariance ``V`` (``u = -K (C x + v)``, the
    ``sensor_noise`` criterion): ``J = tr(P (X0 + B K V K^T B^T)) + tr(R K V K^T)``, whose
    gradient is ``2 ((R + B^T P B) K (C L C^T + V) - B^T P A L C^T)`` with ``L`` driven by
    ``X0 + B K V K^T B^T`` (derived by hand here, independent of the augmented model)."""
    A, B, C, Q, X0 = _balanced(A, B, C, Q, X0)
    Ac = A - B @ K @ C
    Qk = Q + C.T @ K.T @ R @ K @ C
    if discrete:  # SLICOT SB03MD (Barraud), independent of our Schur recursion
        def stein(M, rhs, trana):
            out = slycot.sb03md57(M.copy(), None, -rhs.copy(), dico="D", job="X", trana=trana)
            return out[2] / out[3]
        V = np.zeros((C.shape[0],) * 2) if V is None else V
        P = stein(Ac, Qk, "N")
        L = stein(Ac, X0 + B @ K @ V @ K.T @ B.T, "T")
        lhs = (R + B.T @ P @ B) @ K @ (C @ L @ C.T + V)
        rhs = B.T @ P @ A @ L @ C.T
    else:
        P = sla.solve_continuous_lyapunov(Ac.T, -Qk)
        L = sla.solve_continuous_lyapunov(Ac, -X0)
        lhs = R @ K @ C @ L @ C.T
        rhs = B.T @ P @ L @ C.T
    return np.linalg.norm(lhs - rhs) / max(np.linalg.norm(lhs), np.linalg.norm(rhs))


def _plant(n_modes, discrete):
    s = preset("m1", n_modes=n_modes).statespace()
    if discrete:
        s = discretize(add_antialiasing(s, 600.0, 4), 1 / FS)
    return s


@pytest.mark.parametrize("n_modes,discrete", [(3, False), (20, False), (3, True), (20, True)])
def test_library_sof_stationary_stable_monotone(n_modes, discrete):
    plant = _plant(n_modes, discrete)
    lib = ControllerLibrary(plant, monitored=(0, 1), method="sof")
    assert [m.name for m in lib.modes] == ["none", "u1", "u2", "u1+u2"]
    A, B, C = (np.asarray(x) for x in (plant.A, plant.B, plant.C))
    iu = input_indices(plant, "u")
    Bd = B[:, input_indices(plant, "d")]
    Q = state_weight(plant, 1.0)
    for mode in lib.modes:
        rec = lib.record(mode)
        work = mode.working(3)
        K = rec["gain"]
        assert rec["converged"], rec["stop_reason"]
        assert rec["rel_gradient"] <= 1e-6
        # the discrete library's default criterion has sensor noise ("auto")
        V = (np.diag(np.square(rec["sensor_noise"]["rms"])) if discrete else None)
        assert discrete == ("sensor_noise" in rec)
        rel = _independent_rel_gradient(A, B[:, [iu[w] for w in work]], C, Q,
                                        lib.options["R"] * np.eye(len(work)), Bd @ Bd.T, K,
                                        discrete, V)
        assert rel <= 1e-6, (mode.name, rel)
        if discrete and n_modes == 20:  # sabotage: the check without the noise terms
            # or with 10x the noise fails (measured with the right V 1e-10..8e-9, without
            # noise 4e-6..1.7e-5, 10x 4e-5..1.5e-4; at 3 modes the optimum is interior and
            # the 1e-3 noise moves it by ~1e-7 only)
            for Vbad, tol in ((None, 1e-6), (10 * V, 1e-5)):
                assert _independent_rel_gradient(
                    A, B[:, [iu[w] for w in work]], C, Q, lib.options["R"] * np.eye(len(work)),
                    Bd @ Bd.T, K, discrete, Vbad) > tol, mode.name
        costs = np.asarray(rec["cost_history"])
        assert np.all(np.diff(costs) <= 0.0), "cost increased between iterations"
        eig = np.linalg.eigvals(A - B[:, [iu[w] for w in work]] @ K @ C)
        if discrete:
            assert np.max(np.abs(eig)) < 1
        else:
            assert np.max(eig.real) < 0
        # the library entry is the same gain with zero rows for failed actuators
        Dk = np.asarray(lib[mode].D)
        assert lib[mode].nstates == 0
        np.testing.assert_array_equal(Dk[list(mode.failed)], 0.0)
        np.testing.assert_allclose(-Dk[work], K)


def test_identity_x0_and_newton_vs_fixed_step():
    s = preset("m1", n_modes=20).statespace()[:, ["u2", "u3"]]
    Q = state_weight(s, Ws=1.0)
    res = output_feedback(s, Q, R=1.0)  # X0 = I (issue default)
    assert res.record["converged"] and res.record["rel_gradient"] <= 1e-6
    fixed = output_feedback(s, Q, R=1.0, step="fixed", max_iter=res.record["iterations"])
    assert fixed.record["rel_gradient"] > 1e3 * res.record["rel_gradient"]
    assert fixed.cost >= res.cost * (1 - 1e-12)
    ctrl = res.controller()
    assert ctrl.nstates == 0 and list(ctrl.input_labels) == ["y1", "y2", "y3"]
    np.testing.assert_allclose(np.asarray(ctrl.D), -res.gain)


def test_stabilisation_subproblem_for_unstable_plant():
    s = preset("m1", n_modes=3).statespace()[:, ["u1", "u2", "u3"]]
    A = np.asarray(s.A) + 1.0 * np.eye(6)  # every mode unstable (negative damping)
    sys = control.ss(A, s.B, s.C, s.D, inputs=s.input_labels, outputs=s.output_labels)
    res = output_feedback(sys, state_weight(sys, 1.0), R=1.0)
    assert res.record["max_real_part"] < 0
    assert res.record["converged"]
    assert "collocated" in res.record["start"] or "stabilisation" in res.record["start"]


def test_bad_inputs():
    s = preset("m1", n_modes=3).statespace()[:, ["u1", "u2"]]
    Q = state_weight(s, 1.0)
    with pytest.raises(ModelError, match="indefinite"):
        output_feedback(s, Q - 1e3 * np.eye(6), R=1.0)
    with pytest.raises(ModelError, match="Ws is indefinite"):
        state_weight(s, Ws=np.diag([1.0, -1.0, 1.0]))
    with pytest.raises(ModelError, match="R must be positive definite"):
        output_feedback(s, Q, R=0.0)
    with pytest.raises(DesignError, match="K0 does not stabilise"):
        output_feedback(s, Q, R=1.0, K0=-1e3 * np.ones((2, 3)))
    # unstable mode that no actuator reaches: not stabilisable
    A = np.block([[np.asarray(s.A), np.zeros((6, 1))], [np.zeros((1, 6)), np.ones((1, 1))]])
    B = np.vstack([np.asarray(s.B), np.zeros((1, 2))])
    C = np.hstack([np.asarray(s.C), np.ones((3, 1))])
    bad = control.ss(A, B, C, 0)
    with pytest.raises(DesignError, match="not stabilisable"):
        output_feedback(bad, np.eye(7), R=1.0)
    with pytest.raises(ModelError, match="feed-through"):
        output_feedback(control.ss(s.A, s.B, s.C, np.ones((3, 2))), Q, R=1.0)


@pytest.mark.parametrize("discrete,structure", [(False, None), (False, "diagonal"),
                                                (True, None)])
def test_hessian_matches_finite_differences(discrete, structure):
    """The exact Hessian (continuous: m p Lyapunov solves via the adjoint identity)
    against central differences of the gradient, on the 8-mode beam."""
    from ftavc.controllers._sof_problem import _Problem

    plant = _plant(8, discrete)
    iu = input_indices(plant, "u")
    A, C = np.asarray(plant.A), np.asarray(plant.C)
    B = np.asarray(plant.B)[:, iu]
    free = None if structure is None else np.eye(3, dtype=bool)
    prob = _Problem(A, B, C, state_weight(plant, 1.0), 1e-2 * np.eye(3), np.eye(A.shape[0]),
                    discrete, free)
    rng = np.random.default_rng(7)
    K = 0.02 * np.eye(3) + (0 if free is not None else 0.004 * rng.standard_normal((3, 3)))
    ev = prob.evaluate(K)
    assert ev is not None
    H = prob.hessian(ev)
    idx = np.arange(9) if free is None else np.flatnonzero(free.ravel())
    h = 1e-6 * max(1.0, float(np.abs(K).max()))
    cols = []
    for k in idx:
        E = np.zeros(9)
        E[k] = h
        gp = prob.evaluate(K + E.reshape(3, 3)).G.ravel()[idx]
        gm = prob.evaluate(K - E.reshape(3, 3)).G.ravel()[idx]
        cols.append((gp - gm) / (2 * h))
    Hfd = np.column_stack(cols)
    assert np.linalg.norm(H - Hfd) <= 1e-5 * np.linalg.norm(Hfd)
    assert np.allclose(H, H.T, rtol=0, atol=1e-12 * np.abs(H).max())


def test_modified_newton_reaches_the_same_optimum_in_fewer_steps():
    """60-state plate, u1 failed: the eigenvalue-modified Newton path with step memory
    (default) and the path without them (Anderson-Moore whenever the Hessian is
    indefinite, every line search from the full step) reach the same stationary point;
    the default needs fewer iterations and function evaluations."""
    from ftavc.models import plate_preset

    P = plate_preset("plate4", n_modes=30).statespace()
    iu, idist = input_indices(P, "u"), input_indices(P, "d")
    sub = P[:, ["u2", "u3", "u4"]]
    Bd = np.asarray(P.B)[:, idist]
    Q = state_weight(P, 1.0)
    new = output_feedback(sub, Q, 1e-2 * np.eye(3), X0=Bd @ Bd.T)
    old = output_feedback(sub, Q, 1e-2 * np.eye(3), X0=Bd @ Bd.T, modified_newton=False,
                          step_memory=False)
    assert new.converged and old.converged
    assert abs(new.cost - old.cost) <= 1e-9 * old.cost
    assert new.record["iterations"] < old.record["iterations"]
    assert new.record["function_evaluations"] < old.record["function_evaluations"]
    A, B, C = np.asarray(P.A), np.asarray(P.B)[:, iu[1:]], np.asarray(P.C)
    rel = _independent_rel_gradient(A, B, C, Q, 1e-2 * np.eye(3), Bd @ Bd.T, new.gain, False)
    assert rel <= 1e-6
    assert "modified-newton" in new.record["step_kinds"]
