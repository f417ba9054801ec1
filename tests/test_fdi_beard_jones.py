"""Beard-Jones detection filters (issue 4): every design is checked by its defining property.

Independent checks: the invariance ``(A - L'C) F = F Delta`` is recomputed here from the
plant matrices (and, for feed-through models, from an appended model built here); the
directionality is checked by simulating plant + monitor with python-control.
"""

from __future__ import annotations

import json

import control
import numpy as np
import pytest
import slycot

from ftavc.exceptions import DetectabilityError, ModelError
from ftavc.fdi import (
    BeardJonesFilter,
    DetectabilityReport,
    analyze_detectability,
    design_beard_jones,
)
from ftavc.models import (
    add_antialiasing,
    add_noise_inputs,
    discretize,
    input_indices,
    modal_reduction,
    preset,
    residualize,
)
from ftavc.modes import FaultMode

FS = 5000.0  # sample rate of the sampled-data studies
DT = 1.0 / FS


def _spa(sys: control.StateSpace, order: int) -> control.StateSpace:
    """Balanced residualisation (singular perturbation approximation).

    Square-root balancing by SLICOT AB09AD (all states kept) and static residualisation
    of the weakest states; equivalent to ``balanced_reduction(.., "residualize")``.
    """
    n, m, p = sys.nstates, sys.ninputs, sys.noutputs
    A, B, C = (np.array(x, float, order="F") for x in (sys.A, sys.B, sys.C))
    nr, Ar, Br, Cr, _ = slycot.ab09ad("C", "B", "S", n, m, p, A, B, C, nr=n)
    bal = control.ss(
        Ar[:nr, :nr], Br[:nr], Cr[:, :nr], sys.D, inputs=list(sys.input_labels),
        outputs=list(sys.output_labels),
    )
    return residualize(bal, list(range(order)))


@pytest.fixture(scope="module")
def plants() -> dict[str, control.StateSpace]:
    b3 = preset("m1", n_modes=3).statespace()
    b20 = preset("m1", n_modes=20).statespace()
    spa = _spa(preset("m1", n_modes=30).statespace(), 36)
    strain = modal_reduction(preset("m1", n_modes=30, sensing="strain"), 18, "residualize")
    return {
        "m1-3-ct": b3,
        "m1-3-dt": discretize(b3, DT),
        "m1-20-ct": b20,
        "m1-20-dt": discretize(b20, DT),
        "spa36-ct": spa,
        "spa36-dt": discretize(spa, DT),
        "strain36-ct": strain,
        "strain36-dt": discretize(strain, DT),
    }


ALPHA_CT = -2 * np.pi * 2.0  # strain-rate sensing: alpha = 0 is unobservable (see test)


def _alpha(name: str) -> float | None:
    if name.startswith("spa36"):
        return float(np.exp(ALPHA_CT * DT)) if name.endswith("dt") else ALPHA_CT
    return None


@pytest.fixture(scope="module")
def designs(plants) -> dict[str, BeardJonesFilter]:
    return {k: design_beard_jones(s, [0, 1], alpha=_alpha(k)) for k, s in plants.items()}


def _appended(sys: control.StateSpace, act: list[int], alpha: float | None):
    """Independent eq. 3-16 model: (A_aug, C_aug, F_aug) for feed-through faults."""
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    iu = input_indices(sys, "u")
    cols = [iu[i] for i in act]
    if not np.any(D[:, cols]):
        return A, C, B[:, cols]
    n, k = A.shape[0], len(cols)
    a = (1.0 if sys.isdtime() else 0.0) if alpha is None else alpha
    Aa = np.block([[A, B[:, cols]], [np.zeros((k, n)), a * np.eye(k)]])
    Ca = np.hstack([C, D[:, cols]])
    Fa = np.vstack([np.zeros((n, k)), np.eye(k)])
    return Aa, Ca, Fa


CASES = [
    "m1-3-ct", "m1-3-dt", "m1-20-ct", "m1-20-dt", "spa36-ct", "spa36-dt", "strain36-ct",
    "strain36-dt",
]


@pytest.mark.parametrize("case", CASES)
def test_invariance_and_stability(case, plants, designs):
    sys, bj = plants[case], designs[case]
    discrete = sys.isdtime()
    A, C, F = _appended(sys, [0, 1], _alpha(case))
    assert bj.fault_directions.shape == F.shape
    np.testing.assert_allclose(bj.fault_directions, F, rtol=0, atol=1e-12 * np.abs(F).max())
    G = A - bj.gain @ C
    res = np.linalg.norm(G @ F - F @ np.diag(bj.detection_eigenvalues)) / np.linalg.norm(F)
    assert res <= 1e-9, res
    assert bj.info["invariance_residual"] <= 1e-9
    # all movable eigenvalues strictly stable; the only non-stable ones are the fixed ones
    eig = np.linalg.eigvals(G)
    margin = np.abs(eig) - 1 if discrete else eig.real
    n_boundary = int(np.sum(margin > -1e-6))
    n_marginal = bj.fixed_classification.count("marginal")
    assert n_boundary == n_marginal
    assert all(c != "unstable" for c in bj.fixed_classification)
    mov = bj.movable_eigenvalues
    assert mov.size == sys.nstates + (F.shape[0] - sys.nstates) - 2 - bj.fixed_eigenvalues.size
    assert np.all((np.abs(mov) < 1) if discrete else (mov.real < 0))
    # the filter system is the observer of eq. 3-7 / 4-3
    np.testing.assert_allclose(bj.filter.A, G, rtol=1e-12, atol=1e-12 * np.abs(G).max())
    assert bj.filter.dt == sys.dt


@pytest.mark.parametrize("case", ["m1-3-ct", "m1-3-dt", "m1-20-ct", "m1-20-dt", "spa36-ct"])
def test_strain_rate_zeros_are_fixed_and_marginal(case, designs):
    bj = designs[case]
    discrete = case.endswith("dt")
    origin = 1.0 if discrete else 0.0
    assert bj.fixed_eigenvalues.size == 2
    assert np.all(np.abs(bj.fixed_eigenvalues - origin) < 1e-6)
    assert bj.fixed_classification == ["marginal", "marginal"]
    rep = bj.analysis
    assert isinstance(rep, DetectabilityReport)
    assert rep.n_origin_zeros == 2
    assert "stable" not in rep.fixed_classification
    assert not rep.stable_filter_possible and rep.mutually_detectable
    text = str(rep)
    assert "MARGINAL" in text and ("z = 1" in text if discrete else "s = 0" in text)


def test_strain_sensing_has_no_fixed_eigenvalues(designs):
    for case in ("strain36-ct", "strain36-dt"):
        bj = designs[case]
        assert bj.fixed_eigenvalues.size == 0
        assert bj.analysis.stable_filter_possible


def _simulate_fault(sys, bj, act: int, t_end: float) -> np.ndarray:
    """Plant with a unit step on actuator ``act`` (commands 0), monitor fed by y only."""
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    col = input_indices(sys, "u")[act]
    mon = bj.monitor
    labels = list(mon.input_labels)
    iy = [labels.index(lab) for lab in sys.output_labels]
    Am, Bm, Cm, Dm = (np.asarray(m, float) for m in (mon.A, mon.B, mon.C, mon.D))
    By, Dy = Bm[:, iy], Dm[:, iy]
    n, nf = A.shape[0], Am.shape[0]
    Ac = np.block([[A, np.zeros((n, nf))], [By @ C, Am]])
    Bc = np.vstack([B[:, [col]], By @ D[:, [col]]])
    Cc = np.hstack([Dy @ C, Cm])
    Dc = Dy @ D[:, [col]]
    comb = control.ss(Ac, Bc, Cc, Dc, sys.dt)
    if sys.isdtime():
        t = np.arange(int(round(t_end / sys.dt)) + 1) * sys.dt
    else:
        t = np.linspace(0.0, t_end, 2001)
    out = control.forced_response(comb, T=t, U=np.ones((1, t.size)))
    return np.atleast_2d(out.outputs)


@pytest.mark.parametrize("case", CASES)
def test_directionality_step_faults(case, plants, designs):
    sys, bj = plants[case], designs[case]
    assert bj.monitor.output_labels == ["f1", "f2"]
    assert bj.fault_names == ["u1", "u2"]
    for i in range(2):
        y = _simulate_fault(sys, bj, i, 0.25)
        final = y[:, -1]
        # fault units: a unit step reads 1 in its own component
        assert abs(final[i] - 1.0) < 0.02, (case, i, final)
        other = final[1 - i]
        assert abs(other) < 0.01 * abs(final[i]), (case, i, final)
        # and the other component stays small during the whole transient
        assert np.max(np.abs(y[1 - i])) < 0.01 * np.max(np.abs(y[i])), (case, i)


def test_feedthrough_step_is_spike_in_residual_and_level_in_mu_hat(plants, designs):
    sys, bj = plants["strain36-ct"], designs["strain36-ct"]
    assert bj.info["augmented_faults"] == ["u1", "u2"]
    assert np.any(np.asarray(sys.D)[:, input_indices(sys, "u")[:2]])
    # residual of the filter for a step on u1: transient only (alpha = 0: legal trajectory)
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    col = input_indices(sys, "u")[0]
    f = bj.filter
    labels = list(f.input_labels)
    iy = [labels.index(lab) for lab in sys.output_labels]
    Af, Bf, Cf, Df = (np.asarray(m, float) for m in (f.A, f.B, f.C, f.D))
    n, nf = A.shape[0], Af.shape[0]
    comb = control.ss(
        np.block([[A, np.zeros((n, nf))], [Bf[:, iy] @ C, Af]]),
        np.vstack([B[:, [col]], Bf[:, iy] @ D[:, [col]]]),
        np.hstack([Df[:, iy] @ C, Cf]), Df[:, iy] @ D[:, [col]],
    )
    t = np.linspace(0, 0.25, 2001)
    r = control.forced_response(comb, T=t, U=np.ones((1, t.size))).outputs
    peak = np.max(np.abs(r))
    assert np.max(np.abs(r[:, -1])) < 0.01 * peak
    mu = _simulate_fault(sys, bj, 0, 0.25)
    assert abs(mu[0, -1] - 1.0) < 0.01


def test_discrete_directions_are_gamma_not_bT(plants):
    sysd = plants["m1-20-dt"]
    sysc = plants["m1-20-ct"]
    bj = design_beard_jones(sysd, [0, 1])
    iu = input_indices(sysd, "u")
    np.testing.assert_allclose(bj.fault_directions, np.asarray(sysd.B)[:, iu[:2]])
    # using b_i * T instead (the pitfall) destroys the directionality of the true fault
    bT = np.asarray(sysc.B)[:, iu[:2]] * DT
    wrong = design_beard_jones(sysd, bT)
    y = _simulate_fault(sysd, wrong, 0, 0.25)
    scale = np.max(np.abs(y[0]))
    assert np.max(np.abs(y[1])) > 0.05 * scale


def test_antialiased_models(plants):
    sys = add_antialiasing(preset("m1", n_modes=20).statespace(), 600.0, 4)
    # continuous: C b = 0 exactly (strictly proper output filters)
    with pytest.raises(DetectabilityError, match=r"rank\(C F\) = 0 < 2.*detection order 5"):
        design_beard_jones(sys, [0, 1])
    rep = analyze_detectability(sys, [0, 1])
    assert rep.detection_orders == [5, 5] and rep.rank_CF == 2
    assert any("detection order 5" in m for m in rep.messages)
    # experimental higher-order detection space span{f, A f, .., A^4 f}: the invariance
    # holds, and whatever the eigenvalue sensitivity does is reported, never hidden
    bj = design_beard_jones(sys, [0, 1], higher_order=True)
    assert bj.detection_eigenvalues.size == 10
    assert bj.info["invariance_residual"] < 1e-9
    n_bad = int(np.sum(np.linalg.eigvals(bj.filter.A).real > -bj.analysis.marginal_tol))
    assert n_bad <= bj.fixed_classification.count("marginal") + bj.fixed_classification.count(
        "unstable") or "warning_eigenvalues" in bj.info
    assert "stable" not in bj.fixed_classification
    # discrete at 5 kHz: C Gamma != 0 but tiny against the gain it calls for; the design
    # refuses with the reason instead of returning a filter built on rank-decision noise
    from ftavc.exceptions import DesignError

    sysd = discretize(sys, DT)
    assert analyze_detectability(sysd, [0, 1]).detection_orders == [1, 1]
    with pytest.raises(DesignError, match="close to rank deficient"):
        design_beard_jones(sysd, [0, 1])
    # at 1 kHz the same filtered model gives an ordinary first-order design
    sys1k = discretize(sys, 1e-3)
    bjd = design_beard_jones(sys1k, [0, 1])
    assert bjd.info["invariance_residual"] < 1e-9
    assert bjd.fixed_classification == ["marginal", "marginal"]
    y = _simulate_fault(sys1k, bjd, 0, 0.3)
    assert abs(y[0, -1] - 1.0) < 0.02 and abs(y[1, -1]) < 0.01


def test_explicit_vectors_are_first_class(plants):
    sys = plants["m1-20-ct"]
    iu = input_indices(sys, "u")
    F = np.asarray(sys.B)[:, iu[:2]]
    a = design_beard_jones(sys, [0, 1])
    b = design_beard_jones(sys, F)
    assert b.fault_names == ["v1", "v2"]
    np.testing.assert_allclose(b.gain, a.gain, rtol=1e-9, atol=1e-9 * np.abs(a.gain).max())
    c = design_beard_jones(sys, [{"direction": F[:, 0], "name": "dA1"}, F[:, 1]])
    assert c.fault_names == ["dA1", "v2"]
    # a direction that is not an input column (e.g. a column of Delta A)
    rng = np.random.default_rng(0)
    v = np.zeros(sys.nstates)  # a force-like direction [0; w], as Delta K q enters
    v[sys.nstates // 2:] = rng.standard_normal(sys.nstates // 2) * np.abs(F[:, 0]).max()
    d = design_beard_jones(sys, [v, F[:, 1]], eigenvalues=[-30.0, -40.0])
    A, C = np.asarray(sys.A), np.asarray(sys.C)
    Fv = np.column_stack([v, F[:, 1]])
    G = A - d.gain @ C
    res = np.linalg.norm(G @ Fv - Fv @ np.diag([-30.0, -40.0])) / np.linalg.norm(Fv)
    assert res < 1e-9


def test_sensor_fault(plants):
    sys = plants["m1-3-ct"]
    bj = design_beard_jones(sys, ["u1", "y3"])
    assert bj.fault_names == ["u1", "y3"]
    assert bj.info["augmented_faults"] == ["y3"]
    # a unit bias on sensor 3, simulated at the filter's sensor input only
    mon = bj.monitor
    iy3 = list(mon.input_labels).index("y3")
    sub = control.ss(mon.A, np.asarray(mon.B)[:, [iy3]], mon.C, np.asarray(mon.D)[:, [iy3]])
    t = np.linspace(0, 0.3, 3001)
    y = control.forced_response(sub, T=t, U=np.ones((1, t.size))).outputs
    assert abs(y[1, -1] - 1.0) < 0.01 and abs(y[0, -1]) < 0.01


def test_monitor_layout_and_summary(plants, designs):
    bj = designs["m1-20-dt"]
    assert list(bj.monitor.input_labels) == ["d", "u1", "u2", "u3", "y1", "y2", "y3"]
    assert bj.monitor.dt == DT and bj.filter.output_labels == ["r1", "r2", "r3"]
    assert bj.projection.shape == (2, 3)
    s = json.dumps(bj.summary())
    assert "fixed_eigenvalues" in s
    json.dumps(bj.analysis.summary())
    assert "BeardJonesFilter" in repr(bj)
    # unknown disturbance as a direction: with the disturbance patch this adds RHP zeros
    with pytest.raises(DetectabilityError, match="unstable"):
        design_beard_jones(plants["m1-20-ct"], [0, 1], disturbance="fault")
    bj3 = design_beard_jones(plants["m1-3-ct"], [0, 1], disturbance="fault")
    assert bj3.fault_names == ["u1", "u2"] and bj3.all_fault_names == ["u1", "u2", "d"]
    assert "d" not in bj3.monitor.input_labels


def test_weights_are_exposed(plants):
    sys = plants["m1-20-ct"]
    a = design_beard_jones(sys, [0, 1])
    b = design_beard_jones(sys, [0, 1], r=1e-3)
    assert b.info["invariance_residual"] < 1e-9
    assert b.info["max_movable"] < a.info["max_movable"]  # cheaper "control": faster
    # weights given explicitly (model coordinates / sensor space) = the scalar defaults
    c = design_beard_jones(sys, [0, 1], Q=2.0 * a.Q, R=a.R)
    q2 = design_beard_jones(sys, [0, 1], q=2.0)
    np.testing.assert_allclose(c.Q, 2.0 * a.Q)
    np.testing.assert_allclose(c.gain, q2.gain, rtol=1e-8, atol=1e-8 * np.abs(q2.gain).max())
    assert c.info["invariance_residual"] < 1e-9
    assert not np.allclose(c.gain, a.gain)


def test_errors(plants):
    sys = plants["m1-3-ct"]
    sysd = plants["m1-3-dt"]
    with pytest.raises(ModelError, match="must have 2 entries"):
        design_beard_jones(sys, [0, 1], eigenvalues=[-10.0])
    with pytest.raises(ModelError, match="stable"):
        design_beard_jones(sys, [0, 1], eigenvalues=[-10.0, 5.0])
    with pytest.raises(ModelError, match="unit circle"):
        design_beard_jones(sysd, [0, 1], eigenvalues=[0.9, 1.01])
    with pytest.raises(ModelError, match="distinct"):
        design_beard_jones(sys, [0, 1], eigenvalues=[-10.0, -10.0])
    with pytest.raises(ModelError, match="real"):
        design_beard_jones(sys, [0, 1], eigenvalues=[-10.0 + 1j, -10.0 - 1j])
    with pytest.raises(ModelError, match="out of range"):
        design_beard_jones(sys, [0, 3])
    with pytest.raises(ModelError, match="out of range"):
        design_beard_jones(sys, [-1])
    A = np.array(sys.A)
    A[0, 1] = np.nan
    with pytest.raises(ModelError, match="non-finite"):
        design_beard_jones(control.ss(A, sys.B, sys.C, sys.D), [0, 1])
    with pytest.raises(DetectabilityError, match="3 outputs"):
        design_beard_jones(sys, ["u1", "u2", "u3", "y1"])
    b1 = np.asarray(sys.B)[:, input_indices(sys, "u")[0]]
    with pytest.raises(DetectabilityError, match=r"rank\(C F\) = 1 < 2"):
        design_beard_jones(sys, [b1, 2 * b1])
    with pytest.raises(DetectabilityError, match=r"detection order 2"):
        # a position-only direction: strain-rate C sees it only through A
        v = np.zeros(sys.nstates)
        v[0] = 1.0
        design_beard_jones(sys, [v, b1])


def test_appended_system_not_observable(plants):
    # strain-rate sensing + feed-through: alpha = 0 makes mu invisible (G_u(0) = 0)
    rep = analyze_detectability(plants["spa36-ct"], [0, 1])
    assert rep.augmented == [True, True]
    assert any("not observable" in m for m in rep.messages)
    with pytest.raises(DetectabilityError, match="appended system.*not observable"):
        design_beard_jones(plants["spa36-ct"], [0, 1])
    with pytest.raises(DetectabilityError, match="appended system.*not observable"):
        design_beard_jones(plants["spa36-dt"], [0, 1], alpha=1.0)


def test_analysis_report_numbers(plants):
    rep = analyze_detectability(plants["m1-20-ct"], [0, 1])
    assert rep.detection_orders == [1, 1] and rep.rank_CF == 2
    C = np.asarray(plants["m1-20-ct"].C)
    B = np.asarray(plants["m1-20-ct"].B)[:, input_indices(plants["m1-20-ct"], "u")[:2]]
    np.testing.assert_allclose(
        rep.singular_values_CF, np.linalg.svd(C @ B, compute_uv=False), rtol=1e-10
    )
    assert rep.invariant_zeros.size == 2 and np.all(np.abs(rep.invariant_zeros) < 1e-6)
    assert rep.unobservable_modes.size == 0


def test_noise_inputs_are_not_filter_inputs_and_faultmode_accepted(plants):
    noisy = add_noise_inputs(plants["m1-3-ct"], 0.01)
    bj = design_beard_jones(noisy, FaultMode((0, 2)))
    assert bj.fault_names == ["u1", "u3"]
    assert list(bj.monitor.input_labels) == ["d", "u1", "u2", "u3", "y1", "y2", "y3"]
    ref = design_beard_jones(plants["m1-3-ct"], [0, 2])
    np.testing.assert_allclose(bj.gain, ref.gain, rtol=1e-12)
    # a known command on u2 (not monitored) must not leak into the fault components
    sys = plants["m1-3-ct"]
    A, B, C = (np.asarray(m) for m in (sys.A, sys.B, sys.C))
    col = input_indices(sys, "u")[1]
    mon = bj.monitor
    labels = list(mon.input_labels)
    iu2 = labels.index("u2")
    iy = [labels.index(lab) for lab in sys.output_labels]
    Am, Bm, Cm, Dm = (np.asarray(m) for m in (mon.A, mon.B, mon.C, mon.D))
    n = A.shape[0]
    comb = control.ss(
        np.block([[A, np.zeros((n, Am.shape[0]))], [Bm[:, iy] @ C, Am]]),
        np.vstack([B[:, [col]], Bm[:, [iu2]]]), np.hstack([Dm[:, iy] @ C, Cm]), Dm[:, [iu2]],
    )
    t = np.linspace(0, 0.5, 2001)
    u = np.sin(2 * np.pi * 20 * t)[None, :]
    y = control.forced_response(comb, T=t, U=u).outputs
    assert np.max(np.abs(y)) < 1e-8


def test_square_case_all_remaining_eigenvalues_fixed(plants):
    # as many faults as sensors: C_f = 0, no completion; every other eigenvalue is an
    # invariant zero of the square collocated system (3 at s = 0, the rest stable)
    sys = plants["m1-20-ct"]
    bj = design_beard_jones(sys, [0, 1, 2])
    assert bj.movable_eigenvalues.size == 0
    assert bj.fixed_eigenvalues.size == sys.nstates - 3
    assert bj.fixed_classification.count("marginal") == 3
    assert "unstable" not in bj.fixed_classification
    assert bj.info["invariance_residual"] < 1e-9
    np.testing.assert_allclose(bj.completion_gain, 0.0)


# ---------------------------------------------------------------- scaling (issue 18 item 4)
def _stable_pair(n: int, m: int, discrete: bool, seed: int):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n)) / np.sqrt(n)
    ev = np.linalg.eigvals(A)
    A = A / (1.2 * np.max(np.abs(ev))) if discrete else A - (np.max(ev.real) + 0.5) * np.eye(n)
    return A, rng.standard_normal((n, m))


@pytest.mark.parametrize("discrete", [False, True])
@pytest.mark.parametrize("r", [1e3, 1e-2])
def test_riccati_newton_matches_scipy(discrete, r):
    """The completion's Newton path against scipy's Riccati solvers (independent, QZ): small
    gains (chord steps on one Schur form) and large gains (full Newton, CARE)."""
    import scipy.linalg as sla

    from ftavc.fdi._linalg import riccati_newton

    A, B = _stable_pair(30, 2, discrete, 3)
    Q, R = np.eye(30), r * np.eye(2)
    ref = (sla.solve_discrete_are if discrete else sla.solve_continuous_are)(A, B, Q, R)
    out = riccati_newton(A, B, Q, R, discrete, equation="test")
    if out is None:  # allowed only for the DARE with a large gain (chord too slow)
        assert discrete and r < 1
        return
    X, info, ev = out
    assert np.linalg.norm(X - ref) <= 1e-9 * np.linalg.norm(ref)
    assert info.residual < 1e-12 and info.closed_loop_margin > 0
    K = (np.linalg.solve(R + B.T @ X @ B, B.T @ X @ A) if discrete
         else np.linalg.solve(R, B.T @ X))
    np.testing.assert_allclose(np.sort_complex(ev), np.sort_complex(np.linalg.eigvals(A - B @ K)),
                               rtol=1e-9, atol=1e-12)
    if not discrete and r < 1:  # the full Newton steps were needed
        import re

        assert int(re.search(r"(\d+) Schur forms", info.method).group(1)) > 1


def test_riccati_newton_refuses_an_unstable_start():
    from ftavc.fdi._linalg import riccati_newton

    A, B = _stable_pair(10, 2, False, 4)
    assert riccati_newton(A + 3.0 * np.eye(10), B, np.eye(10), np.eye(2), False,
                          equation="x") is None
    # the residual check decides: an unreachable tolerance is refused, not passed through
    assert riccati_newton(A, B, np.eye(10), np.eye(2), False, equation="x") is not None
    assert riccati_newton(A, B, np.eye(10), np.eye(2), False, equation="x", tol=1e-30) is None


@pytest.mark.parametrize("discrete", [False, True])
def test_newton_completion_equals_the_slicot_path(discrete):
    """Two code paths for eq. 3-20 / 4-13 (Newton on one Schur form, SLICOT SB02OD via
    ftavc.lti): the same filter to 1e-9, both verified by invariance and Riccati residual."""
    from unittest import mock

    P = preset("m1", n_modes=20).statespace()
    P = discretize(P, DT) if discrete else P
    bj = design_beard_jones(P, [0, 1])
    with mock.patch("ftavc.fdi.bj_design.riccati_newton", return_value=None):
        ref = design_beard_jones(P, [0, 1])
    assert "slycot" in ref.info["riccati"]["method"]
    if not discrete:
        assert bj.info["riccati"]["method"].startswith("newton")
    for f in (bj, ref):
        assert f.info["invariance_residual"] < 1e-10 and f.info["riccati_residual"] < 1e-10
    assert np.linalg.norm(bj.gain - ref.gain) <= 1e-9 * np.linalg.norm(ref.gain)
    E, E0 = bj.completion_gain, ref.completion_gain
    assert np.linalg.norm(E - E0) <= 1e-9 * np.linalg.norm(E0)
    np.testing.assert_allclose(np.sort_complex(bj.movable_eigenvalues),
                               np.sort_complex(ref.movable_eigenvalues), rtol=1e-8)


def test_design_too_large_for_memory_is_refused_with_the_estimate(monkeypatch):
    import ftavc._validation as val
    from ftavc.exceptions import ResourceError

    P = preset("m1", n_modes=20).statespace()
    monkeypatch.setattr(val, "available_memory", lambda: 100_000)
    with pytest.raises(ResourceError, match=r"Beard-Jones design on 40 states needs about "
                                            r"[\d.]+ KiB"):
        design_beard_jones(P, [0, 1])
    with pytest.raises(ResourceError, match="detectability analysis"):
        analyze_detectability(P, [0, 1])
