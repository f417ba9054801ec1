"""Minimum dwell time between mode switches (``Supervisor(min_dwell=...)``)."""

from dataclasses import replace

import numpy as np
import pytest

from ftavc.analysis import SwitchedSystem, check_switching_stability
from ftavc.exceptions import ModelError
from ftavc.modes import FaultMode
from ftavc.runtime import FaultTolerantRuntime
from ftavc.simulation import AdditiveFault, SensorNoise, simulate
from ftavc.supervisor import Conditioning, Probing, Supervisor
from test_sim_helpers import discrete_bj_setup
from test_sim_helpers import scan_all as _scan

DT = 1e-3
NOCOND = Conditioning(dc_block_hz=None, lowpass_hz=None, rms_time=1e-9)
BOTH = FaultMode((0, 1))


def scan_all(sup, raw, chunk=None):
    return _scan(sup, raw, dt=DT, chunk=chunk)


def two_faults_1ms_apart(n=400):
    raw = np.zeros((n, 2))
    raw[10:, 0] = 3.0  # u1 at sample 10
    raw[11:, 1] = 3.0  # u2 one sample (1 ms) later
    return raw


# ------------------------------------------------------------------------ kernel
def test_kernel_two_faults_1ms_apart_switch_min_dwell_apart():
    raw = two_faults_1ms_apart()
    base = Supervisor(threshold=1.0, policy="latch", conditioning=NOCOND)
    _, b0, _, sw0 = scan_all(base, raw)
    # without a dwell: debounce 2 samples, switches 1 sample apart
    assert [(k, s.name) for k, s in sw0] == [(12, "u1"), (13, "u1+u2")]
    _, b, m, sw = scan_all(replace(base, min_dwell=0.03), raw)
    assert [(k, s.name) for k, s in sw] == [(12, "u1"), (42, "u1+u2")]
    # the discrete residual is still recorded when it changes; only the mode waits
    assert np.array_equal(b, b0)
    assert b[12, 1] == 1 and m[12] == FaultMode((0,)).code and m[41] == FaultMode((0,)).code
    assert m[42] == BOTH.code and m[-1] == BOTH.code
    # dwell that is not a multiple of dt rounds up: never shorter than min_dwell
    _, _, _, sw = scan_all(replace(base, min_dwell=0.0305), raw)
    assert sw[1][0] - sw[0][0] == 31


def test_kernel_pending_change_that_reverts_is_never_applied():
    raw = np.zeros((600, 2))
    raw[10:, 0] = 3.0  # real u1 fault
    raw[20:30, 1] = 3.0  # a 10 ms u2 transient inside the dwell
    sup = Supervisor(threshold=1.0, policy="follow", clear_debounce=0.005, conditioning=NOCOND)
    _, b, _, sw = scan_all(sup, raw)
    assert [s.name for _, s in sw] == ["u1", "u1+u2", "u1"]
    _, b, m, sw = scan_all(replace(sup, min_dwell=0.05), raw)
    assert [s.name for _, s in sw] == ["u1"]
    assert b[25, 1] == 1  # the transient was seen by the discrete residual
    assert np.all(m[12:] == FaultMode((0,)).code)


def test_kernel_dwell_state_carries_across_chunks():
    rng = np.random.default_rng(3)
    raw = 0.6 * rng.standard_normal((3000, 2))
    raw[500:, 0] += 3.0
    raw[503:1500, 1] += 3.0
    sup = Supervisor(threshold=1.0, policy="follow", clear_debounce=0.01, min_dwell=0.04,
                     conditioning=Conditioning(dc_block_hz=None, lowpass_hz=100.0,
                                               rms_time=0.005))
    ref = scan_all(sup, raw)
    assert len(ref[3]) >= 3
    gaps = np.diff([k for k, _ in ref[3]])
    assert gaps.min() >= 40
    for chunk in (1, 7, 16, 333):
        got = scan_all(sup, raw, chunk)
        assert got[3] == ref[3]
        for a, r in zip(got[:3], ref[:3]):
            assert np.array_equal(a, r)


def test_min_dwell_validation_and_default():
    assert Supervisor(threshold=1.0).min_dwell == 0.0
    with pytest.raises(ModelError, match="min_dwell"):
        Supervisor(threshold=1.0, min_dwell=-0.1)
    with pytest.raises(ModelError, match="min_dwell"):
        Supervisor(threshold=1.0, min_dwell=float("nan"))


# ------------------------------------------------------------------------ engine
def setup():
    return discrete_bj_setup(DT, 0.05)


FAULTS_1MS = [AdditiveFault(actuator=0, magnitude=1.0, start=0.3),
              AdditiveFault(actuator=1, magnitude=1.0, start=0.301)]


# pulses on both actuators, starts 1 ms apart, overlapping and re-occurring
PULSES = [AdditiveFault(actuator=0, start=0.3, stop=0.45),
          AdditiveFault(actuator=1, start=0.301, stop=0.6),
          AdditiveFault(actuator=0, start=0.62, stop=0.9),
          AdditiveFault(actuator=1, start=0.75, stop=0.78),
          AdditiveFault(actuator=1, start=1.1, stop=1.4)]


def _run(sup, faults, block=16, duration=1.0):
    P, F, lib = setup()
    return simulate(P, lib, F, sup, duration=duration, faults=faults, block=block,
                    sensor_noise=SensorNoise(rms=1e-3), seed=4)


def _same(r1, r2):
    for name in ("y", "u_cmd", "u_applied", "residual_raw", "residual", "discrete", "mode"):
        a, b = getattr(r1, name), getattr(r2, name)
        assert np.array_equal(a, b, equal_nan=True), name
    assert r1.switch_samples == r2.switch_samples


def test_zero_dwell_is_bit_identical_to_no_argument():
    sup = Supervisor(threshold=0.3, policy="follow", clear_debounce=0.01)
    r1 = _run(sup, PULSES, duration=1.5)
    r2 = _run(replace(sup, min_dwell=0.0), PULSES, duration=1.5)
    assert r1.n_switches >= 4
    _same(r1, r2)


def test_engine_two_faults_1ms_apart_switch_min_dwell_apart():
    sup = Supervisor(threshold=0.3, policy="latch")
    r0 = _run(sup, FAULTS_1MS)
    k0 = r0.switch_samples
    assert len(k0) == 2 and k0[1] - k0[0] < 10  # the scenario does switch twice fast
    dwell = 0.05
    r = _run(replace(sup, min_dwell=dwell), FAULTS_1MS)
    k = r.switch_samples
    assert len(k) == 2 and k[0] == k0[0]
    assert k[1] - k[0] == round(dwell / DT)  # the pending u2 is applied at once
    assert r.mode[-1] == BOTH.code and r.mode_names[r.mode[-1]] == "u1+u2"
    # discrete residual of u2 set as early as without the dwell
    assert np.argmax(r.discrete[:, 1]) == np.argmax(r0.discrete[:, 1])
    # lifted blocks and the recomputed tail do not depend on the block length
    for block in (1, 5, 64):
        rb = _run(replace(sup, min_dwell=dwell), FAULTS_1MS, block=block)
        assert rb.switch_samples == k
        assert np.array_equal(rb.mode, r.mode)
        assert np.allclose(rb.y, r.y, rtol=0, atol=1e-9 * np.abs(r.y).max())


@pytest.mark.parametrize("dwell", [0.02, 0.15])
def test_no_two_switches_closer_than_min_dwell(dwell):
    sup = Supervisor(threshold=0.3, policy="follow", clear_debounce=0.01)
    r0 = _run(sup, PULSES, duration=1.5)
    r = _run(replace(sup, min_dwell=dwell), PULSES, duration=1.5)
    assert r.n_switches >= 3
    assert np.diff(r.switch_samples).min() >= round(dwell / DT)
    assert np.diff(r0.switch_samples).min() < round(dwell / DT)  # binding in this scenario
    # the mode record agrees with the recorded switch samples
    changes = np.flatnonzero(np.diff(r.mode)) + 1
    assert changes.tolist() == [k for k in r.switch_samples if k < r.t.size]


@pytest.mark.parametrize("policy", ["latch", "probe"])
def test_runtime_reproduces_the_engine_with_min_dwell(policy):
    P, F, lib = setup()
    sup = Supervisor(threshold=0.3, policy=policy, min_dwell=0.04,
                     probing=Probing(amplitude=0.2, dwell=0.2))
    r = _run(sup, PULSES, duration=1.5)
    assert r.n_switches >= 2 and np.diff(r.switch_samples).min() >= 40
    rt = FaultTolerantRuntime(lib, F, sup)
    modes = np.zeros(r.t.size, dtype=int)
    u = np.zeros_like(r.u_cmd)
    for k in range(r.t.size):
        modes[k] = rt.mode.code
        u[k] = rt.step(r.y[k])
    assert np.array_equal(modes, r.mode)
    assert np.allclose(u, r.u_cmd, rtol=0, atol=1e-9 * np.abs(r.u_cmd).max())
    assert rt.n_switches == r.n_switches
    # reset clears the dwell: the same run again gives the same decisions
    rt.reset()
    modes2 = np.array([(rt.mode.code, rt.step(r.y[k]))[0] for k in range(r.t.size)])
    assert np.array_equal(modes2, r.mode)


# ------------------------------------------------------------------------ analysis
def test_switching_analysis_uses_the_enforced_dwell():
    # Liberzon's pair: no CQLF, guaranteed dwell bound tau* = 3.6 s
    A1 = np.array([[-0.1, 1.0], [-2.0, -0.1]])
    A2 = np.array([[-0.1, 2.0], [-1.0, -0.1]])
    S = SwitchedSystem.from_matrices([A1, A2])
    sup = Supervisor(threshold=1.0)
    rep = check_switching_stability(S, supervisor=sup, max_length=2)
    tau = rep.checks["c"].details["tau_seconds"]
    assert 0.002 < tau < 4.0
    assert rep.min_dwell == sup.debounce and rep.dwell_source == "supervisor.debounce"
    assert rep.verdict == "not proven" and "min_dwell" in rep.message
    rep = check_switching_stability(S, supervisor=replace(sup, min_dwell=4.0), max_length=2)
    assert rep.min_dwell == 4.0 and rep.dwell_source == "supervisor.min_dwell"
    assert rep.verdict == "proven"
    assert rep.summary()["dwell_source"] == "supervisor.min_dwell"
    assert "supervisor.min_dwell" in rep.report()
    # an explicit argument wins
    rep = check_switching_stability(S, min_dwell=0.5, supervisor=replace(sup, min_dwell=4.0),
                                    max_length=2)
    assert rep.min_dwell == 0.5 and rep.dwell_source == "argument"
    assert rep.verdict in ("not proven", "unstable")
