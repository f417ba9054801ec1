"""Must-show scenarios of issue 6: the fault-tolerant loop with a Beard-Jones filter.

Controller library: Levine-Athans static output feedback per fault mode (issue 3's
``output_feedback``; all sensors -> all actuators, zero rows for removed actuators).
"""

from functools import cache

import numpy as np
import pytest

from ftavc.fdi import design_beard_jones
from ftavc.simulation import (
    AdditiveFault,
    Disconnect,
    Disturbance,
    SensorDropout,
    SensorNoise,
    Simulator,
)
from ftavc.supervisor import Conditioning, Probing, Supervisor, thresholds_from_nominal
from test_sim_helpers import beam, sof_library

DT = 2e-4
DIST = Disturbance(rms=2.0)
NOISE = SensorNoise(0.01)


def library(n_modes):
    """Levine-Athans SOF per fault mode (issue 3's ``output_feedback``, R = 0.1)."""
    return sof_library(n_modes, 0.1)


@cache
def loop(n_modes: int, policy: str, noise: bool = True, tuning: str = "step"):
    """tuning "step": default conditioning, BJ detection at 100 Hz (additive faults).
    "ac": disconnects, whose fault signal mu = -u_cmd is at the vibration frequencies:
    faster filter (300 Hz), wider low-pass (1 kHz) and a 2 Hz DC block, which lowers the
    noise floor (random walk of the s = 0 modes) at no cost for AC fault signals."""
    P = beam(n_modes)
    lib = library(n_modes)
    if tuning == "step":
        F = design_beard_jones(P, ["u1", "u2"], detection_hz=100.0)
        cond = Conditioning()
    else:
        F = design_beard_jones(P, ["u1", "u2"], detection_hz=300.0)
        cond = Conditioning(dc_block_hz=2.0, lowpass_hz=1000.0)
    if noise:
        # thresholds: 2.5 x the peak continuous residual of a 20 s nominal run (seed 100)
        cal = Simulator(P, lib, F, Supervisor(threshold=1e9, conditioning=cond), dt=DT).run(
            20.0, disturbance=DIST, sensor_noise=NOISE, seed=100)
        th = thresholds_from_nominal(cal.residual, margin=2.5, skip=int(1.0 / DT))
    else:
        # known disturbance, exact model, no noise: the nominal residual is ~1e-14, so
        # a calibration is meaningless; half the unit fault size
        th = 0.5
    sup = Supervisor(threshold=th, conditioning=cond, policy=policy,
                     probing=Probing(dwell=0.3, frequency_hz=25.0))
    return Simulator(P, lib, F, sup, dt=DT), F


def test_figure_3_5_twenty_modes_u1_then_u2():
    sim, F = loop(20, "follow")
    assert F.monitor.nstates == 40 and sim.plant.nstates == 40
    r = sim.run(1.0, [AdditiveFault(actuator=0, start=0.2), AdditiveFault(actuator=1, start=0.4)],
                disturbance=DIST, sensor_noise=NOISE, seed=1)
    assert r.mode_sequence() == ["none", "u1", "u1+u2"]
    assert r.n_switches == 2
    sw = r.switch_times
    assert 0.2 < sw[0] < 0.25 and 0.4 < sw[1] < 0.45
    ev = r.events()
    assert [e["isolated_as"] for e in ev] == ["u1", "u1+u2"]
    assert r.bounded and r.false_alarms() == []
    # the continuous residual settles at the fault size (unit step, fault units)
    assert r.residual[-1000:].mean(axis=0) == pytest.approx([1.0, 1.0], abs=0.25)


def test_same_scenario_and_seed_bit_identical():
    sim, _ = loop(20, "follow")
    kw = dict(disturbance=DIST, sensor_noise=NOISE, seed=5)
    f = [AdditiveFault(actuator=0, start=0.1)]
    a, b = sim.run(0.4, f, **kw), sim.run(0.4, f, **kw)
    for name in ("t", "y", "u_cmd", "u_applied", "residual_raw", "residual", "discrete",
                 "mode", "fault_active"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.summary() == b.summary()


def test_disconnect_with_probing_one_switch_per_event_and_recovery():
    sim, _ = loop(20, "probe", tuning="ac")
    faults = [Disconnect(actuator=0, start=2.0, stop=8.0), Disconnect(actuator=1, start=5.0,
                                                                      stop=14.0)]
    r = sim.run(20.0, faults, disturbance=DIST, sensor_noise=NOISE, seed=2)
    assert r.mode_sequence() == ["none", "u1", "u1+u2", "u2", "none"]
    assert r.n_switches == 4  # exactly one per fault event
    for e in r.events():
        assert e["delay"] < 0.05
        assert 0.3 <= e["clear_delay"] < 0.6  # clean dwell 0.3 s after reconnection
    assert r.false_alarms() == [] and r.bounded
    # the dither is commanded only on removed actuators, and the disconnected one drops it
    k = (r.t > 3.0) & (r.t < 4.9)
    assert np.all(r.u_applied[k, 0] == 0) and np.std(r.u_cmd[k, 0]) > 0


def test_disconnect_without_latching_chatters_and_latch_does_not_recover():
    P = beam(20)
    simf, _ = loop(20, "follow", tuning="ac")
    faults = [Disconnect(actuator=0, start=0.5)]
    r = simf.run(3.0, faults, disturbance=DIST, sensor_noise=NOISE, seed=3)
    assert r.n_switches > 4  # the pitfall: residual vanishes once u1 is not commanded
    b = simf.supervisor
    latch = Simulator(P, simf.controllers, simf._monitor_single,
                      Supervisor(threshold=b.threshold, policy="latch",
                                 conditioning=b.conditioning), dt=DT)
    r = latch.run(3.0, [Disconnect(actuator=0, start=0.5, stop=1.5)], disturbance=DIST,
                  sensor_noise=NOISE, seed=3)
    assert r.mode_sequence() == ["none", "u1"] and r.events()[0]["cleared_at"] is None


@pytest.mark.parametrize("tuning", ["step", "ac"])
def test_sixty_second_nominal_run_has_no_false_alarm(tuning):
    sim, _ = loop(20, "probe", tuning=tuning)
    r = sim.run(60.0, disturbance=DIST, sensor_noise=NOISE, seed=4)
    assert r.false_alarms() == [] and r.n_switches == 0
    assert r.residual[int(1 / DT):].max() < 0.75 * sim.bound.threshold_on.min()
    # the raw residual does wander (marginal fixed eigenvalues at s = 0): the DC block matters
    assert np.ptp(r.residual_raw, axis=0).max() > 2 * sim.bound.threshold_on.min()


def test_manuscript_1_on_off_sequence_three_modes():
    # Disturbance only, as in manuscript 1 (Figures 2-6, 2-9). With sensor noise the
    # 3-mode filter's double fixed eigenvalue at s = 0 lets the raw residual wander by
    # several fault units in 30 s (see docs/simulation.md); steps held for 25 s are then
    # beyond what a level test with a frozen baseline can follow.
    sim, F = loop(3, "follow", noise=False)
    faults = [AdditiveFault(actuator=0, start=0.5, stop=10.0),
              AdditiveFault(actuator=0, start=18.0, stop=20.0),
              AdditiveFault(actuator=1, magnitude=-1.0, start=1.0, stop=25.0)]
    r = sim.run(30.0, faults, disturbance=DIST, seed=6)
    assert r.mode_sequence() == ["none", "u1", "u1+u2", "u2", "u1+u2", "u2", "none"]
    want = [0.5, 1.0, 10.0, 18.0, 20.0, 25.0]
    lag = r.switch_times - want
    assert np.all(lag > 0)
    assert np.all(lag[[0, 1, 3]] < 0.05)  # detection
    # clearance: envelope decay to threshold_off (2 tau ln 4 = 55 ms) + clear_debounce 50 ms
    assert np.all(lag[[2, 4, 5]] < 0.15)
    assert r.false_alarms() == [] and r.bounded


def test_nan_sensor_samples_never_reach_the_actuators():
    sim, _ = loop(20, "probe")
    r = sim.run(0.6, [SensorDropout(sensor=0, value="nan", start=0.2, stop=0.3)],
                disturbance=DIST, sensor_noise=NOISE, seed=7)
    assert np.isnan(r.y[:, 0]).sum() == r.nonfinite_samples == 500
    assert np.all(np.isfinite(r.u_cmd)) and np.all(np.isfinite(r.u_applied))
    # after the dropout the loop recovers: finite, bounded signals (reference: the
    # measured signal before the dropout)
    after, before = r.t >= 0.3, r.t < 0.2
    assert np.all(np.isfinite(r.y[after]))
    assert np.max(np.abs(r.y[after])) < 10 * np.max(np.abs(r.y[before]))


def test_parity_observer_library_selected_by_fault_mode():
    from ftavc.fdi.parity import ObserverLibrary

    P = beam(20)
    lib = library(20)
    obs = ObserverLibrary(P, lib, faults=[0, 1])  # one closed-loop generator per mode
    cal = Simulator(P, lib, obs, Supervisor(threshold=1e9), dt=DT).run(
        10.0, disturbance=DIST, sensor_noise=NOISE, seed=100)
    th = thresholds_from_nominal(cal.residual, margin=2.5, skip=int(1.0 / DT))
    sim = Simulator(P, lib, obs, Supervisor(threshold=th, policy="latch"), dt=DT)
    r = sim.run(1.0, [AdditiveFault(actuator=0, start=0.2), AdditiveFault(actuator=1, start=0.4)],
                disturbance=DIST, sensor_noise=NOISE, seed=1)
    assert r.mode_sequence() == ["none", "u1", "u1+u2"]
    assert np.all(r.switch_times - [0.2, 0.4] > 0) and np.all(r.switch_times - [0.2, 0.4] < 0.1)
    assert r.bounded and r.false_alarms() == []
