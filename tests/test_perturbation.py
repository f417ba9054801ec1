"""Perturbation tests: the designs on "another machine" (issue 12 item 3).

A different CPU / BLAS gives different rounding; these tests emulate it by repeating each
design on (a) a random orthogonal similarity transform of the plant and (b) the plant with
every entry perturbed by 1e-12 relative, and assert that

* the defining property still holds on the perturbed plant (invariance ``(A - L C) F = F
  Delta``, Riccati residual, closed-loop stability, ``W S = Z``, exact ARX recovery), and
* the coordinate-free results agree with the unperturbed design to a stated tolerance:
  eigenvalues fixed by the problem, transfer functions at a few frequencies, static gains
  (outputs are unchanged by a state transform), fitted ARX coefficients.

Orthogonal transforms are applied to the exactly balanced model (power-of-two diagonal
similarity, :func:`ftavc.lti.balance`): an orthogonal mix of the raw ``[q, qdot]`` Ritz
coordinates (entries 1..1e8) is a different, badly conditioned problem, not the same problem
rounded differently.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from ftavc.controllers import output_feedback, state_weight
from ftavc.controllers.h2 import closed_loop_lft, generalized_plant, h2_design, h2_norm
from ftavc.exceptions import DesignError
from ftavc.fdi import design_beard_jones, design_parity
from ftavc.fdi._linalg import gap_rank
from ftavc.lti import balance, scale_state
from ftavc.models import discretize, modal_reduction, preset
from ftavc.sysid import ArxModel, fit_arx, simulate

DT = 2e-4
EPS = 1e-12


# ---------------------------------------------------------------- perturbations
def _ss_like(sys, A, B, C, D):
    kw = {"inputs": list(sys.input_labels), "outputs": list(sys.output_labels)}
    return control.ss(A, B, C, D, sys.dt, **kw) if sys.isdtime() else control.ss(A, B, C, D, **kw)


def _orthogonal(sys, seed: int):
    """Random orthogonal similarity of the exactly balanced model."""
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    t = balance(A, B, C)
    As, Bs, Cs = scale_state(t, A, B, C)
    Q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal(A.shape))
    return _ss_like(sys, Q.T @ As @ Q, Q.T @ Bs, Cs @ Q, D), t, Q


def _perturbed(sys, seed: int, eps: float = EPS):
    """Every nonzero entry multiplied by ``1 + eps * N(0, 1)``."""
    rng = np.random.default_rng(seed)
    mats = [np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D)]
    return _ss_like(sys, *[m * (1 + eps * rng.standard_normal(m.shape)) for m in mats])


def _points(sys, hz=(3.0, 17.0, 60.0, 240.0)):
    w = 2 * np.pi * np.asarray(hz)
    return np.exp(1j * w * sys.dt) if sys.isdtime() else 1j * w


def _tf(sys, x):
    A, B, C, D = (np.asarray(m, complex) for m in (sys.A, sys.B, sys.C, sys.D))
    if A.shape[0] == 0:
        return D
    return C @ np.linalg.solve(x * np.eye(A.shape[0]) - A, B) + D


def _rel(a, b) -> float:
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / max(np.linalg.norm(b), 1e-300))


# ---------------------------------------------------------------- Beard-Jones
def _fault_to_monitor(bj, x):
    """Plant (design model, fault inputs) in series with the monitor, known inputs zero:
    coordinate free (eq. 3-17: fault i drives only monitor output i)."""
    dm, mon = bj.design_model, bj.monitor
    fcols = [j for j, lab in enumerate(dm.input_labels) if lab.startswith("fault_")]
    ycols = [mon.input_labels.index(lab) for lab in dm.output_labels]
    A, F, C = np.asarray(dm.A), np.asarray(dm.B)[:, fcols], np.asarray(dm.C)
    G, Ly = np.asarray(mon.A), np.asarray(mon.B)[:, ycols]
    Cm, Dy = np.asarray(mon.C), np.asarray(mon.D)[:, ycols]
    n, m = A.shape[0], G.shape[0]
    Ab = np.block([[A, np.zeros((n, m))], [Ly @ C, G]])
    Bb = np.vstack([F, np.zeros((m, F.shape[1]))])
    Cb = np.hstack([Dy @ C, Cm])
    return _tf(control.ss(Ab, Bb, Cb, np.zeros((Cb.shape[0], F.shape[1]))), x)


def _invariance(bj) -> float:
    """``|(A - L C) F - F Delta| / |F|`` recomputed from the design model and the gain."""
    A, C = np.asarray(bj.design_model.A), np.asarray(bj.design_model.C)
    F = bj.fault_directions
    G = A - bj.gain @ C
    return float(np.linalg.norm(G @ F - F @ np.diag(bj.detection_eigenvalues)) / np.linalg.norm(F))


def _bj_plants():
    b20 = preset("m1", n_modes=20).statespace()
    strain = modal_reduction(preset("m1", n_modes=30, sensing="strain"), 18, "residualize")
    return {"m1-20-ct": b20, "m1-20-dt": discretize(b20, DT), "strain36-ct": strain,
            "strain36-dt": discretize(strain, DT)}


@pytest.fixture(scope="module")
def bj_plants():
    return _bj_plants()


@pytest.mark.parametrize("case", ["m1-20-ct", "m1-20-dt", "strain36-ct", "strain36-dt"])
def test_beard_jones_under_perturbation(case, bj_plants):
    sys = bj_plants[case]
    ref = design_beard_jones(sys, [0, 1])
    pts = _points(sys)
    T_ref = np.stack([_fault_to_monitor(ref, x) for x in pts])
    if case.startswith("strain"):
        assert ref.info["augmented_faults"] == ["u1", "u2"]  # feed-through: eq. 3-14..3-16
    for other, label in ((_orthogonal(sys, 1)[0], "orthogonal"), (_perturbed(sys, 2), "1e-12")):
        bj = design_beard_jones(other, [0, 1])
        assert _invariance(bj) < 1e-9, (label, _invariance(bj))
        rinfo = bj.info["riccati"]
        assert rinfo["residual"] < 1e-8 and rinfo["closed_loop_margin"] > 0, label
        mov = bj.movable_eigenvalues
        assert np.all(np.abs(mov) < 1 if sys.isdtime() else mov.real < 0), label
        # the same decisions: fixed eigenvalues (invariant zeros), their classification,
        # the detection eigenvalues, and the isolating fault -> monitor map
        assert bj.fixed_classification == ref.fixed_classification, label
        assert bj.info["n_movable"] == ref.info["n_movable"], label
        np.testing.assert_allclose(np.sort_complex(bj.fixed_eigenvalues),
                                   np.sort_complex(ref.fixed_eigenvalues), rtol=1e-6, atol=1e-6)
        np.testing.assert_array_equal(bj.detection_eigenvalues, ref.detection_eigenvalues)
        T = np.stack([_fault_to_monitor(bj, x) for x in pts])
        assert _rel(T, T_ref) < 1e-8, (label, _rel(T, T_ref))  # measured <= 1.5e-11
        offdiag = np.abs(T[:, 0, 1]).max() + np.abs(T[:, 1, 0]).max()
        assert offdiag < 1e-6 * np.abs(T_ref).max(), (label, offdiag)


# ---------------------------------------------------------------- SOF
@pytest.mark.parametrize("discrete", [False, True])
def test_sof_gain_invariant_under_state_transform(discrete):
    sys = preset("m1", n_modes=3).statespace()
    sys = discretize(sys, 1e-3) if discrete else sys
    plant = sys[:, ["u1", "u2", "u3"]]
    Q = state_weight(plant, 1.0)
    ref = output_feedback(plant, Q, 1.0)
    assert ref.converged
    other, t, U = _orthogonal(plant, 3)
    # same cost in the new coordinates: Q' = (T U)^T Q (T U), X0' = (T U)^-1 (T U)^-T
    TU = t[:, None] * U
    Qo = TU.T @ Q @ TU
    Ti = np.linalg.inv(TU)
    res_o = output_feedback(other, Qo, 1.0, X0=Ti @ Ti.T)
    pert = output_feedback(_perturbed(plant, 4), Q, 1.0)
    # measured 3e-14 / 4e-11; the tolerance allows for the optimiser's stopping rule (relative
    # gradient 1e-7)
    for res, label, tol in ((res_o, "orthogonal", 1e-5), (pert, "1e-12", 1e-6)):
        assert res.converged, label
        assert _rel(res.gain, ref.gain) < tol, (label, _rel(res.gain, ref.gain))
        assert abs(res.cost - ref.cost) <= tol * abs(ref.cost), label
    # closed-loop stability of the transformed design on its own plant
    Acl = np.asarray(other.A) - np.asarray(other.B) @ res_o.gain @ np.asarray(other.C)
    ev = np.linalg.eigvals(Acl)
    assert np.all(np.abs(ev) < 1) if discrete else np.all(ev.real < 0)


# ---------------------------------------------------------------- H2
@pytest.mark.parametrize("discrete", [False, True])
def test_h2_controller_invariant(discrete):
    sys = preset("m1", n_modes=3).statespace()
    sys = discretize(sys, 1e-3) if discrete else sys
    P, nm, nc = generalized_plant(sys, noise=1e-2)
    K, rec = h2_design(P, nm, nc, method="riccati" if not discrete else "auto")
    pts = _points(sys)
    K_ref = np.stack([_tf(K, x) for x in pts])
    for other, label in ((_orthogonal(P, 5)[0], "orthogonal"), (_perturbed(P, 6), "1e-12")):
        Ko, r = h2_design(other, nm, nc, method="riccati" if not discrete else "auto")
        assert r["riccati_residual"]["X"] < 1e-9 and r["riccati_residual"]["Y"] < 1e-9, label
        assert r["stability"]["stable"], label
        assert abs(r["norm"] - rec["norm"]) <= 1e-7 * rec["norm"], label
        assert abs(r["optimal_norm"] - r["norm"]) <= 1e-6 * r["norm"], label
        Kx = np.stack([_tf(Ko, x) for x in pts])
        assert _rel(Kx, K_ref) < 1e-8, (label, _rel(Kx, K_ref))  # measured <= 4.5e-11
        cl = closed_loop_lft(other, Ko, nm, nc)
        assert abs(h2_norm(cl) - rec["norm"]) <= 1e-7 * rec["norm"], label


# ---------------------------------------------------------------- parity
@pytest.mark.parametrize("discrete", [False, True])
def test_parity_generator_invariant(discrete):
    sys = preset("m1", n_modes=3).statespace()
    sys = discretize(sys, 1e-3) if discrete else sys
    ref = design_parity(sys, [0, 1])
    pts = _points(sys)
    W_ref = np.stack([_tf(ref.generator, x) for x in pts])
    iu = [list(sys.input_labels).index(f"u{i + 1}") for i in range(3)]
    for other, label in ((_orthogonal(sys, 7)[0], "orthogonal"), (_perturbed(sys, 8), "1e-12")):
        g = design_parity(other, [0, 1])
        assert g.decoupled == ref.decoupled and g.fault_names == ref.fault_names, label
        assert np.asarray(g.marginal_poles).size == np.asarray(ref.marginal_poles).size, label
        W = np.stack([_tf(g.generator, x) for x in pts])
        assert _rel(W, W_ref) < 1e-8, (label, _rel(W, W_ref))  # measured <= 6.8e-11
        # defining property on the perturbed plant: W S = [Z, 0] (monitored u1, u2 -> Z;
        # the decoupled u3 -> 0)
        Su = other[:, [other.input_labels[i] for i in iu]]
        for x, Wx in zip(pts, W):
            WS = Wx @ _tf(Su, x)
            Zx = _tf(g.target, x)
            assert np.linalg.norm(WS[:, :2] - Zx) <= 1e-6 * np.linalg.norm(Zx), label
            assert np.linalg.norm(WS[:, 2]) <= 1e-6 * np.linalg.norm(Zx), label


# ---------------------------------------------------------------- identification
def _known_arx(seed=3, ny=2, nu=3, n=3):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, ny, ny)) * 0.5
    B = rng.standard_normal((n + 1, ny, nu))
    while True:
        m = ArxModel(A, B, 1e-3)
        if np.abs(np.linalg.eigvals(np.asarray(m.statespace().A))).max() < 0.9:
            return m
        A = A * np.array([0.8 ** (i + 1) for i in range(n)])[:, None, None]


@pytest.mark.parametrize("solver", ["refined", "qr"])
def test_arx_fit_under_data_perturbation(solver):
    m = _known_arx()
    ss = m.statespace()
    rng = np.random.default_rng(1)
    exps = []
    for _ in range(2):
        u = rng.standard_normal((1500, m.nu))
        exps.append((u, simulate(ss, u)))
    ref = fit_arx(exps, 3, solver=solver).model
    prng = np.random.default_rng(9)
    pert = [(u * (1 + EPS * prng.standard_normal(u.shape)),
             y * (1 + EPS * prng.standard_normal(y.shape))) for u, y in exps]
    fit = fit_arx(pert, 3, solver=solver).model
    # exact recovery still holds, and the two fits agree to 1e-8 (measured 3e-9: the
    # least-squares condition number times the 1e-12 data perturbation)
    assert np.abs(fit.A - m.A).max() < 1e-8 and np.abs(fit.B - m.B).max() < 1e-8
    assert np.abs(fit.A - ref.A).max() < 1e-8 and np.abs(fit.B - ref.B).max() < 1e-8
    pts = np.exp(1j * 2 * np.pi * np.array([10.0, 50.0, 200.0]) * 1e-3)
    G_ref = np.stack([_tf(ref.statespace(), x) for x in pts])
    G = np.stack([_tf(fit.statespace(), x) for x in pts])
    assert _rel(G, G_ref) < 1e-8


# ---------------------------------------------------------------- sabotage: the checks can fail
def test_checks_fail_when_sabotaged(bj_plants):
    """The invariance / transfer checks above detect a wrong gain, and the rank guard refuses a
    singular value sitting next to its tolerance instead of deciding on rounding."""
    sys = bj_plants["m1-20-ct"]
    bj = design_beard_jones(sys, [0, 1])
    good = _invariance(bj)
    bj.gain[:, 0] *= 1 + 1e-6  # a 1e-6 relative gain error
    assert _invariance(bj) > 1e3 * max(good, 1e-15)
    # the rank guard: clear gaps decide, a value within x100 of the tolerance refuses
    assert gap_rank([1.0, 0.3, 1e-17], 1e-9, "M") == 2
    assert gap_rank([1.0, 2e-7], 1e-9, "M") == 2
    with pytest.raises(DesignError, match=r"rank of M is not clear.*1, 3e-09"):
        gap_rank([1.0, 3e-9], 1e-9, "M")


def test_detection_order_guard_refuses_ambiguous_cb():
    """|C b| / (|C| |b|) = 1e-12 (at the detection-order tolerance): refused, not rounded."""
    from ftavc.fdi import analyze_detectability

    A = np.array([[0.0, 1.0], [-4.0, -0.4]])
    C = np.array([[1e-12, 1.0], [1.0, 0.0]])
    B = np.array([[0.0, 1.0], [1.0, 0.0]])
    sys = control.ss(A, B, C, np.zeros((2, 2)), inputs=["u1", "u2"], outputs=["y1", "y2"])
    rep = analyze_detectability(sys, [0, 1])  # clear case: C b = O(1)
    assert rep.detection_orders == [1, 1]
    # b1 = e2 (the velocity), C sees it only through 1.4e-12: inside the guard band
    Bb = np.array([[0.0, 0.0], [1.0, 1.0]])
    Cb = np.array([[1.0, 1.4e-12], [0.0, 0.0]])
    amb = control.ss(A, Bb, Cb, np.zeros((2, 2)), inputs=["u1", "u2"], outputs=["y1", "y2"])
    with pytest.raises(DesignError, match="detection order.*not clear"):
        analyze_detectability(amb, [0])


def test_ambiguous_rank_cf_is_reported_and_refused():
    """sv(C F) = [1, 1.5e-9] against rank_tol 1e-9: the analysis reports the conservative rank
    with the singular values, the design refuses (never a rank decided by rounding)."""
    from ftavc.exceptions import DetectabilityError
    from ftavc.fdi import analyze_detectability

    A = np.array([[-1.0, 0.0, 0.0], [0.0, -2.0, 0.0], [0.0, 1.0, -3.0]])
    C = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    F = np.array([[1.0, 1.0], [0.0, 1.0], [0.0, 3e-9]])  # sv(C F) / sv_max = [1, 1.5e-9]
    sys = control.ss(A, np.zeros((3, 1)), C, np.zeros((2, 1)), inputs=["d"],
                     outputs=["y1", "y2"])
    rep = analyze_detectability(sys, F)
    assert rep.rank_CF == 1 and not rep.output_separable
    assert any("rank(C F) is not clear" in m for m in rep.messages)
    with pytest.raises(DetectabilityError, match="not output separable"):
        design_beard_jones(sys, F)
    F[2, 1] = 0.3  # a clear gap
    assert analyze_detectability(sys, F).rank_CF == 2


# ---------------------------------------------------------------- detection order > 1, banks
@pytest.fixture(scope="module")
def order_plants():
    from ftavc.models import add_antialiasing
    return {"strain20": preset("m1", n_modes=20, sensing="strain").statespace(),
            "aa20": add_antialiasing(preset("m1", n_modes=20).statespace(), 600.0, 4)}


def _monitor_on(plant, bj, pts):
    """Fault -> monitor map of ``bj.monitor`` in series with ``plant`` (faults u1, u2),
    the series balanced (exact powers of two) before each solve. The monitor's map from
    (u, y) is coordinate free, so monitors designed in different coordinates are compared
    on the same plant; in the raw coordinates the unbalanced series alone loses ~4e-6."""
    mon = bj.monitor
    iu = [list(plant.input_labels).index(lab) for lab in ("u1", "u2")]
    A, C = np.asarray(plant.A, float), np.asarray(plant.C, float)
    F = np.asarray(plant.B, float)[:, iu]
    ycols = [mon.input_labels.index(lab) for lab in plant.output_labels]
    G, Ly = np.asarray(mon.A, float), np.asarray(mon.B, float)[:, ycols]
    Cm, Dy = np.asarray(mon.C, float), np.asarray(mon.D, float)[:, ycols]
    n, m = A.shape[0], G.shape[0]
    Ab = np.block([[A, np.zeros((n, m))], [Ly @ C, G]])
    Bb = np.vstack([F, np.zeros((m, 2))])
    Cb = np.hstack([Dy @ C, Cm])
    t = balance(Ab, Bb, Cb)
    Ab, Bb, Cb = Ab * t[None, :] / t[:, None], Bb / t[:, None], Cb * t[None, :]
    return np.stack([Cb @ np.linalg.solve(x * np.eye(n + m) - Ab, Bb) for x in pts])


def _chain_reference(bj, pts):
    """Independent reference: fault i -> monitor i is prod_j lambda_j / (lambda_j - s) over
    its detection eigenvalues (companion block, unit steady gain), zero off the diagonal."""
    orders = bj.info["detection_order"]["detection_orders"]
    out = np.zeros((len(pts), len(orders), len(orders)), complex)
    pos = 0
    for i, o in enumerate(orders):
        d = bj.detection_eigenvalues[pos: pos + o]
        out[:, i, i] = [np.prod(d / (d - x)) for x in pts]
        pos += o
    return out


@pytest.mark.parametrize("case,kind,tol", [
    # measured (fault -> monitor against the unperturbed design, both on the reference
    # plant; seeds 1, 3, 5 / 2, 4): strain20 1.9e-11 / 2.8e-12; aa20 1e-12: 4e-11 .. 2.5e-10
    # (6e-6 before, most of it the unbalanced raw series); aa20 orthogonal: 1.0e-6 .. 1.3e-6
    # (refused before)
    ("strain20", "orthogonal", 1e-9), ("strain20", "1e-12", 1e-9),
    ("aa20", "1e-12", 1e-9),
    # the orthogonal mix rounds the 52-state model densely (eps |A|); the order-5 chain is
    # only weakly visible in C, so that rounding alone moves the fault transfer of the exact
    # design by 3e-4 .. 2e-3 on the mixed plant (the "floor" below)
    ("aa20", "orthogonal", 1e-5),
])
def test_detection_order_design_under_perturbation(case, kind, tol, order_plants):
    """Order > 1 designs (strain sensing: order 2; anti-aliased sensors: order 5): same
    detection orders, fault -> monitor map and decoupling on the perturbed plant."""
    sys = order_plants[case]
    ref = design_beard_jones(sys, [0, 1], higher_order=True)
    orders = ref.info["detection_order"]["detection_orders"]
    assert orders == ([2, 2] if case == "strain20" else [5, 5])
    pts = _points(sys)
    T_ref = _monitor_on(sys, ref, pts)
    assert _rel(T_ref, _chain_reference(ref, pts)) < 1e-9  # measured 2e-10 (aa20)
    other = _orthogonal(sys, 1)[0] if kind == "orthogonal" else _perturbed(sys, 2)
    bj = design_beard_jones(other, [0, 1], higher_order=True)
    assert bj.info["detection_order"]["detection_orders"] == orders
    assert bj.info["detection_order"]["invariance_full"] < 1e-12
    np.testing.assert_allclose(bj.detection_eigenvalues, ref.detection_eigenvalues, rtol=1e-9)
    T = _monitor_on(sys, bj, pts)
    assert _rel(T, T_ref) < tol, _rel(T, T_ref)
    assert _rel(T, _chain_reference(bj, pts)) < tol
    offdiag = np.abs(T[:, 0, 1]).max() + np.abs(T[:, 1, 0]).max()
    assert offdiag < tol * np.abs(T_ref).max(), offdiag
    # on its own plant the design is as good as the exact design is there
    own = _rel(_monitor_on(other, bj, pts), T_ref)
    floor = _rel(_monitor_on(other, ref, pts), T_ref)
    assert own < 2 * floor + tol, (own, floor)


@pytest.mark.parametrize("kind", ["orthogonal", "1e-12"])
def test_filter_bank_under_perturbation(kind):
    """The bank of the unknown-disturbance layout (one filter per fault, blind to the other
    and to the disturbance): same decoupled fault -> output gains on the perturbed plant."""
    from ftavc.fdi import design_filter_bank
    from ftavc.models import frequency_response, input_indices

    sys = preset("m1", n_modes=20).statespace()
    freqs = np.geomspace(1.0, 1000.0, 12)

    def gains(plant, bank):
        A0, B0, C0 = (np.asarray(m, float) for m in (plant.A, plant.B, plant.C))
        mon = bank.monitor
        yc = [list(mon.input_labels).index(lab) for lab in plant.output_labels]
        By, Dy = np.asarray(mon.B, float)[:, yc], np.asarray(mon.D, float)[:, yc]
        n0, nm = A0.shape[0], mon.nstates
        A = np.block([[A0, np.zeros((n0, nm))], [By @ C0, np.asarray(mon.A, float)]])
        iu = input_indices(plant, "u")
        B = np.vstack([B0[:, iu[:2]], np.zeros((nm, 2))])
        C = np.hstack([Dy @ C0, np.asarray(mon.C, float)])
        return np.abs(frequency_response(control.ss(A, B, C, 0), freqs))

    ref = design_filter_bank(sys, [0, 1], disturbance="fault")
    R = gains(sys, ref)
    other = _orthogonal(sys, 1)[0] if kind == "orthogonal" else _perturbed(sys, 2)
    bank = design_filter_bank(other, [0, 1], disturbance="fault")
    assert bank.scheme == ref.scheme == "dedicated"
    Rk = gains(other, bank)
    assert _rel(Rk, R) < 1e-7, _rel(Rk, R)  # measured 3e-9 / 9e-9
    assert Rk[:, 0, 1].max() < 1e-8 * R.max() and Rk[:, 1, 0].max() < 1e-8 * R.max()
