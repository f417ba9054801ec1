"""Issue 20: ``build_deployment`` -- the study's loop as a deployable runtime + plant."""

from __future__ import annotations

import numpy as np
import pytest

from ftavc.exceptions import FtavcError, ScenarioError
from ftavc.runtime import FaultTolerantRuntime
from ftavc.studies.deploy import build_deployment
from ftavc.studies.runner import scenario_text


@pytest.fixture(scope="module")
def demo():
    return build_deployment("demo", quick=True)


def test_demo_is_deployed_as_its_sampled_data_loop(demo):
    assert isinstance(demo.runtime, FaultTolerantRuntime)
    assert demo.name == "demo" and demo.seed == 0 and demo.dt == pytest.approx(2e-4)
    assert demo.sampled_from_continuous and "sampled-data" in demo.notes[0]
    assert demo.plant.isdtime(strict=True) and demo.plant.dt == demo.dt
    assert list(demo.plant.output_labels) == ["y1", "y2", "y3"]
    assert {"u1", "u2", "u3"} <= set(demo.plant.input_labels)
    # continuous detection eigenvalues -1500, -1800 rad/s mapped to z = exp(lambda dt)
    assert demo.settings["fdi"]["eigenvalues"] == pytest.approx(
        [np.exp(-1500 * 2e-4), np.exp(-1800 * 2e-4)], rel=1e-14)
    assert len(demo.thresholds) == 2 and all(t > 0 for t in demo.thresholds)
    assert [e.actuator for e in demo.fault_events] == [0, 1]
    # true plant = exact ZOH: its transition matrix has the beam's 40 poles inside |z| < 1
    assert np.max(np.abs(np.linalg.eigvals(np.asarray(demo.plant.A)))) < 1


def test_closed_loop_record_equals_the_study_simulator(demo):
    """The per-sample closed loop of the deployed runtime and its ZOH plant
    (:func:`ftavc.export.closed_loop_record`) against the study's simulator
    (:func:`ftavc.simulation.engine.simulate`, lifted blocks: another code path) on the
    same loop, deterministic inputs (two additive step faults, no noise): same sensor
    signals and raw residuals to rounding, same switching samples."""
    from ftavc.export import closed_loop_record
    from ftavc.simulation.engine import simulate
    from ftavc.simulation.faults import AdditiveFault
    from ftavc.studies import build
    from ftavc.studies.runner import Context

    plant, _ = build.simulated_plant(demo.settings, Context("/tmp/ftavc-deploy-test",
                                                            progress=False))
    f = [AdditiveFault(actuator=0, magnitude=0.5, start=0.05),
         AdditiveFault(actuator=1, magnitude=0.5, start=0.1)]
    n = 1000
    res = simulate(plant, demo.library, demo.monitor, demo.supervisor,
                   duration=n * demo.dt, faults=f, seed=0)
    rec = closed_loop_record(demo.runtime, demo.plant, n, faults=f, disturbance_rms=0.0,
                             noise_rms=0.0, glitches=False)
    R = np.asarray(res.residual_raw)[:n]
    assert np.max(np.abs(R - rec["residual_raw"])) <= 1e-9 * np.max(np.abs(R))
    assert np.max(np.abs(res.y[:n] - rec["y"])) <= 1e-9 * np.max(np.abs(res.y))
    # engine: mode in force at sample i; record: switched at step i (new mode from i+1)
    em = np.asarray(res.mode)[:n + 1]
    assert list(np.flatnonzero(np.diff(em))) == list(np.flatnonzero(rec["switched"]))
    assert rec["switched"].sum() == 2


def test_fresh_runtime_is_the_same_loop(demo):
    rt2 = demo.new_runtime()
    y = np.random.default_rng(0).standard_normal((200, 3)) * 0.1
    demo.runtime.reset()
    a = np.array([demo.runtime.step(v) for v in y])
    b = np.array([rt2.step(v) for v in y])
    assert np.array_equal(a, b)


def test_m3_discrete_is_deployed_as_is():
    dep = build_deployment("m3-discrete", quick=True)
    assert not dep.sampled_from_continuous and dep.dt == pytest.approx(1 / 2500)
    assert dep.plant.isdtime(strict=True) and dep.plant.dt == pytest.approx(dep.dt)
    assert dep.runtime._nkmax > 0  # dynamic H2 controllers


def test_refusals_are_named_errors(tmp_path):
    with pytest.raises(ScenarioError, match="unknown study"):
        build_deployment("no-such-study")
    with pytest.raises(ScenarioError, match="no fault-tolerant loop"):
        build_deployment("sysid")
    text = scenario_text("demo").replace('method = "beard_jones"', 'method = "parity"')
    p = tmp_path / "parity.toml"
    p.write_text(text)
    with pytest.raises(FtavcError, match="observer library"):
        build_deployment(p)


@pytest.mark.slow
def test_unstable_sampled_loop_is_refused_before_calibration():
    """plate-ftc's SOF library (designed on 30 of 100 plate modes) sampled at 5 kHz
    does not stabilise the 100-mode plate: a named error, not NaN thresholds."""
    with pytest.raises(ScenarioError, match="do not stabilise the true plant"):
        build_deployment("plate-ftc", quick=True)


def test_no_reconfiguration_is_deployed_as_studied(tmp_path, demo):
    """``[controller] reconfigure = false`` (Chapter IV: detection only) reaches the deployed
    runtime as in the study: the nominal controller in every fault mode."""
    text = scenario_text("demo").replace("[controller]\n", "[controller]\nreconfigure = false\n", 1)
    p = tmp_path / "frozen.toml"
    p.write_text(text)
    dep = build_deployment(p, quick=True)
    nominal = [m for m in dep.library if not m.failed][0]
    K0 = np.asarray(dep.library[nominal].D)
    assert all(np.array_equal(np.asarray(K.D), K0) for K in dep.library.values())
    # the reconfiguring deployment of the same scenario does switch controllers
    assert not all(np.array_equal(np.asarray(K.D), np.asarray(demo.library[nominal].D))
                   for K in demo.library.values())
