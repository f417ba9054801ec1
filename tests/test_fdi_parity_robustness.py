"""Parity relations under non-ideal conditions (Chapter II, Figures 2-10 and 2-11).

Reading of Figure 2-10 ("noise having an RMS signal to noise ratio of 99.5 percent",
"very large noise levels"): on each sensor, white Gaussian noise sampled at the FDI rate
(5 kHz) whose RMS is 0.995 times the RMS of that sensor's noise-free signal in the
Figure 2-10 scenario (unit step faults on actuator 1 at 1 s and actuator 2 at 2 s,
3-s run, no disturbance). The noise reaches the FDI filters only (not the controller).
Thresholds are not hand-picked: they are calibrated on 30 fault-free noisy runs for a
5 % probability of a false alarm per 3-s run (:func:`ftavc.evaluation.calibrate_thresholds`).

Model mismatch (Figure 2-11): the natural frequency of one beam mode is changed by 50 %
in the plant (one entry of the modal A matrix, ``-w^2 -> -(1.5 w)^2``); the filters keep
the nominal model. Cross-talk ratio = peak |r_2| / peak |r_1| after a unit step fault on
actuator 1 (no disturbance, so only the fault and the mismatch act).
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from ftavc.controllers import ControllerLibrary, output_feedback, state_weight, static_controller
from ftavc.evaluation import calibrate_thresholds, detection_performance
from ftavc.fdi import design_parity
from ftavc.fdi.parity import fault_loop, simulate_lti
from ftavc.models import preset

DT = 2e-4


@pytest.fixture(scope="module")
def setup():
    beam = preset("m1", n_modes=3)
    P = beam.statespace()
    K = ControllerLibrary(P, monitored=(0, 1))["none"]  # Levine-Athans SOF, issue 3
    return beam, P, K


def _mismatched(beam, mode: int, factor: float = 1.5) -> control.StateSpace:
    Pm = beam.modal_statespace()
    A = np.array(Pm.A)
    n = beam.n_modes
    A[n + mode, mode] *= factor**2  # one entry: natural frequency x factor
    return control.ss(A, Pm.B, Pm.C, Pm.D, inputs=Pm.input_labels, outputs=Pm.output_labels)


@pytest.mark.parametrize("config", ["default", "second_order"])
@pytest.mark.parametrize("controller", ["library", "sof_X0_identity"])
def test_noise_figure_2_10_still_isolates(setup, config, controller):
    _, P, K = setup
    if controller == "sof_X0_identity":
        # Levine-Athans with X0 = I (gain ~0.22, lightly damped loop): larger sensor
        # signals, hence (by the 99.5 % reading) larger noise
        K = static_controller(output_feedback(P, state_weight(P, Ws=1.0), R=1.0).gain)
    kw = {} if config == "default" else {"order": 2, "washout_time_constant": 0.5}
    g = design_parity(P, [0, 1], **kw)
    L = control.c2d(fault_loop(P, K, g.monitor), DT)
    t = np.arange(0, 3.0, DT)
    N = t.size
    p = np.zeros((N, 3))
    p[t >= 1, 0] = 1.0
    p[t >= 2, 1] = 1.0
    active = np.zeros((N, 2), bool)
    active[t >= 1, 0] = True
    active[t >= 2, 1] = True
    out = simulate_lti(L, t, np.column_stack([np.zeros(N), p, np.zeros((N, 3))]))
    y, r_clean = out[:, :3], out[:, 6:]
    rms = 0.995 * np.sqrt(np.mean(y**2, axis=0))

    def noise_response(seeds):
        n = np.stack([np.random.default_rng(s).standard_normal((N, 3)) * rms for s in seeds])
        U = np.concatenate([np.zeros((len(seeds), N, 4)), n], axis=2)
        return simulate_lti(L, t, U)[:, :, 6:]  # linear: add to the clean residual

    cal = calibrate_thresholds(noise_response(range(1000, 1030)), DT,
                               false_alarm_probability=0.05, n_bootstrap=0,
                               fault_names=g.fault_names)
    rn = noise_response(range(20))
    # the noise is "very large": its residual std is a sizeable fraction of the fault's
    assert np.std(rn[:, : int(1 / DT)], axis=(0, 1)).max() > 0.03
    runs = [(t, r_clean + rn[i], active) for i in range(20)]
    perf = detection_performance(runs, cal, isolation_window=0.5)
    assert perf.n_events.tolist() == [20, 20]
    assert perf.probability_of_detection.tolist() == [1.0, 1.0]
    assert perf.isolation_rate.tolist() == [1.0, 1.0]
    assert perf.false_alarms.sum() == 0
    peak = r_clean.max(axis=0)
    if config == "second_order" or controller == "library":
        # robust: both thresholds well below the noise-free residual peak
        assert np.all(cal.thresholds < 0.7 * peak)
    else:
        # first-order target: u1 has margin, but the u2 threshold for a 5 % false-alarm
        # probability lies ABOVE the noise-free peak (~1.0 vs 0.85): u2 is detected only
        # with the help of the noise -- not robust (reported in docs/parity.md)
        assert cal.thresholds[0] < 0.9 * peak[0]
        assert cal.thresholds[1] > peak[1]
    # delays: the rise of Z through thresholds of ~0.15..1.0 fault units
    assert np.all(perf.median_delay < 0.1) and np.all(perf.p95_delay < 0.2)


def test_washout_bounds_the_noise_random_walk(setup):
    """Marginal design: residual noise grows like sqrt(t) (integrated noise); washout: bounded."""
    _, P, _ = setup
    dt = 1e-3
    t = np.arange(0, 40.0, dt)
    n = np.stack([np.random.default_rng(s).standard_normal((t.size, 3)) * 3e-3
                  for s in range(8)])
    stds = {}
    for policy in ("washout", "marginal"):
        g = design_parity(P, [0, 1], dc_zeros=policy)
        W = control.c2d(g.generator, dt)
        r = simulate_lti(W, t, n)
        stds[policy] = [np.std(r[:, int(a / dt):int(b / dt)]) for a, b in ((4, 6), (36, 40))]
    w0, w1 = stds["washout"]
    m0, m1 = stds["marginal"]
    assert w1 / w0 < 1.3
    assert m1 / m0 > 2.0  # ~sqrt(38/5) = 2.8 for a random walk


def _crosstalk(plant_true, K, monitor) -> float:
    t = np.arange(0, 3.0, DT)
    p = np.zeros((t.size, 3))
    p[t >= 1, 0] = 1.0
    r = simulate_lti(fault_loop(plant_true, K, monitor), t,
                     np.column_stack([np.zeros(t.size), p, np.zeros((t.size, 3))]))[:, 6:]
    return float(np.max(np.abs(r[:, 1])) / np.max(np.abs(r[:, 0])))


def _crosstalk_reference(plant_true, K, monitor) -> float:
    """The same ratio from an independent interconnection and simulator: python-control's
    ``interconnect`` (summing junctions for the actuator faults) discretised by
    ``control.c2d`` and run by ``control.forced_response``."""
    n_u = K.noutputs
    Pn = control.ss(plant_true.A, plant_true.B, plant_true.C, plant_true.D,
                    inputs=["d"] + [f"ua{i + 1}" for i in range(n_u)],
                    outputs=list(plant_true.output_labels), name="P")
    Kn = control.ss(K.A, K.B, K.C, K.D, inputs=list(K.input_labels),
                    outputs=list(K.output_labels), name="K")
    Mn = control.ss(monitor.A, monitor.B, monitor.C, monitor.D,
                    inputs=list(monitor.input_labels), outputs=["f1", "f2"], name="M")
    sums = [control.summing_junction(inputs=[f"u{i + 1}", f"p{i + 1}"], output=f"ua{i + 1}",
                                     name=f"s{i + 1}") for i in range(n_u)]
    cl = control.interconnect([Pn, Kn, Mn, *sums],
                              inplist=["d"] + [f"p{i + 1}" for i in range(n_u)],
                              outlist=["f1", "f2"])
    t = np.arange(0, 3.0, DT)
    u = np.zeros((1 + n_u, t.size))
    u[1, t >= 1] = 1.0
    r = control.forced_response(control.c2d(cl, DT), t, u).outputs
    return float(np.max(np.abs(r[1])) / np.max(np.abs(r[0])))


def test_mismatch_figure_2_11_parity_vs_beard_jones(setup):
    """Figure 2-11: cross-talk of a unit actuator-1 fault into the u2 residual when one
    mode's frequency is 50 % off. Each ratio is computed twice (ftavc's fault loop +
    ZOH simulator, python-control's interconnect + forced_response) and must agree; the
    findings are then stated as comparisons, not as the implementation's own numbers."""
    from ftavc.fdi import design_beard_jones

    beam, P, K = setup
    par = design_parity(P, [0, 1])
    bj = design_beard_jones(P, faults=[0, 1])
    # nominal plant: both isolate exactly (structural: the residual directions decouple)
    assert _crosstalk(P, K, par.monitor) < 1e-6
    assert _crosstalk(P, K, bj.monitor) < 1e-6
    ratios = {}
    for mode in range(3):
        Pt = _mismatched(beam, mode)
        ratios[mode] = (_crosstalk(Pt, K, par.monitor), _crosstalk(Pt, K, bj.monitor))
        ref = (_crosstalk_reference(Pt, K, par.monitor), _crosstalk_reference(Pt, K, bj.monitor))
        assert ratios[mode] == pytest.approx(ref, rel=1e-6), mode
        # the mismatch really breaks the isolation (the test could not pass on a nominal plant)
        assert min(ratios[mode]) > 1e-3
    # Fundamental mode 50 % stiffer (the a-priori case): the dissertation's finding is
    # reproduced -- the parity u2 residual responds markedly more than Beard-Jones'.
    rp, rb = ratios[0]
    assert rp > 2.5 * rb
    # DEVIATION from the dissertation: for modes 2 and 3 it is the other way round
    # (docs/parity.md; the study m1-parity-vs-bj declares it).
    for mode in (1, 2):
        rp, rb = ratios[mode]
        assert rp < rb
