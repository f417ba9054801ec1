"""Block engine: exactness against independent simulations, fault injection, seeds."""

import control
import numpy as np
import pytest
import scipy.signal as sig

from ftavc.exceptions import ModelError, ScenarioError
from ftavc.models import discretize, input_indices
from ftavc.modes import FaultMode
from ftavc.simulation import (
    AdditiveFault,
    Disconnect,
    Disturbance,
    GainLoss,
    PlantChange,
    SensorBias,
    SensorDropout,
    SensorNoise,
    Simulator,
    Stuck,
    band_limited_noise,
    simulate,
)
from ftavc.supervisor import Supervisor
from test_sim_helpers import beam, plain_bj, velocity_library

DT = 2e-4
G = 0.5


def closed_loop_reference(P, g, d, t):
    """Independent: python-control feedback + scipy lsim with ZOH input."""
    iu = input_indices(P, "u")
    idd = input_indices(P, "d")
    K = g * np.eye(len(iu))
    A, B, C = (np.asarray(m) for m in (P.A, P.B, P.C))
    Acl = A - B[:, iu] @ K @ C
    cl = sig.StateSpace(Acl, B[:, idd], C, np.zeros((C.shape[0], len(idd))))
    _, y, _ = sig.lsim(cl, d, t, interp=False)
    return y, -(K @ y.T).T


def test_continuous_loop_is_exact_against_lsim_and_residual_against_filtering():
    P = beam(3)
    F = plain_bj(P)
    r = simulate(P, velocity_library(3, G), F, duration=0.4, dt=DT,
                 disturbance=Disturbance(rms=1.0), seed=3)
    d = band_limited_noise(r.t.size, DT, (5.0, 500.0), 1.0,
                           np.random.SeedSequence(3).spawn(2)[0], 4, 1)
    y, u = closed_loop_reference(P, G, d, r.t)
    assert np.max(np.abs(r.y - y)) < 1e-9 * np.max(np.abs(y))
    assert np.max(np.abs(r.u_cmd - u)) < 1e-9 * np.max(np.abs(u))
    # residual = monitor driven by the recorded (u_cmd, y): continuous, inputs ZOH-held
    Fs = sig.StateSpace(*(np.asarray(m) for m in (F.A, F.B, F.C, F.D)))
    _, res, _ = sig.lsim(Fs, np.hstack([r.u_cmd, r.y]), r.t, interp=False)
    # u_cmd, y are piecewise linear-ish inside a step in the true loop, so compare loosely
    # on a fault-free run the plain BJ residual is driven by d only and is O(1e-2)
    assert np.max(np.abs(res - r.residual_raw)) < 0.05 * np.max(np.abs(r.residual_raw)) + 1e-12


@pytest.mark.parametrize("block", [1, 7, 64])
def test_block_length_does_not_change_results_even_with_switches(block):
    P = beam(3)
    F = plain_bj(P)
    sup = Supervisor(threshold=0.3, fault_names=["u1", "u2"], policy="probe")
    faults = [Disconnect(actuator=0, start=0.1, stop=0.5), AdditiveFault(actuator=1, start=0.3)]
    kw = dict(duration=0.8, dt=DT, faults=faults, disturbance=Disturbance(rms=2.0), seed=1)
    ref = simulate(P, velocity_library(3, 2.0), F, sup, block=32, **kw)
    r = simulate(P, velocity_library(3, 2.0), F, sup, block=block, **kw)
    assert ref.n_switches >= 2
    assert np.array_equal(r.mode, ref.mode)
    assert np.allclose(r.y, ref.y, rtol=0, atol=1e-10 * np.max(np.abs(ref.y)))
    assert np.allclose(r.residual, ref.residual, rtol=0, atol=1e-9)


def test_sampled_data_loop_with_delay_matches_a_hand_written_recursion():
    P = beam(3)
    dt = 1e-3
    Pd = discretize(P, dt)
    F = plain_bj(Pd, lam=0.8)  # discrete first-order filter, eigenvalue 0.8
    lib = velocity_library(3, 0.01, dt=dt)
    r = simulate(P, lib, F, duration=0.3, faults=[AdditiveFault(actuator=1, start=0.1)],
                 delay=True, x0=np.r_[np.zeros(3), 1e-4 * np.ones(3)])
    A, B, C = (np.asarray(m) for m in (Pd.A, Pd.B, Pd.C))
    Bu = B[:, 1:]
    x = np.r_[np.zeros(3), 1e-4 * np.ones(3)]
    xf = np.zeros(F.nstates)
    uprev = np.zeros(3)
    Af, Bf, Cf, Df = (np.asarray(m) for m in (F.A, F.B, F.C, F.D))
    for k in range(r.t.size):
        y = C @ x
        uc = -0.01 * y
        p = np.array([0, 1.0 if r.t[k] >= 0.1 - 1e-12 else 0, 0])
        ua = uprev + p
        res = Cf @ xf + Df @ np.r_[uprev, y]  # the filter sees the command at the DAC
        assert np.allclose(r.y[k], y, atol=1e-12) and np.allclose(r.u_applied[k], ua, atol=1e-12)
        assert np.allclose(r.u_cmd[k], uprev, atol=1e-12)
        assert np.allclose(r.residual_raw[k], res, atol=1e-9)
        x = A @ x + Bu @ ua
        xf = Af @ xf + Bf @ np.r_[uprev, y]
        uprev = uc


def test_fault_kinds_act_on_the_applied_signals():
    P = beam(3)
    faults = [Disconnect(actuator=0, start=0.05, stop=0.1),
              Stuck(actuator=1, value=0.3, start=0.05),
              GainLoss(actuator=2, gain=0.25, start=0.02),
              SensorBias(sensor=1, bias=0.2, start=0.1),
              SensorDropout(sensor=2, start=0.12, stop=0.14)]
    r = simulate(P, velocity_library(3, G), None, duration=0.2, dt=DT, faults=faults,
                 disturbance=Disturbance(rms=1.0), seed=0)
    k = r.t >= 0.05 - 1e-12
    on0 = k & (r.t < 0.1 - 1e-12)
    assert np.all(r.u_applied[on0, 0] == 0) and np.any(r.u_cmd[on0, 0] != 0)
    assert np.allclose(r.u_applied[~on0 & (r.t > 0.1), 0], r.u_cmd[~on0 & (r.t > 0.1), 0])
    assert np.allclose(r.u_applied[k, 1], 0.3)
    kg = r.t >= 0.02 - 1e-12
    assert np.allclose(r.u_applied[kg, 2], 0.25 * r.u_cmd[kg, 2])
    drop = (r.t >= 0.12 - 1e-12) & (r.t < 0.14 - 1e-12)
    assert np.all(r.y[drop, 2] == 0) and np.any(r.y[~drop, 2] != 0)
    # bias is measured (and fed back): y1 - bias continues the unbiased loop
    assert np.allclose(r.fault_input[k, 1], 0.3 - r.u_cmd[k, 1])


def test_plant_change_switches_the_model():
    b = __import__("ftavc.models", fromlist=["preset"]).preset("m1", n_modes=3)
    P = b.statespace()
    P2 = b.with_point_mass(0.05, 0.7).statespace()
    r = simulate(P, velocity_library(3, G), None, duration=0.3, dt=DT,
                 faults=[PlantChange(plant=P2, start=0.1, name="mass")], x0=np.r_[np.zeros(3),
                                                                               np.ones(3) * 1e-3])
    r0 = simulate(P, velocity_library(3, G), None, duration=0.3, dt=DT,
                  x0=np.r_[np.zeros(3), np.ones(3) * 1e-3])
    k = int(round(0.1 / DT))
    assert np.allclose(r.y[:k + 1], r0.y[:k + 1], rtol=0, atol=1e-12)
    assert np.max(np.abs(r.y[k + 50:] - r0.y[k + 50:])) > 1e-3 * np.max(np.abs(r0.y))
    assert r.meta["plants"] == ["nominal", "mass"]


def test_same_seed_is_bit_identical_and_seeds_differ():
    P = beam(3)
    F = plain_bj(P)
    sup = Supervisor(threshold=0.3, fault_names=["u1", "u2"])
    kw = dict(duration=0.5, dt=DT, faults=[AdditiveFault(actuator=0, start=0.2)],
              disturbance=Disturbance(rms=1.0), sensor_noise=SensorNoise(0.01))
    a = simulate(P, velocity_library(3, G), F, sup, seed=7, **kw)
    kw2 = {k: v for k, v in kw.items() if k != "dt"}
    b = Simulator(P, velocity_library(3, G), F, sup, dt=DT).run(seed=7, **kw2)
    c = simulate(P, velocity_library(3, G), F, sup, seed=8, **kw)
    for name in ("y", "u_cmd", "u_applied", "residual_raw", "residual", "discrete", "mode"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert not np.array_equal(a.y, c.y)


def test_nan_dropout_never_reaches_an_actuator():
    P = beam(3)
    F = plain_bj(P)
    sup = Supervisor(threshold=0.3, fault_names=["u1", "u2"])
    r = simulate(P, velocity_library(3, G), F, sup, duration=0.3, dt=DT,
                 faults=[SensorDropout(sensor=0, value="nan", start=0.1, stop=0.2)],
                 disturbance=Disturbance(rms=1.0), seed=0)
    drop = (r.t >= 0.1 - 1e-12) & (r.t < 0.2 - 1e-12)
    assert np.all(np.isnan(r.y[drop, 0])) and r.nonfinite_samples == drop.sum()
    assert np.all(np.isfinite(r.u_cmd)) and np.all(np.isfinite(r.u_applied))
    assert np.all(np.isfinite(r.residual))


def test_scheduled_switches_override_the_supervisor():
    P = beam(3)
    F = plain_bj(P)
    sup = Supervisor(threshold=0.3, fault_names=["u1", "u2"])
    r = simulate(P, velocity_library(3, G), F, sup, duration=0.3, dt=DT,
                 faults=[AdditiveFault(actuator=0, start=0.05)],
                 mode_schedule=[(0.2, FaultMode((1,)))], seed=0)
    assert r.mode_sequence() == ["none", "u2"]
    assert r.switch_times[0] == pytest.approx(0.2)
    assert r.discrete[-1, 0] == 1  # the supervisor still observes


def test_errors_name_the_problem():
    P = beam(3)
    with pytest.raises(ModelError, match="dt"):
        Simulator(P, velocity_library(3, G), None)
    with pytest.raises(ScenarioError, match="actuator"):
        simulate(P, velocity_library(3, G), None, duration=0.1, dt=DT,
                 faults=[Disconnect(actuator=5)])
    with pytest.raises(ScenarioError, match="no controller"):
        simulate(P, {FaultMode(): velocity_library(3, G)[FaultMode()]}, plain_bj(P),
                 Supervisor(threshold=0.01, fault_names=["u1", "u2"]), duration=0.3, dt=DT,
                 faults=[AdditiveFault(actuator=0, start=0.05)])
    bad = control.ss(-np.eye(2), np.ones((2, 1)), np.ones((1, 2)), 0, inputs=["z"])
    with pytest.raises(ModelError, match="monitor input"):
        simulate(P, velocity_library(3, G), bad, duration=0.1, dt=DT)


def _dynamic_library(m, gain, wc=200.0, monitored=(0, 1)):
    """Low-passed velocity feedback per mode: x' = -wc x + wc y, u = -gain x (rows zeroed)."""
    from ftavc.modes import all_modes

    out = {}
    for mode in all_modes(monitored):
        K = gain * np.eye(m)
        for a in mode.failed:
            K[a, :] = 0
        out[mode] = control.ss(-wc * np.eye(m), wc * np.eye(m), -K, np.zeros((m, m)))
    return out


@pytest.mark.parametrize("rule", ["reset", "keep", "bumpless"])
def test_controller_initialisation_rules_on_a_switch(rule):
    P = beam(3)
    lib = _dynamic_library(3, 0.5)
    sched = [(0.1, FaultMode((0,)))]
    r = simulate(P, lib, None, duration=0.2, dt=DT, disturbance=Disturbance(rms=1.0), seed=0,
                 mode_schedule=sched, controller_init=rule)
    k = int(round(0.1 / DT))
    before, after = r.u_cmd[k - 1, 1:], r.u_cmd[k, 1:]
    if rule == "reset":
        assert np.allclose(after, 0.0, atol=1e-12)  # zero state, static part is 0
    elif rule == "bumpless":
        # new state reproduces the last command of the still-working actuators
        assert np.allclose(after, before, rtol=0.05, atol=1e-6 * np.abs(before).max())
    else:  # keep: same state and same C rows for u2, u3 -> as if nothing had switched
        r0 = simulate(P, lib, None, duration=0.2, dt=DT, disturbance=Disturbance(rms=1.0),
                      seed=0)
        assert np.allclose(after, r0.u_cmd[k, 1:], rtol=1e-9, atol=0)
    assert np.all(r.u_cmd[k:, 0] == 0)


def test_mode_dependent_monitor_library():
    P = beam(3)
    F = plain_bj(P)
    F2 = plain_bj(P, lam=-50.0)
    lib = velocity_library(3, G)
    from ftavc.modes import all_modes

    same = {m: F for m in all_modes((0, 1))}
    kw = dict(duration=0.3, dt=DT, disturbance=Disturbance(rms=1.0), seed=2,
              mode_schedule=[(0.1, FaultMode((0,)))])
    a = simulate(P, lib, F, **kw)
    b = simulate(P, lib, same, **kw)
    assert np.allclose(a.residual_raw, b.residual_raw, rtol=0, atol=1e-12)
    other = dict(same)
    other[FaultMode((0,))] = F2
    c = simulate(P, lib, other, **kw)
    k = int(round(0.1 / DT))
    assert np.allclose(c.residual_raw[:k], a.residual_raw[:k], rtol=0, atol=1e-12)
    assert not np.allclose(c.residual_raw[k + 10:], a.residual_raw[k + 10:])


def test_plant_noise_inputs_are_driven_like_engine_sensor_noise():
    from ftavc.models import add_antialiasing, add_noise_inputs

    P = beam(3)
    Pn = add_noise_inputs(P, 0.01)
    kw = dict(duration=0.2, dt=DT, disturbance=Disturbance(rms=1.0), seed=4)
    a = simulate(P, velocity_library(3, G), None, sensor_noise=SensorNoise(0.01), **kw)
    b = simulate(Pn, velocity_library(3, G), None, sensor_noise=SensorNoise(1.0), **kw)
    assert np.allclose(a.y, b.y, rtol=0, atol=1e-12 * np.abs(a.y).max())
    # sampled-data loop with anti-aliasing filters (noise filtered like the sensor)
    Pa = add_antialiasing(Pn, 600.0, 4)
    dt = 2e-4
    lib = velocity_library(3, 0.01, dt=dt)
    r = simulate(Pa, lib, plain_bj(discretize(P, dt), lam=0.9), duration=0.2, dt=dt,
                 disturbance=Disturbance(rms=1.0), sensor_noise=SensorNoise(1.0), delay=True)
    assert r.meta["sampled"] and r.bounded and r.max_rho < 1


def test_fault_events_fill_the_timeline_themselves():
    """The engine has no per-class code: an event type defined outside the package,
    which writes its effect into the timeline, behaves like the built-in one."""
    from dataclasses import dataclass

    from ftavc.simulation.faults import GainLoss as _GL

    @dataclass(frozen=True)
    class HalfGain(_GL):
        def apply(self, timeline, k0, k1):
            timeline.gains[k0:k1, self.actuator] *= 0.5

    P = beam(3)
    F = plain_bj(P)
    kw = dict(duration=0.2, dt=DT, disturbance=Disturbance(rms=1.0), seed=2)
    a = simulate(P, velocity_library(3, G), F, faults=[GainLoss(actuator=1, gain=0.5,
                                                                start=0.05)], **kw)
    b = simulate(P, velocity_library(3, G), F, faults=[HalfGain(actuator=1, gain=0.9,
                                                                start=0.05)], **kw)
    assert np.array_equal(a.y, b.y) and np.array_equal(a.fault_active, b.fault_active)
    with pytest.raises(ScenarioError, match="unknown fault event"):
        simulate(P, velocity_library(3, G), F, faults=[object()], **kw)
    with pytest.raises(ScenarioError, match="bias must be finite"):
        SensorBias(sensor=0, bias=np.inf)


# ---------------------------------------------------------------- scaling (issue 18 item 4)
def test_lifted_blocks_equal_the_step_recursion():
    """[x0 | W] @ OT and Phi^N x0 + Psi w against N explicit steps (independent loop)."""
    from ftavc.simulation.lifting import Config

    rng = np.random.default_rng(5)
    n, nw, nz = 9, 3, 4
    Phi = rng.standard_normal((n, n)) / 3.5
    Gam, H, J = (rng.standard_normal(s) for s in ((n, nw), (nz, n), (nz, nw)))
    for N in (1, 5, 8, 16):
        cfg = Config(Phi, Gam, H, J, (n, 0, 0, 0), True, 0.5)
        _, OT, Psi2, PhiN = cfg.lift(N)
        x0 = rng.standard_normal(n)
        W = rng.standard_normal((N, nw))
        x, Z = x0.copy(), []
        for k in range(N):
            Z.append(H @ x + J @ W[k])
            x = Phi @ x + Gam @ W[k]
        Zl = np.concatenate([x0, W.ravel()]) @ OT
        np.testing.assert_allclose(Zl, np.concatenate(Z), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(PhiN @ x0 + W.ravel() @ Psi2, x, rtol=1e-12, atol=1e-12)


def test_block_length_from_the_sizes():
    from ftavc.simulation.lifting import MAX_BLOCK, auto_block

    assert auto_block(80, 2, 10) == 32 and auto_block(640, 2, 10) == 256
    assert auto_block(200, 2, 10) == 64 and auto_block(6, 1, 3) == 8
    for n in (1, 10, 100, 1000, 10_000):
        N = auto_block(n, 3, 7)
        assert N & (N - 1) == 0 and 8 <= N <= MAX_BLOCK


def test_reused_run_buffers_leave_runs_unchanged():
    """The simulator reuses its run buffers: a run after runs of other lengths, seeds and
    faults is bit-identical to the same run on a fresh simulator (same code path)."""
    P = beam(3)
    F = plain_bj(P)
    sup = Supervisor(threshold=0.3, fault_names=["u1", "u2"])
    kw = dict(disturbance=Disturbance(rms=2.0), seed=4)
    faults = [AdditiveFault(actuator=1, start=0.2)]
    sim = Simulator(P, velocity_library(3, 2.0), F, sup, dt=DT)
    first = sim.run(0.4, faults, **kw)
    sim.run(0.7, [Disconnect(actuator=0, start=0.1)], disturbance=Disturbance(rms=5.0), seed=9)
    sim.run(0.2, (), seed=1)
    again = sim.run(0.4, faults, **kw)
    fresh = Simulator(P, velocity_library(3, 2.0), F, sup, dt=DT).run(0.4, faults, **kw)
    for r in (again, fresh):
        assert np.array_equal(r.y, first.y) and np.array_equal(r.u_cmd, first.u_cmd)
        assert np.array_equal(r.residual_raw, first.residual_raw)
        assert np.array_equal(r.mode, first.mode)
    assert first.y is not again.y and not np.shares_memory(first.y, again.y)


def test_lift_too_large_for_memory_is_refused(monkeypatch):
    import ftavc._validation as val
    from ftavc.exceptions import ResourceError
    from ftavc.simulation.lifting import Config, lift_bytes

    n, nw, nz = 300, 4, 10
    cfg = Config(0.5 * np.eye(n), np.ones((n, nw)), np.ones((nz, n)), np.zeros((nz, nw)),
                 (n, 0, 0, 0), True, 0.5)
    need = lift_bytes(n, nw, nz, 64)
    monkeypatch.setattr(val, "available_memory", lambda: need)  # 80 % of it is allowed
    with pytest.raises(ResourceError, match=r"lifted blocks \(N = 64\) of a 300-state loop "
                                            r"configuration needs about [\d.]+ MiB"):
        cfg.lift(64)
    assert cfg.lifted is None
    monkeypatch.setattr(val, "available_memory", lambda: 2 * need)
    assert cfg.lift(64)[0] == 64


def test_automatic_block_is_shortened_on_a_non_normal_loop():
    """A stable loop ``Phi = V D V^-1`` with cond(V) = 1e5 (|Phi| ~ 3e3, eigenvalues
    < 0.95: the powers decay only through cancellation, as in the identified 36-state model
    with its mu-augmented filter): the automatic block length is halved until one lifted
    block matches the step recursion; the long block on the same loop is measurably wrong
    (the check can fail)."""
    from ftavc.simulation.lifting import LIFT_TOL, Config, auto_block

    n = 40
    rng = np.random.default_rng(2)
    Q1, _ = np.linalg.qr(rng.standard_normal((n, n)))
    Q2, _ = np.linalg.qr(rng.standard_normal((n, n)))
    V = Q1 @ np.diag(np.logspace(0, -5, n)) @ Q2
    Phi = V @ np.diag(rng.uniform(0.5, 0.95, n)) @ np.linalg.inv(V)
    Gam, H, J = rng.standard_normal((n, 2)), rng.standard_normal((3, n)), np.zeros((3, 2))
    cfg = Config(Phi, Gam, H, J, (n, 0, 0, 0), True, 0.95)
    N = cfg.block_length(None)
    assert 1 < N < auto_block(n, 2, 3) and cfg.lift_error <= LIFT_TOL
    long = Config(Phi, Gam, H, J, (n, 0, 0, 0), True, 0.95)
    long.lift(auto_block(n, 2, 3))
    assert long.probe_error() > 100 * LIFT_TOL


def test_keep_freed_memory_removes_the_per_run_page_faults():
    """Repeated runs of one Simulator page-fault on fresh result arrays under glibc's default
    policy; with ``keep_freed_memory`` (what the campaign workers apply) they reuse the heap.
    Run in a subprocess: the allocator setting is process-wide."""
    import subprocess
    import sys
    import textwrap

    code = textwrap.dedent("""
        import resource, sys
        import numpy as np
        from ftavc.models import preset
        from ftavc.controllers import static_library
        from ftavc.simulation import Simulator
        from ftavc.simulation._alloc import keep_freed_memory
        P = preset("m1", n_modes=20).statespace()
        lib = static_library(np.zeros((3, 3)), [0, 1], None)
        sim = Simulator(P, lib, None, None, dt=2e-4)
        def faults():
            f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
            sim.run(10.0, seed=1)
            return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0
        for _ in range(3):
            faults()
        before = min(faults() for _ in range(3))
        if not keep_freed_memory():
            print("skip"); sys.exit(0)
        for _ in range(2):
            faults()
        after = max(faults() for _ in range(3))
        print(before, after)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, check=True).stdout.split()
    if out == ["skip"]:
        pytest.skip("not glibc")
    before, after = int(out[0]), int(out[1])
    # measured: 2072 -> 1 (10 s at 5 kHz, 20-mode beam); the default policy must page-fault
    # (else this test could not fail) and the kept heap must not
    if before <= 500:
        pytest.skip(f"this allocator already reuses the run records ({before} faults/run)")
    assert after <= max(50, before // 10), (before, after)
