"""Runtime guard (issue 13 item 1): sensor range, state health, actuator limits, input checks.

The set-up is the issue's: ``static_library(3 I)``, a Beard-Jones filter on the 3-mode m1
beam at 5 kHz, ``Supervisor(threshold=0.5)``; the drive is the sensor record of an
engine run in which actuator 1 gets an additive fault at 0.2 s (it switches once, to u1).
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from ftavc.controllers import static_library
from ftavc.exceptions import ModelError
from ftavc.modes import FaultMode
from ftavc.runtime import FaultTolerantRuntime
from ftavc.simulation import AdditiveFault, Disturbance, simulate
from ftavc.supervisor import Guard, Supervisor, consecutive_flags, full_scale_from
from test_sim_helpers import beam

DT = 2e-4


@cache
def loop():
    from ftavc.fdi import design_beard_jones
    from ftavc.models import discretize

    P = beam(3)
    F = design_beard_jones(discretize(P, DT), ["u1", "u2"], disturbance="ignore")
    lib = static_library(3 * np.eye(3), [0, 1], dt=DT)
    sup = Supervisor(threshold=0.5)
    r = simulate(P, lib, F, sup, duration=0.4, disturbance=Disturbance(rms=1.0), seed=1,
                 faults=[AdditiveFault(actuator=0, magnitude=2.0, start=0.2)])
    assert r.n_switches == 1
    return lib, F, sup, r.y


def switches(rt, y) -> list[tuple[int, str]]:
    out = []
    for k in range(y.shape[0]):
        before = rt.mode
        rt.step(y[k])
        if rt.mode != before:
            out.append((k, rt.mode.name))
    return out


@pytest.mark.parametrize("spike", [1e300, 1e155, 1e100, np.inf, -np.inf, np.nan])
@pytest.mark.parametrize("policy", ["zero", "hold"])
def test_detection_recovers_after_a_single_glitch(spike, policy):
    lib, F, sup, y = loop()
    clean = switches(FaultTolerantRuntime(lib, F, sup, nan_policy=policy), y)
    assert clean and clean[0][1] == "u1"
    rt = FaultTolerantRuntime(lib, F, sup, nan_policy=policy)
    u = rt.step(np.array([spike, 0.0, 0.0]))
    assert np.all(np.isfinite(u)) and np.all(np.isfinite(rt.residual))
    assert rt.nonfinite_count == 1 and rt.replaced_count.tolist() == [1, 0, 0]
    assert rt.mode == FaultMode()
    assert switches(rt, y) == clean  # same samples, same modes
    assert np.all(np.isfinite(rt.x)) and not rt.sensor_fault.any()


def test_sabotage_without_the_range_check_a_huge_finite_spike_still_latches():
    # the range check is what saves detection from a finite spike: switch it off and a
    # 1e100 sample (finite state, below state_bound) latches both actuators again
    lib, F, sup, y = loop()
    clean = switches(FaultTolerantRuntime(lib, F, sup), y)
    rt = FaultTolerantRuntime(lib, F, sup, guard=Guard(full_scale=np.inf))
    rt.step(np.array([1e100, 0.0, 0.0]))
    assert rt.nonfinite_count == 0
    got = switches(rt, y)
    assert got != clean and got[0][0] < 100
    # a 1e300 spike overflows the state: the second layer (state health) catches it
    rt = FaultTolerantRuntime(lib, F, sup, guard=Guard(full_scale=np.inf))
    rt.step(np.array([1e300, 0.0, 0.0]))
    assert rt.nonfinite_count == 0 and rt.output_guard_count == 1
    assert switches(rt, y) == clean


def test_full_scale_replacements_are_counted_per_sensor_and_commands_use_the_replacement():
    lib, F, sup, y = loop()
    fs = 0.5 * np.abs(y).max(axis=0)
    for policy in ("zero", "hold"):
        rt = FaultTolerantRuntime(lib, F, sup, guard=Guard(full_scale=fs, policy=policy,
                                                           sensor_fault_after=10**6))
        last = np.zeros(3)
        for k in range(1500):
            K = 3 * np.eye(3)
            K[list(rt.mode.failed), :] = 0
            u = rt.step(y[k])
            bad = np.abs(y[k]) > fs
            want = np.where(bad, last if policy == "hold" else 0.0, y[k])
            last = want
            assert np.allclose(u, -K @ want, rtol=1e-12, atol=0)
        bad = np.abs(y[:1500]) > fs
        assert rt.replaced_count.tolist() == bad.sum(axis=0).tolist()
        assert rt.nonfinite_count == bad.sum()


def test_sensor_fault_flag_after_consecutive_replacements_matches_the_offline_rule():
    lib, F, sup, y = loop()
    n_after = 7
    rng = np.random.default_rng(3)
    yy = y[:600].copy()
    yy[100:106, 0] = np.nan              # 6 in a row: no flag
    yy[rng.integers(200, 300, 40), 1] = np.inf   # scattered
    yy[400:407, 2] = 1e9                 # 7 in a row: flag at sample 406
    rt = FaultTolerantRuntime(lib, F, sup, guard=Guard(sensor_fault_after=n_after))
    flags = []
    for k in range(yy.shape[0]):
        rt.step(yy[k])
        flags.append(rt.sensor_fault.copy())
    flags = np.array(flags)
    rep = ~np.isfinite(yy) | (np.abs(yy) > 1e3)
    want, first = consecutive_flags(rep, n_after)
    assert want.tolist() == [False, bool(want[1]), True] and first[2] == 406
    assert rt.sensor_fault.tolist() == want.tolist()
    assert not flags[405, 2] and flags[406, 2]
    st = rt.status()
    assert st.sensor_fault.tolist() == want.tolist() and not st.healthy
    assert st.replaced.tolist() == rep.sum(axis=0).tolist()
    rt.reset()
    assert not rt.sensor_fault.any() and rt.replaced_count.sum() == 0


def test_a_poisoned_state_is_restored_from_the_last_good_one():
    lib, F, sup, y = loop()
    clean = switches(FaultTolerantRuntime(lib, F, sup), y)
    rt = FaultTolerantRuntime(lib, F, sup)
    for k in range(500):
        rt.step(y[k])
    good = rt.x.copy()
    rt.x[3] = np.nan                     # corrupt the filter state
    u = rt.step(y[500])
    assert np.all(u == 0.0) and rt.output_guard_count == 1
    assert np.array_equal(rt.x, good)    # restored (the corrupted step is discarded)
    rest = switches(rt, y[501:])
    assert [(k + 501, m) for k, m in rest] == clean
    # two bad steps in a row (an overflowing state): the state is zeroed
    rt.x[:] = 1e200
    rt.step(y[0])
    rt.x[:] = 1e200
    rt.step(y[0])
    assert rt.output_guard_count == 3 and np.all(rt.x == 0.0)


def test_commands_are_clipped_to_the_actuator_limit():
    lib, F, sup, y = loop()
    lim = np.array([0.01, 0.02, 0.05])
    rt = FaultTolerantRuntime(lib, F, sup, guard=Guard(actuator_limit=lim))
    U = np.array([rt.step(y[k]) for k in range(1000)])
    assert np.all(np.abs(U) <= lim)
    ref = np.clip(-3 * y[:1000], -lim, lim)  # static 3 I before the (later) switch
    assert np.allclose(U, ref, rtol=1e-12, atol=0)
    assert rt.clip_count == int(np.sum(np.abs(3 * y[:1000]) > lim))


def test_known_disturbance_is_guarded():
    from ftavc.fdi import design_beard_jones
    from ftavc.models import discretize

    F = design_beard_jones(discretize(beam(3), DT), ["u1", "u2"], disturbance="known")
    lib = static_library(3 * np.eye(3), [0, 1], dt=DT)
    rt = FaultTolerantRuntime(lib, F, Supervisor(threshold=0.5))
    assert rt.nd == 1
    for d in (np.nan, np.inf, 1e300, 0.1):
        rt.step(np.zeros(3), d=[d])
        assert np.all(np.isfinite(rt.residual)) and np.all(np.isfinite(rt.x))
    assert rt.status().disturbance_replaced.tolist() == [3]
    assert rt.nonfinite_count == 3


@pytest.mark.parametrize("bad", ["abc", ["a", 0, 0], [1.0, 2.0], np.zeros((3, 3)),
                                 [1j, 0, 0], None, {"y": 1}])
def test_step_rejects_non_numeric_and_wrong_shapes(bad):
    lib, F, sup, _ = loop()
    rt = FaultTolerantRuntime(lib, F, sup)
    with pytest.raises(ModelError, match="y must"):
        rt.step(bad)
    assert rt.k == 0


def test_step_accepts_lists_and_column_vectors():
    lib, F, sup, _ = loop()
    rt = FaultTolerantRuntime(lib, F, sup)
    a = rt.step([0.01, 0.0, 0.0])
    rt.reset()
    b = rt.step(np.array([[0.01], [0.0], [0.0]]))
    assert np.array_equal(a, b)


@pytest.mark.parametrize("th", [np.nan, np.inf, -1.0, 0.0, [0.5, np.nan], "x", []])
def test_supervisor_rejects_bad_thresholds_at_construction(th):
    with pytest.raises(ModelError, match="threshold"):
        Supervisor(threshold=th)
    with pytest.raises(ModelError, match="threshold_off"):
        Supervisor(threshold=0.5, threshold_off=np.nan)


def test_guard_and_runtime_configuration_errors():
    lib, F, sup, y = loop()
    for kw in ({"policy": "nan"}, {"full_scale": -1.0}, {"full_scale": np.nan},
               {"sensor_fault_after": 0}, {"actuator_limit": [1.0, 0.0]}, {"state_bound": np.inf}):
        with pytest.raises(ModelError):
            Guard(**kw)
    with pytest.raises(ModelError, match="contradicts"):
        FaultTolerantRuntime(lib, F, sup, guard=Guard(policy="hold"), nan_policy="zero")
    with pytest.raises(ModelError, match="full_scale"):
        FaultTolerantRuntime(lib, F, sup, guard=Guard(full_scale=[1.0, 2.0]))
    partial = {m: k for m, k in lib.items() if m.name != "u1+u2"}
    with pytest.raises(ModelError, match="u1\\+u2"):
        FaultTolerantRuntime(partial, F, sup)
    fs = full_scale_from(y, 10.0)
    assert np.allclose(fs, 10 * np.abs(y).max(axis=0))
    with pytest.raises(ModelError):
        full_scale_from(np.zeros((5, 3)))


def test_controller_state_carry_over_map():
    # dynamic controllers: 'keep' carries the state over a switch, 'reset' zeroes it
    import control

    lib, F, sup, y = loop()
    dyn = {m: control.ss([[0.9]], np.ones((1, 3)), np.ones((3, 1)) * 0.0,
                         np.asarray(k.D), DT) for m, k in lib.items()}
    for init, survives in (("keep", True), ("reset", False)):
        rt = FaultTolerantRuntime(dyn, F, sup, controller_init=init)
        seen = False
        for k in range(y.shape[0]):
            before = rt.n_switches
            xk = rt.x[0]
            rt.step(y[k])
            if rt.n_switches != before:
                want = 0.9 * xk + y[k].sum()
                assert rt.x[0] == pytest.approx(want if survives else 0.0, abs=1e-12)
                seen = True
        assert seen


# ---------------------------------------------------------------------- engine guard
@cache
def sampled_loop():
    from test_sim_helpers import discrete_bj_setup

    return discrete_bj_setup(1e-3, 0.05)


@pytest.mark.parametrize("policy", ["zero", "hold"])
def test_engine_guard_is_the_runtime_guard(policy):
    """The runtime fed with the engine's raw sensor record (NaN dropouts, out-of-range
    bias) replays the engine's commands and modes exactly: the block engine emulates
    replacement and clipping, it does not approximate them."""
    from ftavc.simulation import SensorBias, SensorDropout

    P, F, lib = sampled_loop()
    sup = Supervisor(threshold=0.3, policy="latch")
    guard = Guard(full_scale=0.14, actuator_limit=0.005, policy=policy, sensor_fault_after=30)
    faults = [SensorBias(sensor=0, bias=0.5, start=0.30, stop=0.32),
              SensorDropout(sensor=1, value="nan", start=0.5, stop=0.56),
              AdditiveFault(actuator=0, magnitude=1.0, start=1.0)]
    r = simulate(P, lib, F, sup, duration=1.5, faults=faults, guard=guard,
                 disturbance=Disturbance(rms=1.0, band=(5.0, 300.0)), seed=4)
    g = r.meta["guard"]
    assert g["out_of_range"][0] >= 20 and g["replaced"][1] >= 60 and sum(g["clipped"]) > 0
    assert g["sensor_fault"] == [False, True, False]
    assert np.all(np.abs(r.u_cmd) <= 0.005 + 1e-15) and r.n_switches >= 1
    assert np.isnan(r.y[520, 1]) and r.y[310, 0] > 0.14  # the raw record
    rt = FaultTolerantRuntime(lib, F, sup, guard=guard)
    modes = np.zeros(r.t.size, dtype=int)
    U = np.zeros_like(r.u_cmd)
    for k in range(r.t.size):
        modes[k] = rt.mode.code
        U[k] = rt.step(r.y[k])
    assert np.array_equal(modes, r.mode)
    assert np.allclose(U, r.u_cmd, rtol=0, atol=1e-9 * 0.005)
    st = rt.status()
    assert st.replaced.tolist() == g["replaced"] and rt.clip_count == sum(g["clipped"])
    assert st.sensor_fault.tolist() == g["sensor_fault"]


def test_engine_default_guard_leaves_runs_unchanged_and_counts_nan_dropouts():
    from ftavc.simulation import SensorDropout

    P, F, lib = sampled_loop()
    sup = Supervisor(threshold=0.3)
    kw = dict(duration=0.5, disturbance=Disturbance(rms=1.0, band=(5.0, 300.0)), seed=1,
              faults=[SensorDropout(sensor=2, value="nan", start=0.1, stop=0.2)])
    a = simulate(P, lib, F, sup, **kw)
    b = simulate(P, lib, F, sup, guard=Guard(full_scale=1e3, actuator_limit=1e3), **kw)
    assert np.array_equal(a.u_cmd, b.u_cmd) and np.array_equal(a.y, b.y, equal_nan=True)
    assert a.meta["guard"]["replaced"] == [0, 0, 100] and a.nonfinite_samples == 100
    assert a.meta["guard"]["sensor_fault"] == [False, False, True]


def test_engine_refuses_a_run_too_large_for_memory_before_allocating():
    from ftavc.exceptions import ResourceError
    from ftavc.simulation import Simulator

    P, F, lib = sampled_loop()
    sim = Simulator(P, lib, F, Supervisor(threshold=0.3))
    with pytest.raises(ResourceError, match="GiB"):
        sim.run(1e9)
