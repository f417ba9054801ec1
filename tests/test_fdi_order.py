"""Beard-Jones detection order > 1 (ftavc.fdi.bj_order): strain sensing (order 2) and the
4-pole anti-aliased beam (order 5).

Every assertion is against a reference computed here from the plant alone: the Krylov
detection space ``W = [f, A f, .., A^(nu-1) f]`` built from the design model's ``A`` and
``b_i`` (not from the design's own record), the eigenvalues of ``A - L'C`` restricted to it,
and the eigenvalues of the full filter matrix.
"""

from __future__ import annotations

import numpy as np
import pytest

from ftavc.exceptions import DesignError, DetectabilityError
from ftavc.fdi import analyze_detectability, bj_order, design_beard_jones
from ftavc.models import add_antialiasing, input_indices, preset


@pytest.fixture(scope="module")
def models():
    return {
        "strain3": preset("m1", n_modes=3, sensing="strain").statespace(),
        "strain20": preset("m1", n_modes=20, sensing="strain").statespace(),
        "aa20": add_antialiasing(preset("m1", n_modes=20).statespace(), 600.0, 4),
    }


def _krylov(A: np.ndarray, f: np.ndarray, order: int) -> np.ndarray:
    """Orthonormal basis of span{f, A f, .., A^(order-1) f} (Gram-Schmidt twice)."""
    Q = np.zeros((A.shape[0], 0))
    v = f / np.linalg.norm(f)
    for _ in range(order):
        w = v.copy()
        for _ in range(2):
            w = w - Q @ (Q.T @ w)
        Q = np.column_stack([Q, w / np.linalg.norm(w)])
        v = A @ v
        v = v / np.linalg.norm(v)
    return Q


def _reference_check(sys, bj, orders):
    """The defining property on the full detection space, from the plant alone: span W is
    invariant under G = A - L'C, and G restricted to it has the eigenvalues Delta."""
    A = np.asarray(sys.A, float)
    B = np.asarray(sys.B, float)
    G = np.asarray(bj.filter.A, float)
    # balance once (exact powers of two) so that the Krylov vectors are computable
    from ftavc.lti import balance as lti_balance

    t = lti_balance(A)
    As = A * t[None, :] / t[:, None]
    Gs = G * t[None, :] / t[:, None]
    iu = input_indices(sys, "u")
    pos = 0
    for i, o in enumerate(orders):
        f = B[:, iu[i]] / t
        W = _krylov(As, f, o)
        GW = Gs @ W
        leak = np.linalg.norm(GW - W @ (W.T @ GW)) / (np.linalg.norm(As, 2) * np.linalg.norm(W))
        assert leak < 1e-10, (i, leak)
        lam = np.sort(np.linalg.eigvals(W.T @ GW).real)
        want = np.sort(np.asarray(bj.detection_eigenvalues[pos: pos + o], float))
        np.testing.assert_allclose(lam, want, rtol=1e-8)
        pos += o


def test_strain_sensing_order_two(models):
    sys = models["strain20"]
    rep = analyze_detectability(sys, [0, 1])
    assert rep.detection_orders == [2, 2]
    with pytest.raises(DetectabilityError, match="detection order 2"):
        design_beard_jones(sys, [0, 1])
    bj = design_beard_jones(sys, [0, 1], higher_order=True)
    rec = bj.info["detection_order"]
    assert rec["detection_orders"] == [2, 2]
    assert rec["invariance_full"] < 1e-10 and rec["invariance_eigen"] < 1e-10
    assert rec["eigenvalue_error"] < 1e-9
    _reference_check(sys, bj, [2, 2])
    # every eigenvalue of the filter is where the design says (bookkeeping), all stable
    assert bj.info["eigenvalue_bookkeeping"] == "40/40"
    assert np.max(np.linalg.eigvals(np.asarray(bj.filter.A)).real) < 0


def test_antialiased_order_five_is_accurate(models):
    """The case the experimental path got wrong: 52 states, order 5; with the previous
    default Delta the basis condition is ~3e11 and eigenvalues moved by ~1e-2."""
    sys = models["aa20"]
    bj = design_beard_jones(sys, [0, 1], higher_order=True)
    rec = bj.info["detection_order"]
    assert rec["detection_orders"] == [5, 5]
    assert rec["default_choice"]["rule"] == ["chain time scale"] * 2
    assert min(rec["default_choice"]["previous_default_condition"]) > 1e9
    assert max(rec["chain_condition"]) < 1e3
    assert rec["invariance_full"] < 1e-10
    assert rec["eigenvalue_error"] < 1e-8
    _reference_check(sys, bj, [5, 5])
    # the two fixed eigenvalues at s = 0 (strain-rate) are marginal, nothing unstable
    assert bj.fixed_classification == ["marginal", "marginal"]
    ev = np.linalg.eigvals(np.asarray(bj.filter.A))
    assert np.sum(ev.real > -1e-6) == 2
    assert bj.info["eigenvalue_bookkeeping"] == "52/52"


def test_ill_conditioned_delta_is_refused(models):
    """Delta all slow on the order-5 chain: the eigenvector basis is ~1e11 conditioned, the
    assigned eigenvalues are not the filter's: refused with the number (not returned)."""
    sys = models["aa20"]
    slow = -2 * np.pi * 10 * (1 + 0.25 * np.arange(10))
    with pytest.raises(DesignError, match="ill conditioned"):
        design_beard_jones(sys, [0, 1], slow, higher_order=True)


def test_well_conditioned_previous_default_is_kept(models):
    """3-mode strain sensing: the previous default (basis condition ~1e2) is kept, so the
    shipped m1 study designs are unchanged."""
    bj = design_beard_jones(models["strain3"], [0, 1], higher_order=True)
    np.testing.assert_allclose(bj.detection_eigenvalues,
                               -2 * np.pi * 10 * (1 + 0.25 * np.arange(4)))
    assert bj.info["detection_order"]["default_choice"]["rule"] == ["previous default"] * 2
    _reference_check(models["strain3"], bj, [2, 2])


def test_chain_condition_reference():
    """chain_condition against a hand computation: a 2-state chain f = e1, A e1 = e2."""
    A = np.array([[0.0, 0.0], [1.0, 0.0]])
    f = np.array([1.0, 0.0])
    lam = np.array([-1.0, -3.0])
    # v_1 = (A - l2 I) f = [3, 1] / |.|, v_2 = (A - l1 I) f = [1, 1] / |.|
    V = np.column_stack([np.array([3.0, 1.0]) / np.sqrt(10), np.array([1.0, 1.0]) / np.sqrt(2)])
    sv = np.linalg.svd(V, compute_uv=False)
    assert abs(bj_order.chain_condition(A, f, lam) - sv[0] / sv[-1]) < 1e-12
    assert bj_order.chain_condition(A, f, lam[:1]) == 1.0


def test_sabotage_record_detects_wrong_gain(models):
    """The verification can fail: a gain perturbed off the detection space shows up in the
    full-space invariance and in the eigenvalue error."""
    sys = models["strain20"]
    bj = design_beard_jones(sys, [0, 1], higher_order=True)
    A = np.asarray(sys.A, float)
    G = np.asarray(bj.filter.A, float)
    rng = np.random.default_rng(0)
    Gbad = G + 1e-6 * np.linalg.norm(G) * rng.standard_normal(G.shape) / G.shape[0]
    from ftavc.lti import balance as lti_balance

    t = lti_balance(A)
    As = A * t[None, :] / t[:, None]
    iu = input_indices(sys, "u")
    F = np.asarray(sys.B, float)[:, iu[:2]] / t[:, None]
    W, M = [], np.zeros((4, 4))
    pos = 0
    for i in range(2):
        w0 = F[:, i]
        W += [w0, As @ w0]
        lam = bj.detection_eigenvalues[pos: pos + 2]
        # companion block in the basis [f, A f]: G A f = -a0 f - a1 A f
        a1, a0 = -(lam[0] + lam[1]), lam[0] * lam[1]
        M[pos: pos + 2, pos: pos + 2] = [[0.0, -a0], [1.0, -a1]]
        pos += 2
    W = np.column_stack(W)
    good = bj_order.order_record(G * t[None, :] / t[:, None], W, M, As, F,
                                 bj.detection_eigenvalues, [2, 2])
    bad = bj_order.order_record(Gbad * t[None, :] / t[:, None], W, M, As, F,
                                bj.detection_eigenvalues, [2, 2])
    assert good["invariance_full"] < 1e-10 and good["eigenvalue_error"] < 1e-9
    assert bad["invariance_full"] > 1e-8 or bad["eigenvalue_error"] > 1e-6


def test_order_five_filter_keeps_decoupling_through_exact_zoh(models):
    """The simulation path: plant and order-5 filter in series, discretised by
    ftavc.lti.zoh at 5 kHz and stepped 0.3 s with a unit u1 fault. The u1 output reads 1
    (steady), the u2 output stays at round-off (raw expm leaked 5e-3 here)."""
    import control

    from ftavc.lti import zoh

    sys = models["aa20"]
    bj = design_beard_jones(sys, [0, 1], higher_order=True)
    mon = bj.monitor
    A0, B0, C0 = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C))
    yc = [list(mon.input_labels).index(lab) for lab in sys.output_labels]
    By, Dy = np.asarray(mon.B)[:, yc], np.asarray(mon.D)[:, yc]
    n0, nm = A0.shape[0], mon.nstates
    A = np.block([[A0, np.zeros((n0, nm))], [By @ C0, np.asarray(mon.A)]])
    b = np.concatenate([B0[:, input_indices(sys, "u")[0]], np.zeros(nm)])
    C = np.hstack([Dy @ C0, np.asarray(mon.C)])
    Phi, Gam = zoh(A, b[:, None], 2e-4)
    x = np.zeros(A.shape[0])
    for _ in range(1500):
        x = Phi @ x + Gam[:, 0]
    r = C @ x
    assert abs(r[0] - 1.0) < 1e-3 and abs(r[1]) < 1e-8, r
    assert control.ss(A, b[:, None], C, 0).nstates == A.shape[0]


def test_discrete_order_two_direction():
    """Discrete time: a position-only direction on strain-rate sensors has order 2
    (C v = 0, C Phi v != 0); the default Delta stays away from deadbeat (|z| >= 0.05) and
    the design is accurate."""
    from ftavc.models import discretize

    sys = discretize(preset("m1", n_modes=20).statespace(), 2e-4)
    v = np.zeros(sys.nstates)
    v[0] = 1.0
    b1 = np.asarray(sys.B)[:, input_indices(sys, "u")[0]]
    bj = design_beard_jones(sys, [v, b1], higher_order=True)
    rec = bj.info["detection_order"]
    assert bj.analysis.detection_orders == [2, 1]
    assert np.all(np.abs(bj.detection_eigenvalues) >= 0.05)
    assert np.all(np.abs(bj.detection_eigenvalues) < 1.0)
    assert rec["invariance_full"] < 1e-10 and rec["eigenvalue_error"] < 1e-9
    assert rec["default_choice"]["previous_default_condition"][0] > 1e3
    assert rec["chain_condition"][0] < 10.0


def _orthogonal_mix(sys, seed):
    """The exactly balanced model under a random orthogonal similarity (another basis)."""
    import control

    from ftavc.lti import balance as lti_balance
    from ftavc.lti import scale_state

    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    As, Bs, Cs = scale_state(lti_balance(A, B, C), A, B, C)
    Q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal(A.shape))
    return control.ss(Q.T @ As @ Q, Q.T @ Bs, Cs @ Q, D, inputs=list(sys.input_labels),
                      outputs=list(sys.output_labels))


def _fault_monitor_error(plant, bj, mon_A=None):
    """Fault -> monitor transfer of bj.monitor on ``plant`` (series balanced) against the
    chain reference prod lambda / (lambda - s) computed here from Delta."""
    from ftavc.lti import balance as lti_balance

    mon = bj.monitor
    iu = input_indices(plant, "u")[:2]
    A, C = np.asarray(plant.A, float), np.asarray(plant.C, float)
    F = np.asarray(plant.B, float)[:, iu]
    yc = [mon.input_labels.index(lab) for lab in plant.output_labels]
    G = np.asarray(mon.A, float) if mon_A is None else mon_A
    Ly, Cm = np.asarray(mon.B, float)[:, yc], np.asarray(mon.C, float)
    Dy = np.asarray(mon.D, float)[:, yc]
    n, m = A.shape[0], G.shape[0]
    Ab = np.block([[A, np.zeros((n, m))], [Ly @ C, G]])
    Bb = np.vstack([F, np.zeros((m, 2))])
    Cb = np.hstack([Dy @ C, Cm])
    t = lti_balance(Ab, Bb, Cb)
    Ab, Bb, Cb = Ab * t[None, :] / t[:, None], Bb / t[:, None], Cb * t[None, :]
    d = bj.detection_eigenvalues
    num = den = 0.0
    for x in 2j * np.pi * np.array([3.0, 17.0, 60.0]):
        T = Cb @ np.linalg.solve(x * np.eye(n + m) - Ab, Bb)
        ref = np.diag([np.prod(d[:5] / (d[:5] - x)), np.prod(d[5:] / (d[5:] - x))])
        num += np.linalg.norm(T - ref) ** 2
        den += np.linalg.norm(ref) ** 2
    return float(np.sqrt(num / den))


def test_order_five_in_orthogonal_coordinates(models):
    """The 52-state order-5 design in orthogonally mixed coordinates (refused before: the
    rank decision of (A_f, C_f) found 30 unobservable modes against 2 zeros): designed in
    the staircase basis of (A, C), realised there because the mixed coordinates cannot
    carry A - L'C (|L'C| / |A| ~ 5e8), and the monitor on the raw plant is the chain."""
    raw = models["aa20"]
    bj_raw = design_beard_jones(raw, [0, 1], higher_order=True)
    rec_raw = bj_raw.info["detection_order"]
    assert rec_raw["realization"] == "model" and rec_raw["realization_error"]["model"] < 1e-8
    assert _fault_monitor_error(raw, bj_raw) < 1e-8  # measured 2e-10
    bj = design_beard_jones(_orthogonal_mix(raw, 1), [0, 1], higher_order=True)
    rec = bj.info["detection_order"]
    assert rec["detection_orders"] == [5, 5] and rec["invariance_full"] < 1e-12
    assert rec["realization"] == "staircase"
    assert rec["realization_error"]["model"] > 1e-2  # the mixed coordinates: O(1) wrong
    assert rec["realization_error"]["staircase"] < 1e-3  # measured 1.6e-4 (the mixed plant)
    np.testing.assert_allclose(bj.detection_eigenvalues, bj_raw.detection_eigenvalues,
                               rtol=1e-9)
    err = _fault_monitor_error(raw, bj)  # coordinate free: the monitor sees only (u, y)
    assert err < 1e-5, err  # measured 1e-6
    # sabotage: a 1e-9 relative error in the realised filter matrix is seen
    G = np.asarray(bj.monitor.A, float)
    bad = G + 1e-9 * np.linalg.norm(G) * np.random.default_rng(0).standard_normal(G.shape) / 52
    assert _fault_monitor_error(raw, bj, bad) > 10 * err
