"""Any excitation: MIMO H1, multisine / chirp, mode search and figures with simultaneous inputs."""

from __future__ import annotations

import control
import numpy as np
import pytest

from ftavc.exceptions import ModelError
from ftavc.models import discretize, frequency_response
from ftavc.sysid import (
    Dataset,
    Experiment,
    LabSetup,
    chirp,
    find_modes,
    frf_figure,
    h1_estimate,
    h1_mimo,
    multisine,
    run_experiment,
    simulate,
)


def _plant(rate=2000.0):
    s = control.tf([0, 0, 4e4], [1, 20, 4e5])  # 100 Hz, zeta ~ 0.016
    s2 = control.tf([0, 300.0, 0], [1, 40, 4e6])  # 318 Hz
    G = control.append(control.tf2ss(s), control.tf2ss(s2))  # 2 in, 2 out, decoupled
    M = np.array([[1.0, 0.5], [-0.3, 1.0], [0.2, 0.7]])  # mix into 3 outputs
    sys = control.ss(G.A, G.B @ np.array([[1.0, 0.4], [0.6, 1.0]]), M @ np.asarray(G.C),
                     np.zeros((3, 2)))
    return discretize(sys, 1 / rate)


def test_mimo_h1_recovers_every_path_with_simultaneous_inputs():
    sysd = _plant()
    rng = np.random.default_rng(0)
    u = rng.standard_normal((200_000, 2))
    y = simulate(sysd, u)
    f, H, coh, used = h1_mimo(Experiment(u, y, "all"), 2000.0, nperseg=8192)
    assert used == [0, 1] and H.shape == (f.size, 3, 2)
    sel = (f > 20) & (f < 600)
    ref = frequency_response(sysd, f[sel])  # (nf, ny, nu), independent of the estimate
    err = np.abs(H[sel] - ref) / np.abs(ref).max(axis=0)
    assert err.max() < 0.05, err.max()
    assert np.nanmin(coh[sel]) > 0.95


def test_mimo_h1_with_one_input_is_the_single_input_h1():
    sysd = _plant()
    rng = np.random.default_rng(1)
    u = np.zeros((40_000, 2))
    u[:, 1] = rng.standard_normal(40_000)
    e = Experiment(u, simulate(sysd, u), "u2")
    f, H, coh, _ = h1_mimo(e, 2000.0, nperseg=512)
    f1, H1, c1 = h1_estimate(e, 1, 2000.0, nperseg=512)
    np.testing.assert_allclose(H[1:, :, 0], H1[1:], rtol=1e-9)
    np.testing.assert_allclose(coh[1:], c1[1:], rtol=1e-9)


def test_fully_coherent_inputs_are_refused():
    rng = np.random.default_rng(2)
    x = rng.standard_normal(8192)
    u = np.column_stack([x, 2 * x])
    with pytest.raises(ModelError, match="fully coherent"):
        h1_mimo(Experiment(u, u[:, :1].copy(), "all"), 1000.0, nperseg=256)


def test_multisine_is_flat_in_band_and_empty_outside():
    rng = np.random.default_rng(3)
    x = multisine(rng, 4000, 1000.0, 200.0, 2.0, 1.0)
    assert np.sqrt(np.mean(x**2)) == pytest.approx(1.0)
    X = np.abs(np.fft.rfft(x[:2000]))
    f = np.fft.rfftfreq(2000, 1e-3)
    inband = X[(f > 0) & (f <= 200)]
    assert inband.min() > 0.999 * inband.max()
    assert X[f > 201].max() < 1e-9 * inband.max()
    np.testing.assert_allclose(x[:2000], x[2000:], atol=1e-12)  # periodic


def test_chirp_sweeps_the_band():
    x = chirp(8000, 2000.0, 5.0, 400.0, 4.0, 1.0)
    f, S = __import__("scipy.signal", fromlist=["welch"]).welch(x, fs=2000.0, nperseg=1024)
    power_in = S[(f >= 5) & (f <= 400)].sum() / S.sum()
    assert power_in > 0.97


def test_chirp_cannot_be_simultaneous():
    with pytest.raises(ModelError, match="rank one"):
        run_experiment(duration=1.0, setup=LabSetup(excitation="chirp"), simultaneous=True)


@pytest.fixture(scope="module")
def simultaneous():
    return run_experiment(seed=2, duration=30.0, simultaneous=True)


def test_lab_simultaneous_record(simultaneous):
    ds = simultaneous
    assert len(ds.experiments) == 1 and ds.experiments[0].excited == "all"
    assert np.all(np.std(ds.experiments[0].u, axis=0) > 0.9)
    c = np.corrcoef(ds.experiments[0].u.T)
    assert np.abs(c - np.eye(7)).max() < 0.05  # independent signals


def test_low_band_modes_found_with_simultaneous_excitation(simultaneous):
    # MIMO H1 needs >= 2 averages per input, so its lines are coarser than one-at-a-time
    # (0.35 Hz here): 26 and 58.6 Hz within 2 %, the 6.5 Hz mode (40-80 dB below the band
    # peak) within 5 % on a 30 s record (measured: -0.5..-2.8 % on 60 s over 7 seeds)
    modes = find_modes(simultaneous, (3.0, 70.0))
    f = [m["f_hz"] for m in modes]
    for ft, tol in ((6.508, 0.05), (26.04, 0.02), (58.6, 0.02)):
        assert min(abs(x / ft - 1) for x in f) < tol, f


def test_frf_figure_with_all_inputs_excited_log_axis(tmp_path, simultaneous):
    # the issue: "no experiment excites 'd'" after the fit
    paths = frf_figure(simultaneous, {}, "d", "y1", tmp_path / "frf")
    assert {p.suffix for p in paths} == {".png", ".svg"}
    svg = (tmp_path / "frf.svg").read_text()
    assert "10^{1}" in svg or "10^{2}" in svg  # log-axis tick labels
    with pytest.raises(ModelError, match="no input 'q'"):
        frf_figure(simultaneous, {}, "q", "y1", tmp_path / "x")


def test_multisine_lab_dataset_is_identified(tmp_path):
    from ftavc.sysid import identify

    ds = run_experiment(seed=4, duration=8.0, setup=LabSetup(excitation="multisine"),
                        simultaneous=True)
    assert ds.meta["excitation_kind"] == "multisine"
    res = identify(ds, order=36, arx_orders=(10,), low_band=None)
    assert np.median(res.validation["fit"]) > 90.0
    u0 = Dataset(ds.experiments, ds.rate_hz, ds.input_labels, ds.output_labels)
    assert u0.band_hz is None  # identify estimates the band of a plain recording
