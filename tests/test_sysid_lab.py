"""Virtual laboratory, lifted simulation, weighted reduction and H1 estimates."""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg as sla
import scipy.signal as sig

from ftavc.exceptions import ModelError
from ftavc.models import balanced_reduction, discretize, frequency_response, input_indices
from ftavc.sysid import (
    LabSetup,
    excitation_weight,
    fit_percent,
    h1_estimate,
    resonances,
    run_experiment,
    simulate,
    true_plant,
    vaf,
    weighted_balanced_reduction,
)


@pytest.fixture(scope="module")
def plant_d():
    return discretize(true_plant(), 1 / 2500)


def test_lifted_simulation_equals_recursion(plant_d):
    u = np.random.default_rng(0).standard_normal((1000, 7))
    x0 = np.random.default_rng(1).standard_normal(plant_d.nstates) * 1e-3
    y1 = simulate(plant_d, u, x0)
    y2 = simulate(plant_d, u, x0, method="loop")
    t, y3 = control.forced_response(plant_d, U=u.T, X0=x0)
    scale = np.abs(y2).max()
    assert np.abs(y1 - y2).max() < 1e-12 * scale
    assert np.abs(y1 - y3.T).max() < 1e-10 * scale


def test_lab_is_exact_zoh_seeded_and_noise_is_one_percent(plant_d):
    clean = run_experiment(seed=7, duration=1.0, noise=0.0, inputs=["d", "u3"])
    noisy = run_experiment(seed=7, duration=1.0, inputs=["d", "u3"])
    again = run_experiment(seed=7, duration=1.0, inputs=["d", "u3"])
    assert clean.rate_hz == 2500.0 and clean.input_labels[0] == "d"
    for c, n, a in zip(clean.experiments, noisy.experiments, again.experiments):
        np.testing.assert_array_equal(n.y, a.y)  # same seed -> bit-identical
        np.testing.assert_array_equal(c.u, n.u)
        # only the excited input is non-zero, 1 V RMS
        j = clean.input_labels.index(c.excited)
        assert np.allclose(np.delete(c.u, j, axis=1), 0.0)
        assert np.sqrt(np.mean(c.u[:, j] ** 2)) == pytest.approx(1.0, rel=1e-12)
        rms = np.sqrt(np.mean(c.y**2, axis=0))
        np.testing.assert_allclose(np.sqrt(np.mean((n.y - c.y) ** 2, axis=0)), 0.01 * rms,
                                   rtol=1e-10)
    # noise-free output = exact ZOH model of beam + anti-aliasing (record starting at rest)
    rest = run_experiment(seed=7, duration=0.5, noise=0.0, inputs=["u3"],
                          setup=LabSetup(settle_s=0.0))
    e = rest.experiments[0]
    _, y = control.forced_response(plant_d, U=e.u.T)
    assert np.abs(y.T - e.y).max() < 1e-10 * np.abs(e.y).max()


def test_excitation_is_band_limited():
    ds = run_experiment(seed=1, duration=4.0, inputs=["u1"], noise=0.0)
    f, P = sig.welch(ds.experiments[0].u[:, 1], fs=ds.rate_hz, nperseg=2048)
    inband = P[(f > 10) & (f < 500)].mean()
    assert P[f > 800].max() < 1e-3 * inband  # 8th-order Butterworth at 600 Hz: -28 dB
    assert P[f > 1000].max() < 1e-6 * inband
    assert ds.band_hz == (0.0, 600.0)


def test_unweighted_reduction_matches_slicot(plant_d):
    sub = control.ss(plant_d.A, np.asarray(plant_d.B)[:, :2], np.asarray(plant_d.C)[:2],
                     np.asarray(plant_d.D)[:2, :2], plant_d.dt)
    ours, info = weighted_balanced_reduction(sub, 20)
    # SLICOT AB09AD on the diagonally scaled model (the raw model has |C| ~ 1e14, on which
    # AB09AD's Hankel singular values are ~1 % off; they are similarity invariants)
    _, (sc, _) = sla.matrix_balance(np.asarray(sub.A), permute=False, separate=True)
    T = np.diag(sc)
    Ti = np.diag(1 / sc)
    scaled = control.ss(Ti @ np.asarray(sub.A) @ T, Ti @ np.asarray(sub.B),
                        np.asarray(sub.C) @ T, sub.D, sub.dt)
    ref, hsv = balanced_reduction(scaled, 20)
    np.testing.assert_allclose(info["hsv"][:20], hsv[:20], rtol=1e-6)
    f = np.linspace(5, 1200, 300)
    H1, H2 = frequency_response(ours, f), frequency_response(ref, f)
    assert np.abs(H1 - H2).max() < 1e-6 * np.abs(H2).max()


def test_weighted_reduction_of_true_model_keeps_the_band(plant_d):
    W = excitation_weight((0.0, 600.0), 2500.0, plant_d.ninputs)
    red, info = weighted_balanced_reduction(plant_d, 36, W)
    assert info["stable"] and info["weighted"]
    f = np.linspace(80, 580, 400)
    d = input_indices(plant_d, "d")
    Ht = frequency_response(plant_d, f, inputs=d)
    Hr = frequency_response(red, f, inputs=d)
    rel = np.linalg.norm(Hr - Ht, axis=0) / np.linalg.norm(Ht, axis=0)
    assert rel.max() < 0.1
    fr, _ = resonances(red, fmax=600)
    for ft in [104.2, 162.8, 234.6, 319.3, 417.2, 528.3]:
        assert np.min(np.abs(fr - ft)) / ft < 0.01
    with pytest.raises(ModelError, match="stable"):
        weighted_balanced_reduction(control.ss([[1.01]], [[1.0]], [[1.0]], [[0.0]], 1.0), 1)


def test_h1_estimate_recovers_frf_and_fit_metrics():
    ds = run_experiment(seed=2, duration=8.0, inputs=["d"], noise=0.01)
    f, H, coh = h1_estimate(ds.experiments[0], 0, ds.rate_hz, nperseg=2048)
    sysd = discretize(true_plant(), ds.dt)
    sel = (f > 80) & (f < 550)
    Ht = frequency_response(sysd, f[sel], inputs=[0])[:, :, 0]
    assert np.median(coh[sel]) > 0.98
    rel = np.abs(H[sel] - Ht) / np.abs(Ht)
    assert np.median(rel) < 0.05
    y = np.random.default_rng(0).standard_normal((100, 2))
    assert np.allclose(fit_percent(y, y), 100) and np.allclose(vaf(y, y), 100)
    assert np.allclose(fit_percent(y, np.zeros_like(y) + y.mean(0)), 0)
