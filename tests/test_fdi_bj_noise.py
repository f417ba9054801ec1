"""Beard-Jones filters under sensor noise on the identified (virtual-lab) model.

The single mu-augmented filter of the identified 36-state model reads each fault state
through its small feed-through column d_i (|d_i| ~ 0.05 on the full model, ~0.005 on the
quick one): its noise gain is so large that 1 % sensor noise hides an unplugged actuator.
The dedicated bank (filter i designed on the other faults, residual projected off their
output directions) keeps the exact isolation and is ~2 orders of magnitude better in SNR.
See docs/notes/bj-noise.md for the numbers on the full model and the m3 study.
"""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg as sla

from ftavc.controllers import ControllerLibrary
from ftavc.exceptions import DetectabilityError, ModelError
from ftavc.fdi import DedicatedFilterBank, design_beard_jones, design_dedicated_bank
from ftavc.models import preset
from ftavc.simulation import Disconnect, Disturbance, SensorNoise, Simulator
from ftavc.supervisor import Conditioning, Supervisor
from ftavc.sysid import virtual_lab_model

NOISE = 0.01  # 1 % of each sensor's RMS


@pytest.fixture(scope="module")
def lab():
    model, _plant, _ = virtual_lab_model(pairs=(0, 2, 4), order=36, seed=0, quick=True)
    lib = ControllerLibrary(model, (0, 1), "h2", noise=0.1)
    return model, {m: lib[m] for m in lib}


def _yrms(model, lib) -> np.ndarray:
    dist = Disturbance(rms=1.0, band=(0.0, 600.0))
    res = Simulator(model, lib, None, None).run(1.0, disturbance=dist, seed=3)
    return np.sqrt(np.mean(res.y[int(0.2 / model.dt):] ** 2, axis=0))


def _h2(A, B, C, D) -> np.ndarray:
    X = sla.solve_discrete_lyapunov(A, B @ B.T)
    return np.sqrt(np.maximum(np.diag(C @ X @ C.T + D @ D.T), 0.0))


def _snr_per_fault(model, mon, sigma) -> tuple[np.ndarray, np.ndarray]:
    """(H2 from unit white fault i to output i) / (H2 from the sensor noise to output i),
    and the worst cross ratio (fault j on output i, j != i, relative to fault i)."""
    yc = [mon.input_labels.index(lab) for lab in model.output_labels]
    A, By, C, Dy = (np.asarray(x, float) for x in (mon.A, mon.B[:, yc], mon.C, mon.D[:, yc]))
    noise = _h2(A, By * sigma[None, :], C, Dy * sigma[None, :])
    iu = [model.input_labels.index(f"u{i + 1}") for i in range(2)]
    Ap, Cp = np.asarray(model.A), np.asarray(model.C)
    n0 = Ap.shape[0]
    Ab = np.block([[Ap, np.zeros((n0, A.shape[0]))], [By @ Cp, A]])
    Cb = np.hstack([Dy @ Cp, C])
    G = np.zeros((C.shape[0], 2))
    for j, col in enumerate(iu):
        b, d = np.asarray(model.B)[:, col], np.asarray(model.D)[:, col]
        G[:, j] = _h2(Ab, np.concatenate([b, By @ d])[:, None], Cb, (Dy @ d)[:, None])
    own = np.diag(G)
    cross = max(G[0, 1] / G[0, 0], G[1, 0] / G[1, 1])
    return own / noise, np.array([cross])


def test_single_filter_noise_dominates_bank_does_not(lab):
    model, lib = lab
    sigma = NOISE * _yrms(model, lib)
    single = design_beard_jones(model, [0, 1], [0.5, 0.45])
    assert single.info["augmented_faults"] == ["u1", "u2"]
    snr_single, _ = _snr_per_fault(model, single.monitor, sigma)
    bank = design_dedicated_bank(model, [0, 1], [0.5, 0.45], noise_rms=sigma)
    snr_bank, cross_bank = _snr_per_fault(model, bank.monitor, sigma)
    # the measured mechanism: mu_hat is noise-dominated (SNR < 1 for a white unit fault),
    # the bank has two orders of magnitude more (and the same exact isolation)
    assert np.all(snr_single < 1.0), snr_single
    assert np.all(snr_bank > 30.0), snr_bank
    assert np.all(snr_bank > 100 * snr_single)
    # (the single filter's cross H2 is not computable here: its gain, ~1e7 on the quick
    # model, cancels in the plant + filter series only to round-off times that gain)
    assert cross_bank[0] < 1e-6
    # the bank's own bookkeeping agrees with the independent computation
    np.testing.assert_allclose(bank.snr, snr_bank, rtol=1e-4)
    assert bank.info["cross_h2_max_ratio"] < 1e-6


def test_bank_structure(lab):
    model, _ = lab
    bank = design_dedicated_bank(model, ["u1", "u2"])
    assert isinstance(bank, DedicatedFilterBank)
    assert bank.fault_names == ["u1", "u2"]
    assert bank.monitor.output_labels == ["f1", "f2"]
    assert bank.monitor.input_labels == design_beard_jones(model, [0, 1]).monitor.input_labels
    assert bank.info["max_filter_eigenvalue"] < 1.0
    for i, bj in enumerate(bank.filters):
        assert bj.info["invariance_residual"] < 1e-9
        # p_i is orthogonal to the other fault's output direction and has unit length
        CF = np.asarray(bj.design_model.C) @ bj.fault_directions
        assert np.linalg.norm(bank.projections[i] @ CF) < 1e-10 * np.linalg.norm(CF)
        assert abs(np.linalg.norm(bank.projections[i]) - 1.0) < 1e-12
    # Delta of the confined faults does not change f_i (unobservable in the projection)
    other = design_dedicated_bank(model, ["u1", "u2"], [0.9, 0.8])
    np.testing.assert_allclose(other.noise_h2, bank.noise_h2, rtol=1e-4)
    np.testing.assert_allclose(other.fault_h2, bank.fault_h2, rtol=1e-4)
    assert bank.summary()["type"] == "beard_jones_dedicated"
    assert "DedicatedFilterBank" in repr(bank)


def test_bank_errors():
    P = preset("m1", n_modes=3).statespace()
    with pytest.raises(ModelError):
        design_dedicated_bank(P, [0])
    with pytest.raises(DetectabilityError):
        design_dedicated_bank(P, [0, 1, 2, "y1"])  # 4 faults, 3 outputs: nothing left
    with pytest.raises(ModelError):
        design_dedicated_bank(P, [0, 1], noise_rms=[-1.0, 1.0, 1.0])
    # continuous strain-rate beam: marginal fixed eigenvalues at s = 0 -> no finite H2 norm,
    # the bank is still built (projection from the first Markov parameter) and decouples
    bank = design_dedicated_bank(P, [0, 1, 2])
    assert bank.monitor.output_labels == ["f1", "f2", "f3"]
    assert np.all(np.isinf(bank.noise_h2)) and bank.info["cross_h2_max_ratio"] is None
    for i, bj in enumerate(bank.filters):
        CF = np.asarray(bj.design_model.C) @ bj.fault_directions
        assert np.linalg.norm(bank.projections[i] @ CF) < 1e-10 * np.linalg.norm(CF)
    # a step on actuator j (applied, not commanded) shows on f_j only (lsim accuracy ~1e-5)
    plant_u = control.ss(P.A, P.B, P.C, P.D)
    iy = [bank.monitor.input_labels.index(lab) for lab in P.output_labels]
    mon_y = control.ss(bank.monitor.A, np.asarray(bank.monitor.B)[:, iy], bank.monitor.C,
                       np.asarray(bank.monitor.D)[:, iy])
    t = np.linspace(0.0, 0.2, 2001)
    for j in range(3):
        col = P.input_labels.index(f"u{j + 1}")
        y = control.forced_response(plant_u[:, col], t, np.ones_like(t)).outputs
        f = np.asarray(control.forced_response(mon_y, t, np.atleast_2d(y)).outputs)
        own = np.max(np.abs(f[j]))
        assert own > 0
        for i in range(3):
            if i != j:
                assert np.max(np.abs(f[i])) < 1e-3 * own, (i, j)


def test_unplugged_actuators_isolated_with_1pct_noise(lab):
    """End to end through ftavc.simulation: m3's set-up (identified model as the plant, H2
    library, latch policy), with the studies' one threshold rule: thresholds for one false
    alarm per hour from fault-free runs with seeds independent of the faulty run's."""
    from ftavc.evaluation import calibrate_thresholds

    model, lib = lab
    sigma = NOISE * _yrms(model, lib)
    bank = design_dedicated_bank(model, [0, 1])
    dist = Disturbance(rms=1.0, band=(0.0, 600.0))
    noise = SensorNoise(rms=sigma)
    faults = [Disconnect(actuator=0, start=1.0), Disconnect(actuator=1, start=2.0)]

    def sup(thr):
        return Supervisor(threshold=thr, hysteresis=0.5, debounce=0.01, policy="latch",
                          conditioning=Conditioning(dc_block_hz=0.1, lowpass_hz=200.0,
                                                    rms_time=0.02),
                          actuators=[0, 1], fault_names=["u1", "u2"])

    def thresholds(monitor):
        runs = [Simulator(model, lib, monitor, sup(1e30)).run(
            3.0, disturbance=dist, sensor_noise=noise, seed=7919 + i).residual
            for i in range(4)]
        return calibrate_thresholds(np.stack(runs), model.dt, false_alarm_rate_per_hour=1.0,
                                    window=0.1, settle=0.2, n_bootstrap=0).thresholds

    thr = thresholds(bank)
    res = Simulator(model, lib, bank, sup(thr)).run(3.0, faults, disturbance=dist,
                                                     sensor_noise=noise, seed=0)
    assert res.mode_sequence() == ["none", "u1", "u1+u2"]
    assert res.false_alarms() == []
    t_switch = res.t[np.flatnonzero(np.diff(res.mode) != 0) + 1]
    assert t_switch.size == 2
    assert 1.0 < t_switch[0] < 1.05 and 2.0 < t_switch[1] < 2.05, t_switch
    # the declaration is the residual's own crossing: before the switch, the unplugged
    # actuator's residual exceeds its threshold (property of the run, not a pinned number)
    for j, t0 in enumerate((1.0, 2.0)):
        on = (res.t > t0) & (res.t < t_switch[j])
        assert np.max(res.residual[on, j]) > thr[j], j
    # the single mu-augmented filter in the same set-up, same rule: the unplugged
    # actuator's residual stays below its threshold in the first 50 ms, and the run does
    # not isolate the faults (m3's declared deviation)
    single = design_beard_jones(model, [0, 1], [0.5, 0.45])
    thr1 = thresholds(single)
    res1 = Simulator(model, lib, single, sup(thr1)).run(3.0, faults, disturbance=dist,
                                                         sensor_noise=noise, seed=0)
    on = (res1.t > 1.0) & (res1.t < 1.05)
    assert np.max(res1.residual[on, 0]) < thr1[0]
    assert res1.mode_sequence() != ["none", "u1", "u1+u2"]
