"""Parity-relation residual generators (Chapter II, eq. 2-6..2-8) and the observer library."""

from __future__ import annotations

import json

import control
import numpy as np
import pytest

from ftavc.exceptions import DesignError, ModelError
from ftavc.fdi import ObserverLibrary, ParityGenerator, design_parity
from ftavc.fdi.parity import closed_loop, fault_loop, simulate_lti
from ftavc.models import discretize, preset
from ftavc.modes import FaultMode, all_modes

DT = 2e-4  # 5 kHz, the dissertation's sample rate
TAU = 0.05
EPS = 1.0 / (20 * TAU)  # default washout: 20 tau


@pytest.fixture(scope="module")
def beam():
    return preset("m1", n_modes=3)


@pytest.fixture(scope="module")
def plant(beam):
    return beam.statespace()


def velocity_feedback(mode: FaultMode | None = None, k: float = 0.05, m: int = 3):
    """``u = -k y`` with the failed actuators' rows removed (zero)."""
    K = -k * np.eye(m)
    for i in (mode.failed if mode is not None else ()):
        K[i] = 0.0
    return control.ss([], [], [], K)


def z_step(t, a=1 / TAU, eps=EPS):
    """Independent closed form of the step response of a/(s+a) * s/(s+eps)."""
    t = np.maximum(t, 0.0)
    return a / (a - eps) * (np.exp(-eps * t) - np.exp(-a * t))


def run(plant_true, K, monitor, t, d=None, p=None, noise=None):
    L = fault_loop(plant_true, K, monitor)
    N = t.size
    d = np.zeros(N) if d is None else d
    p = np.zeros((N, 3)) if p is None else p
    n = np.zeros((N, plant_true.noutputs)) if noise is None else noise
    out = simulate_lti(L, t, np.column_stack([d, p, n]))
    return out[:, :3], out[:, 6:]


def _eval(sys, s):
    A, B, C, D = (np.asarray(x, complex) for x in (sys.A, sys.B, sys.C, sys.D))
    return C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B) + D


# ----------------------------------------------------------------------- defining property
def test_defining_property_and_labels(plant):
    g = design_parity(plant, [0, 1])
    assert isinstance(g, ParityGenerator)
    assert g.monitor.input_labels == ["u1", "u2", "u3", "d", "y1", "y2", "y3"]
    assert g.monitor.output_labels == ["f1", "f2"]
    assert g.fault_names == ["u1", "u2"]
    assert g.decoupled == ["u3"]  # square completion with the unmonitored actuator
    _, B, C, _ = preset("m1", n_modes=3).matrices()
    A = np.asarray(plant.A)
    for w in (0.3, 5.0, 41.0, 163.7, 1000.0):
        s = 1j * w
        S = C @ np.linalg.solve(s * np.eye(6) - A, B[:, 1:])  # u1, u2, u3 columns
        WS = _eval(g.generator, s) @ S
        z = 1 / (TAU * s + 1) * s / (s + EPS)
        np.testing.assert_allclose(WS[:, :2], z * np.eye(2), atol=1e-8 * abs(z) + 1e-12)
        np.testing.assert_allclose(WS[:, 2], 0, atol=1e-8 * abs(z) + 1e-12)  # u3 decoupled
    assert g.info["property_error"] < 1e-8 and g.info["decoupling_error"] < 1e-8
    assert g.info["relative_degree"] == [1, 1, 1]
    summ = json.loads(json.dumps(g.summary()))
    assert summ["stable"] and summ["monitor_outputs"] == ["f1", "f2"]
    assert "open-loop" in repr(g) and "stable" in repr(g)


def test_strain_rate_zeros_at_dc_policies(plant):
    wash = design_parity(plant, [0, 1])
    # one invariant zero at s = 0 per column of the square S (strain-rate sensing)
    np.testing.assert_allclose(wash.zeros, 0, atol=1e-6)
    assert wash.zeros.size == 3
    assert wash.is_stable and not wash.is_marginal
    assert np.max(wash.poles.real) < -0.9 * EPS
    marg = design_parity(plant, [0, 1], dc_zeros="marginal")
    assert marg.is_marginal and not marg.is_stable
    np.testing.assert_allclose(marg.marginal_poles, 0, atol=1e-6)
    with pytest.raises(DesignError, match=r"zero\(s\) at s = 0"):
        design_parity(plant, [0, 1], dc_zeros="error")


def test_strain_sensing_relative_degree_two():
    sys = preset("m1", n_modes=3, sensing="strain").statespace()
    g = design_parity(sys, [0, 1])
    assert g.info["relative_degree"] == [2, 2, 2] and g.info["order"] == [2, 2]
    assert g.zeros.size == 0 and g.washout_time_constant is None and g.is_stable
    for w in (1.0, 40.0, 400.0):
        s = 1j * w
        z = 1 / (TAU * s + 1) ** 2
        WS = _eval(g.generator, s) @ _eval(g.fault_transfer, s)
        np.testing.assert_allclose(WS, z * np.eye(2), atol=1e-8)


# ----------------------------------------------------------------------- must show: steps
@pytest.mark.parametrize("faulted", [(0,), (1,), (0, 1)])
def test_step_faults_detected_and_isolated(plant, faulted):
    """Unit step faults (at 1 s) on u1, u2 and both: residual = Z' step exactly."""
    g = design_parity(plant, [0, 1])
    K = velocity_feedback()
    t = np.arange(0, 3.0, DT)
    rng = np.random.default_rng(5)
    d = np.convolve(rng.standard_normal(t.size), np.ones(20) / 20, "same")  # known disturbance
    p = np.zeros((t.size, 3))
    for i in faulted:
        p[t >= 1.0, i] = 1.0
    _, r = run(plant, K, g.monitor, t, d=d, p=p)
    want = z_step(t - 1.0) * (t >= 1.0)
    thr = 0.5
    for i in range(2):
        if i in faulted:
            np.testing.assert_allclose(r[:, i], want, atol=1e-7)  # first-order rise visible
            cross = t[np.argmax(r[:, i] > thr)]
            # analytic crossing of a/(a-eps)(e^-eps t - e^-at) = 0.5 lies near 0.037 s
            assert 1.03 < cross < 1.045
        else:
            assert np.max(np.abs(r[:, i])) < 1e-7
    # 63 % of the a/(s+a) rise after one time constant (washout barely acts then)
    if 0 in faulted:
        assert abs(r[np.searchsorted(t, 1.0 + TAU), 0] - z_step(TAU)) < 1e-7
        assert 0.60 < z_step(TAU) < 0.62


def test_marginal_design_tracks_step(plant):
    g = design_parity(plant, [0, 1], dc_zeros="marginal")
    t = np.arange(0, 2.0, DT)
    p = np.zeros((t.size, 3))
    p[t >= 0.5, 1] = 1.0
    _, r = run(plant, velocity_feedback(), g.monitor, t, p=p)
    want = (1 - np.exp(-(t - 0.5) / TAU)) * (t >= 0.5)
    np.testing.assert_allclose(r[:, 1], want, atol=1e-7)
    assert np.max(np.abs(r[:, 0])) < 1e-7


def test_unmonitored_actuator_fault_is_decoupled(plant):
    g = design_parity(plant, [0, 1])
    t = np.arange(0, 1.5, DT)
    p = np.zeros((t.size, 3))
    p[t >= 0.2, 2] = 1.0  # u3 fault: not monitored, decoupled
    y, r = run(plant, velocity_feedback(), g.monitor, t, p=p)
    assert np.max(np.abs(y)) > 1e-3
    assert np.max(np.abs(r)) < 1e-7


def test_discrete_design(plant):
    sysd = discretize(plant, DT)
    g = design_parity(sysd, [0, 1])
    assert g.dt == DT and g.is_stable
    np.testing.assert_allclose(g.zeros, 1.0, atol=1e-6)
    Kd = control.ss([], [], [], -0.05 * np.eye(3), DT)
    t = np.arange(0, 1.0, DT)
    p = np.zeros((t.size, 3))
    p[t >= 0.2 - 1e-12, 0] = 1.0
    L = fault_loop(sysd, Kd, g.monitor)
    out = simulate_lti(L, t, np.column_stack([np.zeros(t.size), p, np.zeros((t.size, 3))]))
    r = out[:, 6:]
    # independent recursion of Z(z) = (1-rho)/(z-rho) * (z-1)/(z-sig)
    rho, sig = np.exp(-DT / TAU), np.exp(-EPS * DT)
    v = np.zeros(t.size)
    w = np.zeros(t.size)
    for k in range(1, t.size):
        v[k] = rho * v[k - 1] + (1 - rho) * p[k - 1, 0]
        w[k] = sig * w[k - 1] + v[k] - v[k - 1]
    np.testing.assert_allclose(r[:, 0], w, atol=1e-6)
    assert np.max(np.abs(r[:, 1])) < 1e-6
    k0 = np.searchsorted(t, 0.2 - 1e-12)
    assert r[k0, 0] == pytest.approx(0, abs=1e-9) and r[k0 + 1, 0] > 0  # one-sample delay


# ----------------------------------------------------------------------- closed loop
def test_closed_loop_form_equals_open_loop(plant):
    """W_cl (y - M_cl d) == W (y - M u_c): the same residual when K is the real one."""
    K = velocity_feedback(FaultMode((0,)))
    gcl = design_parity(plant, [0, 1], controller=K)
    gol = design_parity(plant, [0, 1])
    assert gcl.monitor.input_labels == ["d", "y1", "y2", "y3"]
    assert gcl.info["closed_loop"]
    t = np.arange(0, 2.0, DT)
    rng = np.random.default_rng(1)
    d = np.convolve(rng.standard_normal(t.size), np.ones(10) / 10, "same")
    p = np.zeros((t.size, 3))
    p[t >= 0.5, 0] = 1.0
    p[t >= 1.0, 2] = -0.7
    _, rcl = run(plant, K, gcl.monitor, t, d=d, p=p)
    _, rol = run(plant, K, gol.monitor, t, d=d, p=p)
    np.testing.assert_allclose(rcl, rol, atol=1e-7)
    np.testing.assert_allclose(rcl[:, 0], z_step(t - 0.5) * (t >= 0.5), atol=1e-7)


def test_closed_loop_helper_against_feedback(plant):
    K = velocity_feedback(k=0.08)
    cl = closed_loop(plant, K)
    # independent: A + B_u K C
    A, B, C, _ = preset("m1", n_modes=3).matrices()
    Acl = A + B[:, 1:] @ (-0.08 * np.eye(3)) @ C
    np.testing.assert_allclose(np.sort_complex(cl.poles()), np.sort_complex(
        np.linalg.eigvals(Acl)), rtol=1e-9)
    assert cl.input_labels == ["d", "p1", "p2", "p3"]
    with pytest.raises(ModelError, match="controller must map"):
        closed_loop(plant, control.ss([], [], [], np.eye(2)))


def test_unstable_closed_loop_rejected(plant):
    with pytest.raises(DesignError, match="not asymptotically stable"):
        design_parity(plant, [0, 1], controller=control.ss([], [], [], 50.0 * np.eye(3)))


# ----------------------------------------------------------------------- errors
def test_non_square_error(plant):
    # three faults + an unknown disturbance = 4 columns > 3 sensors
    with pytest.raises(DesignError, match=r"non-square \(3 sensors x 4 columns"):
        design_parity(plant, [0, 1, 2], known_inputs=["u1", "u2", "u3"])


def test_rank_deficient_error(plant):
    A, B, C, D = (np.asarray(x) for x in (plant.A, plant.B, plant.C, plant.D))
    B2 = np.hstack([B[:, :2], B[:, 1:2], B[:, 3:]])  # u2 duplicates u1's patch
    sys = control.ss(A, B2, C, D, inputs=plant.input_labels, outputs=plant.output_labels)
    with pytest.raises(DesignError, match="rank 2 < 3"):
        design_parity(sys, [0, 1])


def test_non_minimum_phase_error_names_zero():
    # y = (s - 2) / ((s + 1)(s + 3)) u: a right-half-plane zero at s = 2
    G = control.tf([1, -2], [1, 4, 3])
    ss_ = control.ss(G)
    sys = control.ss(ss_.A, ss_.B, ss_.C, ss_.D, inputs=["u1"], outputs=["y1"])
    with pytest.raises(DesignError, match=r"non-minimum-phase zeros at s = \[2\]"):
        design_parity(sys)
    # a tall S projected on its decoupling directions gets extra zeros: reported too
    G2 = control.ss(np.diag([-1.0, -2.0]), [[1.0], [1.0]], np.eye(2), np.zeros((2, 1)),
                    inputs=["u1"], outputs=["y1", "y2"])
    g = design_parity(G2)
    assert g.info["projection"] is not None and g.is_stable


def test_zero_column_and_bad_arguments(plant):
    A, B, C, D = (np.asarray(x) for x in (plant.A, plant.B, plant.C, plant.D))
    B2 = B.copy()
    B2[:, 2] = 0.0
    sys = control.ss(A, B2, C, D, inputs=plant.input_labels, outputs=plant.output_labels)
    with pytest.raises(DesignError, match="identically zero"):
        design_parity(sys, [0, 1])
    with pytest.raises(ModelError, match="distinct actuator indices"):
        design_parity(plant, [0, 5])
    with pytest.raises(ModelError, match="dc_zeros"):
        design_parity(plant, dc_zeros="ignore")
    with pytest.raises(DesignError, match="improper"):
        design_parity(preset("m1", n_modes=3, sensing="strain").statespace(), [0, 1], order=1)


# ----------------------------------------------------------------------- observer library
def test_observer_library_per_mode(plant):
    modes = all_modes([0, 1])
    ctrl = {m: velocity_feedback(m, k=0.05 + 0.02 * m.code) for m in modes}
    lib = ObserverLibrary(plant, ctrl, faults=[0, 1], time_constant=TAU)
    assert lib.modes == modes and len(lib) == 4
    assert lib["u1"] is lib[FaultMode((0,))] is lib[1]
    assert lib.fault_names == ["u1", "u2"]
    assert all(s["stable"] for s in lib.summary())
    t = np.arange(0, 1.5, DT)
    p = np.zeros((t.size, 3))
    p[t >= 0.5, 1] = 1.0
    want = z_step(t - 0.5) * (t >= 0.5)
    for m in modes:
        # own mode's closed loop: exact residual
        _, r = run(plant, ctrl[m], lib[m].monitor, t, p=p)
        np.testing.assert_allclose(r[:, 1], want, atol=1e-7)
        assert np.max(np.abs(r[:, 0])) < 1e-7
    # the observer of another mode in this loop is not matched: its residual is wrong
    d = np.sin(2 * np.pi * 7 * t)
    _, r_wrong = run(plant, ctrl[modes[0]], lib[modes[3]].monitor, t, d=d)
    _, r_right = run(plant, ctrl[modes[0]], lib[modes[0]].monitor, t, d=d)
    assert np.max(np.abs(r_right)) < 1e-9
    assert np.max(np.abs(r_wrong)) > 1e-4
    with pytest.raises(KeyError):
        lib[FaultMode((2,))]


def test_observer_library_with_controller_library(plant):
    controllers = pytest.importorskip("ftavc.controllers")
    if not hasattr(controllers, "ControllerLibrary"):
        pytest.skip("ftavc.controllers.ControllerLibrary (issue 3) has not landed yet")
    clib = controllers.ControllerLibrary(plant, monitored=[0, 1])
    lib = ObserverLibrary(plant, clib, faults=[0, 1])
    t = np.arange(0, 1.5, DT)
    p = np.zeros((t.size, 3))
    p[t >= 0.5, 0] = 1.0
    for m in lib.modes:
        _, r = run(plant, clib[m], lib[m].monitor, t, p=p)
        np.testing.assert_allclose(r[:, 0], z_step(t - 0.5) * (t >= 0.5), atol=1e-6)
        assert np.max(np.abs(r[:, 1])) < 1e-6


# ----------------------------------------------------------------------- parity space
def test_parity_space_structured_isolation(plant):
    from ftavc.fdi.parity import design_parity_space

    sysd = discretize(plant, DT)
    g = design_parity_space(sysd, [0, 1], window=6, decouple=["u3"])
    assert g.monitor.input_labels == ["u1", "u2", "u3", "d", "y1", "y2", "y3"]
    assert g.null_dimension == [5, 5]  # p(s+1) - n - 2 s (D = 0: rank T_f = s)
    np.testing.assert_allclose(g.isolation, [[1, 0, 0], [0, 1, 0]], atol=1e-6)
    # left null space property, independently: v O = 0
    Phi, C = np.asarray(sysd.A), np.asarray(sysd.C)
    O = np.vstack([C @ np.linalg.matrix_power(Phi, i) for i in range(7)])
    for v in g.vectors:
        assert np.linalg.norm(v @ O) < 1e-9 * np.linalg.norm(O) * np.linalg.norm(v)
    Kd = control.ss([], [], [], -0.2 * np.eye(3), DT)
    t = np.arange(0, 0.05, DT)
    p = np.zeros((t.size, 3))
    k0 = 50
    p[k0:, 1] = 1.0
    p[k0 + 20:, 2] = 0.5  # decoupled u3 fault
    d = np.sin(2 * np.pi * 30 * t)
    L = fault_loop(sysd, Kd, g.monitor)
    r = simulate_lti(L, t, np.column_stack([d, p, np.zeros((t.size, 3))]))[:, 6:]
    want = np.zeros(t.size)
    want[k0:k0 + 8] = g.step_response[1, :8]
    np.testing.assert_allclose(r[:, 1], want, atol=1e-6)
    assert np.max(np.abs(r[:, 0])) < 1e-6
    # the DC zero at z = 1: a step fault is only a transient of s samples
    assert abs(g.step_response[1, -1]) < 1e-6
    with pytest.raises(DesignError, match="longer window"):
        design_parity_space(sysd, [0, 1], window=1)
    with pytest.raises(ModelError, match="discrete"):
        design_parity_space(plant, [0, 1])


def test_twenty_mode_plant():
    """The 20-mode beam (|CB| ~ 5e4, |A| ~ 1e8): same exactness, same DC zeros."""
    P20 = preset("m1", n_modes=20).statespace()
    g = design_parity(P20, [0, 1])
    assert g.is_stable and g.info["property_error"] < 1e-8
    assert np.sum(np.abs(g.zeros) < 1e-6 * np.max(np.abs(g.zeros))) == 3
    assert np.max(g.zeros[np.abs(g.zeros) > 1].real) < 0  # collocated: minimum phase
    t = np.arange(0, 0.6, DT)
    p = np.zeros((t.size, 3))
    p[t >= 0.1, 0] = 1.0
    _, r = run(P20, velocity_feedback(k=0.01), g.monitor, t,
               d=np.sin(2 * np.pi * 40 * t), p=p)
    np.testing.assert_allclose(r[:, 0], z_step(t - 0.1) * (t >= 0.1), atol=1e-6)
    assert np.max(np.abs(r[:, 1])) < 1e-6


def test_generator_simulate_on_recorded_signals(plant):
    """ParityGenerator.simulate on recorded (label -> samples) data == the exact loop."""
    g = design_parity(plant, [0, 1], controller=velocity_feedback())
    t = np.arange(0, 1.0, DT)
    p = np.zeros((t.size, 3))
    p[t >= 0.3, 1] = 1.0
    L = control.c2d(fault_loop(plant, velocity_feedback(), g.monitor), DT)
    out = simulate_lti(L, t, np.column_stack([np.zeros(t.size), p, np.zeros((t.size, 3))]))
    y = out[:, :3]
    # y sampled from a continuous loop is not piecewise constant: ZOH error O(dt)
    r = g.simulate(t, {"d": np.zeros(t.size), "y1": y[:, 0], "y2": y[:, 1], "y3": y[:, 2]})
    np.testing.assert_allclose(r, out[:, 6:], atol=0.02)
    with pytest.raises(ModelError, match="missing"):
        g.simulate(t, {"y1": y[:, 0]})


def test_noise_inputs_are_ignored(plant):
    from ftavc.models import add_noise_inputs

    g = design_parity(add_noise_inputs(plant, 1e-3), [0, 1])
    assert g.monitor.input_labels == ["u1", "u2", "u3", "d", "y1", "y2", "y3"]
    assert g.decoupled == ["u3"]


def test_discrete_closed_loop_and_shared_library(plant):
    sysd = discretize(plant, DT)
    Kd = control.ss([], [], [], -0.05 * np.eye(3), DT)
    g = design_parity(sysd, [0, 1], controller=Kd)
    assert g.dt == DT and g.is_stable and g.info["property_error"] < 1e-8
    modes = all_modes([0, 1])
    lib = ObserverLibrary(plant, {m: velocity_feedback(m) for m in modes}, closed_loop=False)
    assert lib.faults == (0, 1)
    assert all(lib[m] is lib[modes[0]] for m in modes)  # one open-loop generator
    assert lib[modes[0]].monitor.input_labels[:3] == ["u1", "u2", "u3"]


@pytest.mark.parametrize("seed", range(12))
def test_random_square_systems_defining_property_or_clear_error(seed):
    """Random 2x2 systems (4-6 states): W S = Z exactly, or a DesignError naming RHP zeros."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(4, 7))
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.5) * np.eye(n)  # stable plant
    B = rng.standard_normal((n, 2))
    C = rng.standard_normal((2, n))
    sys = control.ss(A, B, C, np.zeros((2, 2)), inputs=["u1", "u2"], outputs=["y1", "y2"])
    z = np.asarray(control.ss(A, B, C, np.zeros((2, 2))).zeros())  # independent zeros
    try:
        g = design_parity(sys, time_constant=0.2)
    except DesignError as exc:
        assert "non-minimum-phase" in str(exc)
        assert np.any(z.real > 0)
        return
    assert np.all(z.real < 0)
    assert g.is_stable and g.washout_time_constant is None
    for w in (0.05, 1.0, 20.0):
        s = 1j * w
        np.testing.assert_allclose(_eval(g.generator, s) @ _eval(g.fault_transfer, s),
                                   np.eye(2) / (0.2 * s + 1), atol=1e-8)
