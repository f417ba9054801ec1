"""PartialFractionRLS: eq. 6-8 on all 20 parameters of eq. 6-5 (10 modes, three sensors).

References are independent of the estimator: the true ``(2 zeta omega, omega^2)`` are read
from the eigenvalues of the simulated state-space model (``a = -2 Re lambda``, ``b =
|lambda|^2``), and the records come from the exact ZOH discretisation of that model.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.signal as sig

from ftavc.exceptions import DesignError, ModelError
from ftavc.fdi import PartialFractionRLS
from ftavc.fdi.parametric import SystemLibrary
from ftavc.fdi.rls_pem import PartialFractionModel
from ftavc.models import discretize, preset

DT = 5e-4
N = 10
F_TOL = 0.005  # relative frequency tolerance of "converged"
A_TOL = 0.15  # relative tolerance on a_n = 2 zeta_n omega_n (nominal numerators exact)


@pytest.fixture(scope="module")
def lib() -> SystemLibrary:
    return SystemLibrary.added_mass(preset("m1", n_modes=N), 0.1)


def truth(sys) -> np.ndarray:
    """``[a_n, omega_n^2]`` from the eigenvalues of ``A`` (sorted by |lambda|)."""
    lam = np.linalg.eigvals(np.asarray(sys.A))
    lam = lam[lam.imag > 0]
    lam = lam[np.argsort(np.abs(lam))]
    return np.column_stack([-2 * lam.real, np.abs(lam) ** 2])


def broadband(T: int, seed: int, n: int = 4) -> np.ndarray:
    """Pink-ish input (integrated white noise, band 2..900 Hz), unit RMS per channel."""
    u = np.random.default_rng(seed).standard_normal((T, n))
    b, a = sig.butter(1, [2.0, 900.0], btype="band", fs=1 / DT)
    u = sig.lfilter(b, a, sig.lfilter([1.0], [1.0, -0.999], u, axis=0), axis=0)
    return u / u.std(axis=0)


def simulate(sys0, sys1, onset: float | None, u: np.ndarray, noise: float = 0.0,
             seed: int = 0) -> np.ndarray:
    """Exact ZOH record; the plant becomes ``sys1`` at ``onset`` (state carried over)."""
    mats = [tuple(np.asarray(m) for m in (s.A, s.B, s.C, s.D))
            for s in (discretize(sys0, DT), discretize(sys1, DT))]
    T = u.shape[0]
    k1 = T if onset is None else int(round(onset / DT))
    x = np.zeros(sys0.nstates)
    Y = np.zeros((T, sys0.noutputs))
    for k in range(T):
        A, B, C, D = mats[0] if k < k1 else mats[1]
        Y[k] = C @ x + D @ u[k]
        x = A @ x + B @ u[k]
    rng = np.random.default_rng(10_000 + seed)
    return Y + noise * Y.std(axis=0) * rng.standard_normal(Y.shape)


def converged(theta: np.ndarray, target: np.ndarray, f_tol: float = F_TOL,
              a_tol: float | None = A_TOL) -> bool:
    """The convergence check: every frequency within ``f_tol`` (and every ``a_n`` within
    ``a_tol``) of ``target``."""
    f_err = np.abs(np.sqrt(np.abs(theta[:, 1]) / target[:, 1]) - 1)
    ok = bool(np.all(f_err <= f_tol))
    if a_tol is not None:
        ok &= bool(np.all(np.abs(theta[:, 0] / target[:, 0] - 1) <= a_tol))
    return ok


def offset_start(tr: np.ndarray) -> np.ndarray:
    return tr * np.array([1.5, 1.05**2])  # damping x 1.5, every frequency +5 %


def test_twenty_parameters_converge(lib):
    sys0 = lib.statespace("nominal")
    tr = truth(sys0)
    u = broadband(int(3.0 / DT), seed=0)
    y = simulate(sys0, sys0, None, u, noise=0.01)
    est = PartialFractionRLS(lib.nominal.beam, alpha=1.0, input_hold="zoh",
                             theta0=offset_start(tr))
    assert est.n_params == 20
    res = est.run(y, u, DT)
    assert res.theta.shape == (y.shape[0], N, 2)
    assert not converged(res.theta[0], tr)  # it starts 5 % off
    assert converged(res.theta[-1], tr), (res.theta[-1] / tr - 1)
    assert res.info["identifiable"] and res.info["projections"] == 0
    # the frequencies are much better than the tolerance
    f_err = np.abs(np.sqrt(res.theta[-1, :, 1] / tr[:, 1]) - 1)
    assert f_err.max() < F_TOL / 2 and f_err[1:].max() < 1e-3  # mode 1 is the slowest


@pytest.mark.parametrize("n_est", [N, 7])
def test_predictor_is_exact_at_true_parameters(lib, n_est):
    """Frozen at the true parameters (prior ~ 0), the predictor (plus, for 7 estimated
    modes, the known response of modes 8-10) reproduces the noise-free ZOH record to
    round-off: the discretisation of the modal filters is exact."""
    sys0 = lib.statespace("nominal")
    u = broadband(2000, seed=3)
    y = simulate(sys0, sys0, None, u)
    est = PartialFractionRLS(lib.nominal.beam, alpha=0.0, input_hold="zoh", n_modes=n_est,
                             theta0=truth(sys0)[:n_est], prior_rel=1e-12)
    res = est.run(y, u, DT)
    assert res.theta.shape[1] == n_est and est.n_params == 2 * n_est
    yhat = res.info["yhat"]
    if n_est < N:  # the known modes' response was subtracted before the predictor
        from ftavc.fdi.rls import _hold_response

        A, B, C = est.model.residual
        yhat = yhat + _hold_response((A, B, C), u, np.zeros_like(u), DT)
    err = np.abs(yhat - y).max() / np.abs(y).max()
    assert err < 1e-8


def test_chunks_equal_the_batch_run(lib):
    """The incremental interface (start / update, as ContinuousRLS's) gives the batch
    estimates for chunks of 1, 7, 100 and 4096 samples (relative 1e-9), with known
    residual modes (7 of 10 estimated) and FOH inputs; snapshot / restore recomputes a
    chunk identically."""
    sys0 = lib.statespace("nominal")
    u = broadband(1200, seed=5)
    y = simulate(sys0, sys0, None, u, noise=0.01)
    est = PartialFractionRLS(lib.nominal.beam, alpha=2.0, n_modes=7,
                             input_hold={"d": "zoh"}, on_unidentifiable="report")
    ref = est.run(y, u, DT)
    for n in (1, 7, 100, 4096):
        st = est.start(DT)
        parts = [est.update(st, y[k:k + n], u[k:k + n]) for k in range(0, y.shape[0], n)]
        th = np.concatenate([r.theta for r in parts])
        t = np.concatenate([r.t for r in parts])
        if th.shape[0] < y.shape[0]:  # a record shorter than the window: flush it
            tail = est.update(st, y[:0], u[:0], final=True)
            th, t = np.concatenate([th, tail.theta]), np.concatenate([t, tail.t])
        assert th.shape == ref.theta.shape, n
        assert np.max(np.abs(th / ref.theta - 1)) < 1e-9, n
        assert np.allclose(t, ref.t, rtol=0, atol=1e-12)
    st = est.start(DT)
    est.update(st, y[:600], u[:600])
    snap = st.snapshot()
    a = est.update(st, y[600:900], u[600:900]).theta
    st.restore(snap)
    b = est.update(st, y[600:900], u[600:900]).theta
    assert np.array_equal(a, b)


def test_added_mass_moves_estimates(lib):
    sys0, sys1 = lib.statespace("nominal"), lib.statespace("added_mass")
    tr0, tr1 = truth(sys0), truth(sys1)
    u = broadband(int(4.5 / DT), seed=1)
    y = simulate(sys0, sys1, 1.5, u, noise=0.01, seed=1)
    res = PartialFractionRLS(lib.nominal.beam, alpha=1.0, input_hold="zoh").run(y, u, DT)
    k0 = int(1.5 / DT) - 1
    assert converged(res.theta[k0], tr0, a_tol=None)
    # frequencies at the end: the added-mass model's (the mass at midspan moves the odd
    # modes by 4-8 %, leaves the even ones); a_n is biased by the nominal numerators
    assert converged(res.theta[-1], tr1, f_tol=0.01, a_tol=None)
    assert not converged(res.theta[-1], tr0, f_tol=0.01, a_tol=None)
    moved = np.sqrt(res.theta[-1, :, 1] / res.theta[k0, :, 1]) - 1
    true = np.sqrt(tr1[:, 1] / tr0[:, 1]) - 1
    assert np.all(np.abs(moved[::2] / true[::2] - 1) < 0.15)


def test_noise_robustness_over_seeds(lib):
    """2 % sensor noise, 5 seeds, started at the nominal values: every estimate within
    tolerance in every seed (noise does not drive it away); the mean worst frequency
    error over the seeds with a 95 % interval (t, 4 dof) inside a fifth of it; the
    predicted standard deviation (covariance) is of the size of the scatter."""
    sys0 = lib.statespace("nominal")
    tr = truth(sys0)
    errs, sd, scatter = [], [], []
    for seed in range(5):
        u = broadband(int(2.5 / DT), seed=100 + seed)
        y = simulate(sys0, sys0, None, u, noise=0.02, seed=seed)
        res = PartialFractionRLS(lib.nominal.beam, alpha=1.0, input_hold="zoh").run(y, u, DT)
        assert converged(res.theta[-1], tr), seed
        f_err = np.sqrt(res.theta[-1, :, 1] / tr[:, 1]) - 1
        errs.append(np.abs(f_err).max())
        sd.append(res.info["predicted_rel_std"][:, 1])
        scatter.append(f_err)
    errs = np.array(errs)
    half = 2.776 * errs.std(ddof=1) / np.sqrt(errs.size)
    assert errs.mean() + half < F_TOL / 5
    ratio = np.std(scatter, axis=0, ddof=1) / np.mean(sd, axis=0)
    assert np.all((ratio > 0.1) & (ratio < 10)), ratio


def test_sabotage_wrong_numerator_fails(lib):
    """A sign-flipped mode shape (sensor residue of mode 3) must fail the convergence
    check, and the estimator's own report says the record no longer fits (predicted
    standard deviations far above the bounds: the prediction error is large)."""
    sys0 = lib.statespace("nominal")
    tr = truth(sys0)
    u = broadband(int(3.0 / DT), seed=0)
    y = simulate(sys0, sys0, None, u, noise=0.01)
    good = PartialFractionModel.from_beam(lib.nominal.beam)
    C = good.sensor_residues.copy()
    C[:, 2] *= -1
    bad = dataclasses.replace(good, sensor_residues=C)
    res = PartialFractionRLS(bad, alpha=1.0, input_hold="zoh", theta0=offset_start(tr),
                             on_unidentifiable="report").run(y, u, DT)
    assert not converged(res.theta[-1], tr)
    assert res.info["identifiable"] is False
    with pytest.raises(DesignError, match="omega\\^2_3"):
        PartialFractionRLS(bad, alpha=1.0, input_hold="zoh").run(y, u, DT)


def test_no_excitation_is_reported(lib):
    beam = lib.nominal.beam
    T = 2000
    noise = 1e-3 * np.random.default_rng(0).standard_normal((T, 3))
    with pytest.raises(DesignError, match="does not identify"):
        PartialFractionRLS(beam, alpha=1.0).run(noise, np.zeros((T, 4)), DT)
    rep = PartialFractionRLS(beam, alpha=1.0, on_unidentifiable="report").run(
        noise, np.zeros((T, 4)), DT)
    assert rep.info["identifiable"] is False
    # one sinusoid at mode 2 cannot identify 20 parameters: the weak ones are named
    sys0 = lib.statespace("nominal")
    t = DT * np.arange(4000)
    u = np.zeros((t.size, 4))
    u[:, 0] = np.sin(2 * np.pi * 26.0 * t)
    y = simulate(sys0, sys0, None, u, noise=0.01)
    with pytest.raises(DesignError, match="weakly determined"):
        PartialFractionRLS(beam, alpha=1.0, input_hold="zoh").run(y, u, DT)


def test_bad_input_named_errors(lib):
    beam = lib.nominal.beam
    y, u = np.ones((100, 3)), np.ones((100, 4))
    with pytest.raises(ModelError, match="10 modes"):
        PartialFractionRLS(beam, n_modes=11)
    est = PartialFractionRLS(beam, dt=DT)
    with pytest.raises(ModelError, match="shape"):
        est.run(np.ones((100, 2)), u, DT)
    with pytest.raises(ModelError, match="inputs must have shape"):
        est.run(y, np.ones((99, 4)), DT)
    bad = y.copy()
    bad[5, 1] = np.nan
    with pytest.raises(ModelError, match="non-finite"):
        est.run(bad, u, DT)
    with pytest.raises(ModelError, match="built for dt"):
        est.run(y, u, 1e-3)
    with pytest.raises(ModelError, match="time vector"):
        PartialFractionRLS(beam).run(y, u, DT, t=np.arange(100) * 1e-3)
    with pytest.raises(ModelError, match="Nyquist"):
        PartialFractionRLS(beam).run(y, u, 1e-3)
    with pytest.raises(ModelError, match="theta0"):
        PartialFractionRLS(beam, theta0=np.ones((3, 2)))
    with pytest.raises(ModelError, match="alpha"):
        PartialFractionRLS(beam, alpha=-1.0)
    good = PartialFractionModel.from_beam(beam)
    with pytest.raises(ModelError, match="disagree"):
        dataclasses.replace(good, input_residues=good.input_residues[:3])
    with pytest.raises(ModelError, match="n_modes = 3"):
        PartialFractionRLS(good, n_modes=3)


def test_agrees_with_modal_rls_on_three_modes():
    """Two code paths for the same 6 parameters (3 modes, 3 sensors): the per-mode
    regression (ContinuousRLS) and the prediction-error estimator agree to 0.2 % in
    frequency on the same record."""
    from ftavc.fdi import ContinuousRLS

    beam = preset("m1", n_modes=3)
    sys0 = beam.statespace()
    u = broadband(int(3.0 / DT), seed=7)
    y = simulate(sys0, sys0, None, u, noise=0.01)
    hold = {n: "zoh" for n in ("d", "u1", "u2", "u3")}
    a = ContinuousRLS(beam, alpha=1.0, input_hold=hold).run(y, u, DT)
    b = PartialFractionRLS(beam, alpha=1.0, input_hold="zoh").run(y, u, DT)
    fa, fb = a.frequencies_hz[-1], b.frequencies_hz[-1]
    assert np.all(np.abs(fb / fa - 1) < 0.002)
    assert np.all(np.abs(fb / beam.natural_frequencies_hz - 1) < 0.002)


# ---------------------------------------------------------------- the study variant rls-20
@pytest.fixture(scope="module")
def controllers3():
    from ftavc.controllers.parametric_library import design_controller_library

    lib3 = SystemLibrary.added_mass(preset("m1", n_modes=3), 0.1, 0.5325)
    return design_controller_library(lib3)[0]


def _comparison(ctrl, fraction: float = 0.1, band=(1.0, 800.0)) -> dict:
    from ftavc.studies.parametric_extras import estimator_comparison

    lib10 = SystemLibrary.added_mass(preset("m1", n_modes=N), fraction, 0.5325)
    return estimator_comparison(lib10, "added_mass", ctrl, N, 3, duration=5.0, dt=DT,
                                onset=2.0, rms=1.0, band=band, noise_fraction=0.01, seed=0,
                                alpha=2.0, threshold=0.02)["metrics"]


def _rls20_checks() -> list[dict]:
    from ftavc.studies import get_scenario

    checks = get_scenario("m5-parametric").settings["claim"]["checks"]
    return [c for c in checks if c["metric"].startswith("study.rls-20.")
            and "vs_main" not in c["metric"]]  # that one needs the 3-mode loop's delay


def test_rls20_study_checks_pass_and_can_fail(controllers3):
    """The shipped m5-parametric rls-20 checks (study level) on the comparison itself:
    they pass on the study's settings (quick length) and fail when sabotaged -- a
    disturbance band that leaves modes 8-10 unexcited, and no mass at all."""
    from ftavc.studies.claims import check_claims

    checks = _rls20_checks()
    assert len(checks) >= 5
    m = _comparison(controllers3)
    assert m["pf_n_params"] == 20 and m["pf_final_mode"] == "added_mass"
    assert m["modal_final_mode"] == "nominal"  # the 6-parameter one misses on 10 modes
    assert all(c["passed"] for c in check_claims(checks, {}, {"rls-20": m}, "")), m
    narrow = check_claims(checks, {}, {"rls-20": _comparison(controllers3, band=(1.0, 200.0))},
                          "")
    assert "study.rls-20.pf_final_error_modes_2_up_max_pct" in {c["metric"] for c in narrow
                                                     if not c["passed"]}
    none = _comparison(controllers3, fraction=1e-4)
    assert none["pf_final_mode"] == "nominal"  # nothing to detect: no switch
    failed = {c["metric"] for c in check_claims(checks, {}, {"rls-20": none}, "")
              if not c["passed"]}
    assert "study.rls-20.modal_final_error_max_pct" in failed


def test_rls_n_modes_above_nyquist_is_a_scenario_error(tmp_path):
    """[rls] n_modes = 14 at dt = 5e-4 s: mode 14 (1279 Hz) is above Nyquist -- a named
    ScenarioError before any simulation."""
    import copy

    from ftavc.exceptions import ScenarioError
    from ftavc.studies import get_scenario, run_scenario

    sc = copy.deepcopy(get_scenario("m5-parametric"))
    for v in sc.variants:
        if v["name"] == "rls-20":
            v["settings"]["rls"]["n_modes"] = 14
    with pytest.raises(ScenarioError, match="Nyquist"):
        run_scenario(sc, tmp_path / "out")


@pytest.mark.slow
def test_rls20_over_seeds(controllers3):
    """The rls-20 claims over 10 fresh seeds (full length, 8 s): the 20-parameter
    detector switches in every run (Wilson 95 % lower bound > 0.7), modes 2-10 end within
    0.5 % in every run, and the mean delay's 95 % interval lies above the 6-parameter
    detector's 1.07 s (study's loop, seed 0) -- more parameters, slower."""
    from ftavc.evaluation.stats import wilson_interval
    from ftavc.studies.parametric_extras import estimator_comparison

    lib10 = SystemLibrary.added_mass(preset("m1", n_modes=N), 0.1, 0.5325)
    delays, err2 = [], []
    for seed in range(100, 110):
        m = estimator_comparison(lib10, "added_mass", controllers3, N, 3, duration=8.0, dt=DT,
                                 onset=2.0, rms=1.0, band=(1.0, 800.0), noise_fraction=0.01,
                                 seed=seed, alpha=2.0, threshold=0.02)["metrics"]
        delays.append(m["pf_detection_delay_s"] if m["pf_final_mode"] == "added_mass"
                      else np.inf)
        err2.append(m["pf_final_error_modes_2_up_max_pct"])
    d = np.array(delays)
    ok = np.isfinite(d)
    assert wilson_interval(int(ok.sum()), d.size)[0] > 0.7
    assert max(err2) < 0.5
    half = 2.262 * d[ok].std(ddof=1) / np.sqrt(ok.sum())
    assert d[ok].mean() - half > 1.07


def test_both_models_name_unknown_beam_inputs():
    """``from_beam(inputs=...)`` of both eq. 6-5 models (one shared selection,
    ``rls_model.input_columns``): an unknown input is a named error listing the beam's."""
    from ftavc.exceptions import ModelError
    from ftavc.fdi.rls_model import ModalRegressionModel
    from ftavc.fdi.rls_pem import PartialFractionModel
    from ftavc.models import preset

    b = preset("m1", n_modes=3)
    for make in (lambda: ModalRegressionModel.from_beam(b, inputs=["d", "u9"]),
                 lambda: PartialFractionModel.from_beam(b, inputs=["d", "u9"])):
        with pytest.raises(ModelError, match=r"\['u9'\] are not inputs of the beam model"):
            make()
    ok = PartialFractionModel.from_beam(b, inputs=["u1", "d"])
    assert list(ok.input_names) == ["u1", "d"]
