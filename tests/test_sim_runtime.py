"""Per-sample runtime: same decisions as the block engine, NaN guard."""

from dataclasses import replace

import numpy as np
import pytest

from ftavc.exceptions import ModelError
from ftavc.fdi import design_beard_jones
from ftavc.modes import FaultMode
from ftavc.runtime import FaultTolerantRuntime
from ftavc.simulation import AdditiveFault, Disconnect, simulate
from ftavc.supervisor import Probing, Supervisor
from test_sim_helpers import discrete_bj_setup

DT = 1e-3


def setup():
    P, F, lib = discrete_bj_setup(DT, 0.05)
    sup = Supervisor(threshold=0.3, policy="probe", probing=Probing(amplitude=0.2, dwell=0.2))
    return P, F, lib, sup


@pytest.mark.parametrize("min_dwell", [0.0, 0.1])
def test_runtime_replays_the_engine_decisions_exactly(min_dwell):
    P, F, lib, sup = setup()
    sup = replace(sup, min_dwell=min_dwell)
    x0 = np.r_[np.zeros(3), 0.02 * np.ones(3)]
    r = simulate(P, lib, F, sup, duration=3.0, x0=x0,
                 faults=[Disconnect(actuator=0, start=0.5, stop=1.5),
                         AdditiveFault(actuator=1, start=2.0, stop=2.5)])
    assert r.meta["sampled"] and r.n_switches >= 3
    rt = FaultTolerantRuntime(lib, F, sup)
    modes = np.zeros(r.t.size, dtype=int)
    u = np.zeros_like(r.u_cmd)
    res = np.zeros_like(r.residual)
    for k in range(r.t.size):
        modes[k] = rt.mode.code
        u[k] = rt.step(r.y[k])
        res[k] = rt.residual
    assert np.array_equal(modes, r.mode)
    assert np.allclose(u, r.u_cmd, rtol=0, atol=1e-9 * np.abs(r.u_cmd).max())
    assert np.allclose(res, r.residual, rtol=0, atol=1e-9)
    assert rt.n_switches == r.n_switches
    if min_dwell:
        assert np.diff(r.switch_samples).min() >= round(min_dwell / DT)


@pytest.mark.parametrize("policy", ["zero", "hold"])
def test_nan_and_inf_never_reach_an_actuator(policy):
    _, F, lib, sup = setup()
    rt = FaultTolerantRuntime(lib, F, sup, nan_policy=policy)
    rng = np.random.default_rng(0)
    y = rng.standard_normal((400, 3)) * 0.1
    y[100:150, 0] = np.nan
    y[200, :] = [np.inf, -np.inf, np.nan]
    last = None
    for k in range(y.shape[0]):
        u = rt.step(y[k])
        assert np.all(np.isfinite(u))
        if k == 120:
            assert rt.last_guarded.tolist() == [True, False, False]
            last = u
    assert rt.nonfinite_count == 50 + 3
    assert last is not None and np.all(np.isfinite(rt.residual))


def test_runtime_rejects_continuous_filters_and_bad_sizes():
    P, _, lib, sup = setup()
    Fc = design_beard_jones(P, ["u1", "u2"])
    with pytest.raises(ModelError, match="discrete"):
        FaultTolerantRuntime(lib, Fc, sup)
    _, F, lib, sup = setup()
    rt = FaultTolerantRuntime(lib, F, sup, initial_mode=FaultMode((0,)))
    assert rt.mode == FaultMode((0,))
    with pytest.raises(ModelError, match="entries"):
        rt.step(np.zeros(2))
