"""SOF designs at plate sizes (issue 18): eigen-coordinate Hessian, cost-plateau stop.

The Levine-Athans search of :func:`ftavc.controllers.output_feedback` can take its exact
Hessian from the eigenvector basis of the Schur factor (option ``hessian="eigen"``,
falling back to the default ``m p`` triangular Lyapunov solves, ``"schur"``) and stops,
*not* converged, on a cost plateau where the relative gradient no longer falls. Checked
here: the Hessian against the Schur path and against finite differences of the gradient
(an independent reference), the fallback, a sabotaged coupling that the check catches,
the plateau rule on constructed histories, its DesignWarning through the library, and
that a plate library designed by the new search agrees with the old search and is
stationary by solvers other than the design's own.
"""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest
import scipy.linalg as sla

import ftavc.controllers._sof_problem as sof_problem
from ftavc.controllers import ControllerLibrary, output_feedback, state_weight
from ftavc.controllers._sof_problem import _Problem
from ftavc.controllers._sof_search import _plateau
from ftavc.exceptions import DesignWarning, ModelError
from ftavc.models import input_indices, plate_preset
from test_sof_helpers import fd_hessian


def _sub(states: int, working: list[int]):
    """Plate4 with ``states`` states, the actuators ``working`` (0-based) in use."""
    P = plate_preset("plate4", n_modes=states // 2).statespace()
    iu, idist = input_indices(P, "u"), input_indices(P, "d")
    A, B, C, D = (np.asarray(x, float) for x in (P.A, P.B, P.C, P.D))
    cols = [iu[w] for w in working]
    sub = control.ss(A, B[:, cols], C, D[:, cols],
                     inputs=[P.input_labels[c] for c in cols], outputs=list(P.output_labels))
    Bd = B[:, idist]
    return sub, state_weight(P, 1.0), 1e-2 * np.eye(len(working)), Bd @ Bd.T


def _problem(states: int, working: list[int], free=None) -> tuple[_Problem, np.ndarray]:
    sub, Q, R, X0 = _sub(states, working)
    A, B, C = (np.asarray(x, float) for x in (sub.A, sub.B, sub.C))
    prob = _Problem(A, B, C, Q, R, X0, False, free)
    K = np.zeros((len(working), C.shape[0]))
    for r, c in enumerate(working):
        K[r, c] = 0.5  # collocated velocity feedback: stabilising (passive pairs)
    if free is not None:
        K = K * free
    return prob, K


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


@pytest.mark.parametrize("working,structure", [([0, 1, 2, 3], False), ([1, 2, 3], False),
                                               ([1, 2, 3], True)])
def test_eigen_hessian_matches_schur_and_finite_differences(working, structure):
    free = None
    if structure:
        free = np.zeros((len(working), 4), bool)
        for r, c in enumerate(working):
            free[r, c] = True
    prob, K = _problem(40, working, free)
    ev = prob.evaluate(K)
    prob.hessian_method = "eigen"
    H_eig = prob.hessian(ev)
    prob.hessian_method = "schur"
    H_sch = prob.hessian(ev)
    assert prob.hessian_paths == ["eigen", "schur"]
    assert _rel(H_eig, H_sch) <= 1e-10
    H_fd = fd_hessian(prob, K)
    assert _rel(H_eig, H_fd) <= 1e-5


def test_eigen_hessian_falls_back_on_an_ill_conditioned_basis(monkeypatch):
    prob, K = _problem(40, [1, 2, 3])
    prob.hessian_method = "eigen"
    ev = prob.evaluate(K)
    H_eig = prob.hessian(ev)
    monkeypatch.setattr(sof_problem, "EIG_COND_MAX", 0.5)  # every basis counts as bad
    H_fb = prob.hessian(ev)
    assert prob.hessian_paths == ["eigen", "schur"]
    assert _rel(H_fb, H_eig) <= 1e-10


def test_sabotaged_eigen_coupling_is_caught(monkeypatch):
    """Dropping half of the coupling ``N`` must fail the finite-difference check."""
    prob, K = _problem(40, [1, 2, 3])
    prob.hessian_method = "eigen"
    ev = prob.evaluate(K)
    real = sof_problem._coupling_eigen
    monkeypatch.setattr(sof_problem, "_coupling_eigen",
                        lambda *a: 0.5 * real(*a))
    H_bad = prob.hessian(ev)
    monkeypatch.undo()
    assert _rel(H_bad, fd_hessian(prob, K)) > 1e-3


def _opts(**kw):
    return {"plateau_tol": 1e-8, "plateau_window": 3, "tol": 1e-7, **kw}


def test_plateau_rule_on_constructed_histories():
    flat = [10.0, 5.0, 2.0] + [1.0] * 8
    # cost flat, relative gradient oscillating without a new low: plateau
    osc = [1.0, 0.5, 1e-2, 1e-2, 0.3, 0.1, 0.05, 0.2, 0.3, 0.02, 0.4]
    assert _plateau(flat, osc, _opts())
    # cost flat but the gradient still falls tenfold inside the window: converging
    falling = osc[:-3] + [1e-3, 1e-4, 1e-5]
    assert not _plateau(flat, falling, _opts())
    # cost still falling: no plateau
    assert not _plateau(flat[:-3] + [0.9, 0.8, 0.7], osc, _opts())
    # already converged, disabled, or too short a history
    assert not _plateau(flat, osc[:-1] + [1e-8], _opts())
    assert not _plateau(flat, osc, _opts(plateau_tol=None))
    assert not _plateau(flat[:6], osc[:6], _opts())


def test_plateau_stop_is_not_convergence_and_warns():
    sub, Q, R, X0 = _sub(40, [1, 2, 3])
    ref = output_feedback(sub, Q, R, X0=X0)
    assert ref.converged and ref.record["iterations"] > 4
    res = output_feedback(sub, Q, R, X0=X0, plateau_tol=1.0, plateau_window=2)
    assert not res.converged
    assert res.record["stop_reason"].startswith("cost plateau")
    assert res.record["iterations"] < ref.record["iterations"]
    # sabotage of the rule: disabled, the same search converges as before
    off = output_feedback(sub, Q, R, X0=X0, plateau_tol=None)
    assert off.converged and off.record["iterations"] == ref.record["iterations"]
    P = plate_preset("plate4", n_modes=20).statespace()
    with pytest.warns(DesignWarning, match="cost plateau"):
        ControllerLibrary(P, (0, 1), "sof",
                          sof_options={"plateau_tol": 1.0, "plateau_window": 2})


@pytest.mark.parametrize("bad", [{"plateau_window": 0}, {"plateau_tol": -1.0},
                                 {"plateau_window": 2.5}, {"hessian": "lu"}])
def test_bad_search_options_are_named_errors(bad):
    sub, Q, R, X0 = _sub(8, [0, 1])
    with pytest.raises(ModelError):
        output_feedback(sub, Q, R, X0=X0, **bad)


def _independent_rel_gradient(sub, Q, R, X0, K) -> float:
    """Stationarity ``R K C L C^T = B^T P L C^T`` by scipy's Lyapunov solver (balanced
    coordinates), not the design's own Schur recursion."""
    A, B, C = (np.asarray(x, float) for x in (sub.A, sub.B, sub.C))
    _, (s, _) = sla.matrix_balance(A, permute=False, separate=True)
    ti = 1 / s
    A, B, C = ti[:, None] * A * s, ti[:, None] * B, C * s
    Q, X0 = s[:, None] * Q * s, ti[:, None] * X0 * ti[None, :]
    Ac = A - B @ K @ C
    P = sla.solve_continuous_lyapunov(Ac.T, -(Q + C.T @ K.T @ R @ K @ C))
    L = sla.solve_continuous_lyapunov(Ac, -X0)
    lhs, rhs = R @ K @ C @ L @ C.T, B.T @ P @ L @ C.T
    return float(np.linalg.norm(lhs - rhs) / max(np.linalg.norm(lhs), np.linalg.norm(rhs)))


def test_plate_library_agrees_with_the_old_search_and_is_stationary():
    """100-state plate, four modes: the default search (Schur Hessian, plateau stop), the
    old one (no plateau stop) and the eigen-Hessian option all converge. The default
    takes the old path (costs equal to 1e-12: the plateau rule never fires on a
    converging design here); the eigen option's rounding-level differences move the end
    game, so its costs agree to 5e-8 relative (the end-game tolerance ``rel <= 1e-7``
    leaves ~2e-8 of cost). The gains are stationary by an independent solver (1e-5:
    scipy's Lyapunov solutions) and stable."""
    P = plate_preset("plate4", n_modes=50).statespace()
    with warnings.catch_warnings():
        warnings.simplefilter("error", DesignWarning)
        new = ControllerLibrary(P, (0, 1), "sof")
        old = ControllerLibrary(P, (0, 1), "sof", sof_options={"plateau_tol": None})
        eig = ControllerLibrary(P, (0, 1), "sof", sof_options={"hessian": "eigen"})
    for mode in new.modes:
        rn, ro, re = new.record(mode), old.record(mode), eig.record(mode)
        assert rn["converged"] and ro["converged"] and re["converged"], mode
        assert rn["hessians"]["eigen"] == 0 and re["hessians"]["eigen"] > 0
        assert abs(rn["cost"] - ro["cost"]) <= 1e-12 * ro["cost"], mode
        assert abs(re["cost"] - ro["cost"]) <= 5e-8 * ro["cost"], mode
        working = [int(u[1:]) - 1 for u in rn["working"]]
        sub, Q, R, X0 = _sub(100, working)
        for rec in (rn, re):
            assert rec["max_real_part"] < 0
            assert _independent_rel_gradient(sub, Q, R, X0, rec["gain"]) <= 1e-5, mode


def test_stationarity_check_fails_without_iterations():
    """Sabotage of the check above: the stabilising start (no iteration) is not
    stationary, and the independent residual says so."""
    sub, Q, R, X0 = _sub(100, [1, 2, 3])
    res = output_feedback(sub, Q, R, X0=X0, max_iter=0)
    assert not res.converged
    assert _independent_rel_gradient(sub, Q, R, X0, res.gain) > 1e-2
