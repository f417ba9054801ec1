"""Decimation, rate mapping and the feed-through decision (issue 19: 5 kHz as good as 2.5 kHz)."""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.signal as sig

from ftavc.exceptions import ModelError
from ftavc.models import discretize
from ftavc.sysid import (
    Dataset,
    Experiment,
    LabSetup,
    compare_resonances,
    decimation_factor,
    excitation_weight,
    identify,
    resonances,
    run_experiment,
    true_plant,
    validate_model,
    weighted_balanced_reduction,
)
from ftavc.sysid.rates import estimate_band, matrix_root


def test_matrix_root_is_a_root_and_keeps_continuous_poles():
    rng = np.random.default_rng(0)
    sc = control.ss(*_modal(rng, [40.0, 150.0, 420.0], 2, 2)[:4])
    A2 = np.asarray(discretize(sc, 2 / 5000).A)
    R, neg = matrix_root(A2, 2)
    assert neg == 0
    np.testing.assert_allclose(R @ R, A2, atol=1e-12)
    # the root is the ZOH transition matrix at the fast rate (an independent reference)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(R)),
                               np.sort_complex(np.linalg.eigvals(
                                   np.asarray(discretize(sc, 1 / 5000).A))), atol=1e-12)
    R, neg = matrix_root(np.diag([-0.5, 0.3]), 2)  # z < 0: no real root, |z|^(1/2) instead
    assert neg == 1 and np.allclose(np.diag(R), np.sqrt([0.5, 0.3]))


def test_decimation_factor():
    u = np.zeros((100, 1))
    u[:, 0] = 1.0
    e = (Experiment(u, u.copy(), "u1"),)
    mk = lambda rate, band: Dataset(e, rate, ("u1",), ("y1",), band)  # noqa: E731
    assert decimation_factor(mk(5000.0, (0.0, 600.0))) == 2
    assert decimation_factor(mk(2500.0, (0.0, 600.0))) == 1
    assert decimation_factor(mk(5000.0, None)) == 1
    assert decimation_factor(mk(5000.0, (0.0, 600.0)), 1) == 1
    with pytest.raises(ModelError, match="positive integer"):
        decimation_factor(mk(5000.0, (0.0, 600.0)), "two")
    with pytest.raises(ModelError, match="above 80 %"):
        decimation_factor(mk(5000.0, (0.0, 600.0)), 4)


def _modal(rng, freqs, nu, ny, zeta=0.02):
    n = 2 * len(freqs)
    A = np.zeros((n, n))
    for k, f in enumerate(freqs):
        w = 2 * np.pi * f
        A[2 * k:2 * k + 2, 2 * k:2 * k + 2] = [[0, 1], [-w * w, -2 * zeta * w]]
    B = np.zeros((n, nu))
    B[1::2] = rng.standard_normal((len(freqs), nu)) * 1e3
    C = np.zeros((ny, n))
    C[:, 1::2] = rng.standard_normal((ny, len(freqs))) * 1e-2
    return A, B, C, np.zeros((ny, nu))


def _record(D, seed=1, n=40000, rate=5000.0):
    rng = np.random.default_rng(seed)
    A, B, C, _ = _modal(np.random.default_rng(5), [60.0, 140.0, 260.0, 410.0], 2, 2)
    sysd = discretize(control.ss(A, B, C, D), 1 / rate)
    sos = sig.butter(8, 600.0, fs=rate, output="sos")
    u = sig.sosfilt(sos, rng.standard_normal((n + 2000, 2)), axis=0)
    u /= u.std(axis=0)
    from ftavc.sysid import simulate

    y = simulate(sysd, u)[2000:]
    u = u[2000:]
    y = y + 0.01 * y.std(axis=0) * rng.standard_normal(y.shape)
    return Dataset((Experiment(u, y, "all"),), rate, ("u1", "u2"), ("y1", "y2"), (0.0, 600.0))


def test_feedthrough_of_a_true_D0_model_is_not_kept():
    ds = _record(np.zeros((2, 2)))
    res = identify(ds, order=8, arx_orders=(12, 20), low_band=None)
    ft = res.info["feedthrough"]
    assert res.info["decimation"] == 2
    # |D| no larger than the data support: its contribution is below the 1 % noise
    assert max(res.info["D_rms_share"]) < 0.01, (res.info["D_rms_share"], ft)
    assert np.median(res.validation["fit"]) > 96.0


def test_feedthrough_of_a_true_D_model_is_kept_sabotage():
    # the same check must fail to drop a feed-through that is really there
    D = np.array([[0.3, -0.1], [0.05, 0.2]])
    ds = _record(D)
    res = identify(ds, order=8, arx_orders=(12, 20), low_band=None)
    assert res.info["feedthrough"]["kept"]
    np.testing.assert_allclose(np.asarray(res.model.D), D, atol=0.03)


def test_estimated_band_of_a_plain_recording():
    ds = _record(np.zeros((2, 2)))
    plain = Dataset(ds.experiments, ds.rate_hz, ds.input_labels, ds.output_labels, None)
    lo, hi = estimate_band(plain)
    assert lo == 0.0 and 550.0 < hi < 800.0


@pytest.fixture(scope="module")
def lab5k():
    setup = LabSetup(rate_hz=5000.0)
    ds = run_experiment(seed=0, duration=60.0, setup=setup, simultaneous=True)
    return setup, ds, identify(ds, order=36)


@pytest.mark.slow
def test_5khz_simultaneous_within_2_points_of_the_true_model_reduced(lab5k):
    setup, ds, res = lab5k
    est, _ = ds.split(0.7)
    starts = [e.n_samples for e in est.experiments]
    ref, _ = weighted_balanced_reduction(discretize(true_plant(setup), ds.dt), 36,
                                         excitation_weight(ds.band_hz, ds.rate_hz, 7, 8))
    ref_fit = np.median(validate_model(ref, ds, starts)["fit"])
    fit = np.median(res.validation["fit"])
    assert res.model.dt == pytest.approx(1 / 5000) and res.model.nstates == 36
    assert fit >= ref_fit - 2.0, (fit, ref_fit)
    assert np.abs(np.linalg.eigvals(np.asarray(res.model.A))).max() < 1


@pytest.mark.slow
def test_5khz_resonances_below_band_edge_within_2_percent(lab5k):
    setup, _, res = lab5k
    f_true, _ = resonances(true_plant(setup), fmax=600.0)
    err = np.array([r["error_pct"] for r in compare_resonances(res.model, f_true, fmax=600.0)])
    assert np.all(np.abs(err) < 2.0), err
