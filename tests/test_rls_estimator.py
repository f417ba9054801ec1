"""Continuous / discrete RLS on modal parameters (Chapter VI, eq. 6-5, 6-7, 6-8)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from ftavc.exceptions import DesignError, ModelError
from ftavc.fdi import ContinuousRLS, DiscreteRLS
from ftavc.fdi.rls import ModalRegressionModel, _filter_matrix, weighted_gramian
from ftavc.models import preset
from test_rls_helpers import beams, cached_record, closed_loop_record

HOLD = {"d": "zoh"}  # the disturbance drive is piecewise constant in the record


def test_weighted_gramian_against_quadrature():
    rng = np.random.default_rng(3)
    A = _filter_matrix(40.0, 0.5, 4)
    x0 = rng.standard_normal(A.shape[0])
    h1, h2 = rng.standard_normal((2, A.shape[0]))
    h, alpha = 1e-3, 3.0
    W = weighted_gramian(A, np.outer(h1, h2), h, alpha)
    steps = 4000
    E = expm(A * h / steps)
    x, vals = x0.copy(), []
    for i in range(steps + 1):
        vals.append(np.exp(-alpha * (h - i * h / steps)) * (h1 @ x) * (h2 @ x))
        x = E @ x
    ref = np.trapezoid(vals, dx=h / steps)
    assert x0 @ W @ x0 == pytest.approx(ref, rel=1e-6)


def test_regression_identity_holds_for_true_parameters():
    """Defining property of eq. 6-7: with the true (a_n, omega_n^2) the filtered equation
    error is zero up to the interpolation of the samples (noise-free nominal record)."""
    b, _ = beams()
    rec = closed_loop_record(b, duration=1.0, noise=0.0)
    rls = DiscreteRLS(b, input_hold=HOLD)
    z, phi, _ = rls.regressors(rec["y"], rec["inputs"], rec["dt"])
    th = rls.model.nominal_theta() / rls.theta_ref  # normalised parameters
    e = z - np.einsum("tni,ni->tn", phi, th)
    k = int(0.2 / rec["dt"])
    ratio = np.sqrt(np.mean(e[k:] ** 2, axis=0) / np.mean(z[k:] ** 2, axis=0))
    assert np.all(ratio < 2e-3), ratio
    # and a wrong parameter leaves a large error
    e_bad = z - np.einsum("tni,ni->tn", phi, th * np.array([1.0, 1.02]))
    rms = np.sqrt(np.mean(e[k:] ** 2, axis=0))
    assert np.all(np.sqrt(np.mean(e_bad[k:] ** 2, axis=0)) > 5 * rms)


def test_information_form_solves_eq_6_8():
    """The exact information-form solution equals eq. 6-8 integrated by an adaptive
    Runge-Kutta method (filter states integrated alongside, FOH/ZOH samples)."""
    b, _ = beams()
    rec = closed_loop_record(b, duration=0.06, noise=0.01)
    dt, alpha = rec["dt"], 1.5
    rls = ContinuousRLS(b, alpha=alpha, input_hold=HOLD, prior_rel=1.0,
                        theta0=rls_theta0(b))
    res = rls.run(rec["y"], rec["inputs"], dt)
    inf = rls.information(rec["y"], rec["inputs"], dt)
    aug = inf["aug"]
    n = 2  # mode 3
    A = _filter_matrix(rls.filter_bandwidth[n], rls.filter_damping, rls.filter_order)
    H = rls._readouts(n)
    Hz, Hp = H[0], H[1:] * rls.theta_ref[n][:, None]
    r2 = 2 * rls.filter_order
    p = Hp.shape[0]

    def rhs(_t, s):
        X = s[:r2 + 4]
        th = s[r2 + 4:r2 + 4 + p]
        P = s[r2 + 4 + p:].reshape(p, p)
        phi = Hp @ X
        e = Hz @ X - phi @ th
        dP = alpha * P - P @ np.outer(phi, phi) @ P
        return np.concatenate([A @ X, P @ phi * e, dP.ravel()])

    th = rls.theta0[n] / rls.theta_ref[n]
    P = np.eye(p) * rls.prior_rel**2
    xi = np.zeros(r2)
    errs_th, errs_P = [], []
    for k in range(aug.shape[0] - 1):
        X0 = np.concatenate([xi, aug[k, n, r2:]])
        sol = solve_ivp(rhs, (0, dt), np.concatenate([X0, th, P.ravel()]), method="DOP853",
                        rtol=1e-11, atol=1e-14)
        s = sol.y[:, -1]
        xi = s[:r2]
        th = s[r2 + 4:r2 + 4 + p]
        P = s[r2 + 4 + p:].reshape(p, p)
        errs_th.append(np.max(np.abs(th * rls.theta_ref[n] / res.theta[k + 1, n] - 1)))
        Pp = P * np.outer(rls.theta_ref[n], rls.theta_ref[n])
        errs_P.append(np.max(np.abs(Pp - res.P[k + 1, n])) / np.max(np.abs(res.P[k + 1, n])))
    assert max(errs_th) < 1e-7
    assert max(errs_P) < 1e-7


def rls_theta0(b) -> np.ndarray:
    """A 20 % wrong start (a_n and omega_n^2 too high)."""
    return ModalRegressionModel.from_beam(b).nominal_theta() * 1.2


def test_converges_to_true_modal_parameters_within_1pct():
    """Documented excitation: white 10 V RMS drive on the disturbance patch (2 kHz ZOH),
    1 % sensor noise in the loop, 4 s; start 20 % off, alpha = 0."""
    b, _ = beams()
    rec = cached_record("nominal")
    res = ContinuousRLS(b, alpha=0.0, input_hold=HOLD, theta0=rls_theta0(b)).run(
        rec["y"], rec["inputs"], rec["dt"])
    true = ModalRegressionModel.from_beam(b).nominal_theta()
    err = np.abs(res.theta[-1] / true - 1)
    assert np.all(err < 0.01), err
    # the estimate is there well before the end (1 % band reached and kept)
    ts = res.settling_time(b.natural_frequencies_hz, 0.01)
    assert np.all(ts < 2.0), ts
    # the covariance shrinks with the data (alpha = 0: P ~ 1/t)
    P11 = res.P[:, :, 1, 1]
    k1, k2 = int(1.0 / rec["dt"]), int(3.0 / rec["dt"])
    assert np.all(P11[k2] < 0.5 * P11[k1])


def test_midspan_mass_mode2_stays_modes_1_3_move_as_the_eigenvalues():
    """Must show: 10 % beam mass at midspan. Mode 2 (node at midspan) stays within 0.5 %
    of nominal; modes 1 and 3 move to the eigenfrequencies of the changed model."""
    b, bm = beams()
    f0, f1 = b.natural_frequencies_hz, bm.natural_frequencies_hz
    rec = cached_record("mass")
    res = ContinuousRLS(b, alpha=0.0, input_hold=HOLD).run(rec["y"], rec["inputs"], rec["dt"])
    f = res.frequencies_hz[-1]
    assert abs(f[1] / f0[1] - 1) < 0.005
    expected = f1 / f0 - 1  # about -8.5 %, ~0, -7.1 %
    measured = f / f0 - 1
    for n in (0, 2):
        assert abs(f[n] / f1[n] - 1) < 0.01, (n, measured, expected)
        assert abs(measured[n] - expected[n]) < 0.15 * abs(expected[n])


def test_estimate_gain_variant_also_tracks_the_mass():
    b, bm = beams()
    rec = cached_record("mass")
    res = ContinuousRLS(b, alpha=0.0, input_hold=HOLD, estimate_gain=True).run(
        rec["y"], rec["inputs"], rec["dt"])
    assert res.theta.shape[-1] == 3
    f = res.frequencies_hz[-1]
    assert np.all(np.abs(f / bm.natural_frequencies_hz - 1) < 0.01)
    # mass-normalised residues shrink with the added mass: g < 1 on the moving modes
    g = res.theta[-1, :, 2]
    assert g[0] < 0.95 and g[2] < 0.95 and abs(g[1] - 1) < 0.01


def _t63(res, f0, f1, n, t_fault=2.0):
    target = f0[n] + (1 - np.exp(-1)) * (f1[n] - f0[n])
    k = np.flatnonzero((res.t >= t_fault) & (res.frequencies_hz[:, n] <= target))
    return res.t[k[0]] - t_fault if k.size else np.nan


def test_convergence_time_after_the_mass_step_shrinks_as_1_over_alpha():
    """Eq. 6-8's alpha is a covariance *growth* (forgetting) rate: the old data weigh
    e^{-alpha t}, so after a parameter step the estimate moves 63 % of the way in about
    1/alpha. Measured on mode 3 (the cleanest): the time falls as alpha grows."""
    b, bm = beams()
    f0, f1 = b.natural_frequencies_hz, bm.natural_frequencies_hz
    rec = cached_record("step", duration=4.5)
    times = {}
    for alpha in (1.0, 2.0, 4.0):
        res = ContinuousRLS(b, alpha=alpha, input_hold=HOLD).run(rec["y"], rec["inputs"],
                                                                rec["dt"])
        times[alpha] = _t63(res, f0, f1, 2)
        if alpha == 2.0:
            # covariance: the recorded sigma^2 P is an order-of-magnitude figure
            k0, k1 = int(1.0 / rec["dt"]), int(1.99 / rec["dt"])
            emp = np.std(res.frequencies_hz[k0:k1], axis=0)
            pred = np.mean(res.frequency_std_hz[k0:k1], axis=0)
            assert np.all((emp / pred > 0.1) & (emp / pred < 10)), emp / pred
    t = np.array([times[a] for a in (1.0, 2.0, 4.0)])
    assert np.all(np.isfinite(t))
    assert t[0] > t[1] > t[2], times
    assert np.all((np.array([1.0, 2.0, 4.0]) * t > 0.5) & (np.array([1.0, 2.0, 4.0]) * t < 2.0))


def test_discrete_rls_with_matching_forgetting_factor_agrees():
    b, _ = beams()
    rec = cached_record("step", duration=4.5)
    dt, alpha = rec["dt"], 2.0
    c = ContinuousRLS(b, alpha=alpha, input_hold=HOLD).run(rec["y"], rec["inputs"], dt)
    d = DiscreteRLS(b, forgetting=np.exp(-alpha * dt), input_hold=HOLD).run(
        rec["y"], rec["inputs"], dt)
    k = int(0.5 / dt)
    diff = np.abs(d.frequencies_hz[k:] / c.frequencies_hz[k:] - 1)
    assert np.max(diff) < 5e-3
    assert d.method == "discrete" and d.info["forgetting"] == pytest.approx(np.exp(-alpha * dt))
    # a longer memory (lam closer to 1) tracks the mass step more slowly
    bm = beams()[1]
    slow = DiscreteRLS(b, forgetting=np.exp(-0.5 * alpha * dt), input_hold=HOLD).run(
        rec["y"], rec["inputs"], dt)
    f0, f1 = b.natural_frequencies_hz, bm.natural_frequencies_hz
    assert _t63(slow, f0, f1, 2) > _t63(d, f0, f1, 2)


def test_higher_order_plant_needs_the_residual_modes():
    """A 10-mode plant seen by a 3-mode estimator: modes 4..10 leak through the
    3-sensor modal filter and bias the estimates; subtracting their known (nominal)
    response (``from_beam(beam, n_estimated=3)``) removes the bias."""
    b10 = preset("m1", n_modes=10)
    rec = closed_loop_record(b10, duration=3.0, gain=0.05)
    f_true = b10.natural_frequencies_hz[:3]
    kw = {"input_hold": HOLD}
    plain = ContinuousRLS(ModalRegressionModel.from_beam(preset("m1", n_modes=3)), **kw)
    comp_model = ModalRegressionModel.from_beam(b10, n_estimated=3)
    assert comp_model.n_modes == 3 and comp_model.residual[0].shape == (14, 14)
    comp = ContinuousRLS(comp_model, **kw)
    e_plain = np.abs(plain.run(rec["y"], rec["inputs"], rec["dt"]).frequencies_hz[-1] / f_true - 1)
    e_comp = np.abs(comp.run(rec["y"], rec["inputs"], rec["dt"]).frequencies_hz[-1] / f_true - 1)
    assert np.min(e_plain) > 0.05, e_plain  # 10 / 23 / 11 %
    assert np.max(e_comp[1:]) < 0.002, e_comp
    # mode 1 is noise-limited here: 1 % sensor noise of a signal dominated by the high
    # modes (strain-rate sensing) leaves it weakly observed
    assert e_comp[0] < 0.02, e_comp


def test_same_input_same_output():
    b, _ = beams()
    rec = closed_loop_record(b, duration=0.3)
    r1 = ContinuousRLS(b, alpha=1.0, input_hold=HOLD).run(rec["y"], rec["inputs"], rec["dt"])
    r2 = ContinuousRLS(b, alpha=1.0, input_hold=HOLD).run(rec["y"], rec["inputs"], rec["dt"])
    assert np.array_equal(r1.theta, r2.theta)


def test_errors():
    b, _ = beams()
    with pytest.raises(DesignError, match="cannot separate 20 modes"):
        ContinuousRLS(preset("m1", n_modes=20))
    with pytest.raises(ModelError, match="alpha"):
        ContinuousRLS(b, alpha=-1.0)
    with pytest.raises(ModelError, match="filter_order"):
        ContinuousRLS(b, filter_order=2, filter_zeros=1)
    with pytest.raises(ModelError, match="forgetting"):
        DiscreteRLS(b, forgetting=1.5)
    rls = ContinuousRLS(b)
    with pytest.raises(ModelError, match="inputs must have shape"):
        rls.run(np.zeros((10, 3)), np.zeros((10, 3)), 1e-3)
    with pytest.raises(ModelError, match="missing"):
        rls.run(np.zeros((10, 3)), {"d": np.zeros(10)}, 1e-3)
    y = np.zeros((10, 3))
    y[3, 1] = np.nan
    with pytest.raises(ModelError, match="non-finite"):
        rls.run(y, np.zeros((10, 4)), 1e-3)
    with pytest.raises(ModelError, match="input_hold"):
        ContinuousRLS(b, input_hold={"x": "zoh"})
