"""H2 design: continuous vs control.h2syn, discrete vs the Riccati optimum, guards."""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg as sla

from ftavc.controllers import (
    closed_loop_lft,
    generalized_plant,
    h2_controller,
    h2_design,
    h2_norm,
    output_feedback,
    state_weight,
    static_controller,
)
from ftavc.exceptions import DesignError, ModelError
from ftavc.models import add_antialiasing, discretize, preset

FS = 2000.0


def _balanced(P):
    A = np.asarray(P.A)
    _, (s, _) = sla.matrix_balance(A, permute=False, separate=True)
    return control.ss(A * s / s[:, None], np.asarray(P.B) / s[:, None], np.asarray(P.C) * s,
                      P.D)


@pytest.mark.parametrize("n_modes", [3, 20])
def test_continuous_matches_h2syn(n_modes):
    P, nm, nc = generalized_plant(preset("m1", n_modes=n_modes).statespace(), noise=1e-2)
    K, rec = h2_design(P, nm, nc)
    ours = h2_norm(closed_loop_lft(P, K, nm, nc))
    Kref = control.h2syn(_balanced(P), nm, nc)  # python-control directly
    ref = h2_norm(closed_loop_lft(P, Kref, nm, nc))
    assert abs(ours - ref) <= 1e-6 * ref
    assert abs(ours - rec["optimal_norm"]) <= 1e-6 * ours  # Riccati optimum
    K2, rec2 = h2_design(P, nm, nc, method="riccati")
    assert abs(rec2["norm"] - ours) <= 1e-6 * ours
    assert K.dt == 0 and rec["max_real_part"] < 0


@pytest.mark.parametrize("n_modes", [3, 20])
def test_discrete_optimal_and_beats_static_gains(n_modes):
    sd = discretize(add_antialiasing(preset("m1", n_modes=n_modes).statespace()), 1 / FS)
    P, nm, nc = generalized_plant(sd, noise=1e-2)
    K = h2_controller(P, nm, nc)
    assert K.dt == pytest.approx(1 / FS)
    _, rec = h2_design(P, nm, nc)
    norm = h2_norm(closed_loop_lft(P, K, nm, nc))
    assert abs(norm - rec["optimal_norm"]) <= 1e-6 * norm
    assert rec["riccati_residual"]["X"] < 1e-10 and rec["riccati_residual"]["Y"] < 1e-10
    # any stabilising static gain does no better: SOF optimum on the same plant + scalings
    plant_u = sd[:, ["u1", "u2", "u3"]]
    sof = output_feedback(plant_u, state_weight(plant_u, 1.0), 1.0).gain  # R as in P
    for K_static in (sof, 0.5 * sof, 2.0 * sof, np.zeros_like(sof)):
        Ks = static_controller(K_static, 1 / FS)
        cl = closed_loop_lft(P, Ks, nm, nc)
        if np.max(np.abs(np.linalg.eigvals(np.asarray(cl.A)))) < 1:
            assert h2_norm(cl) >= norm * (1 - 1e-9)


@pytest.mark.parametrize("d11,d22", [(0.0, 0.0), (0.3, 0.0), (0.0, 0.5), (0.3, 0.5)])
def test_discrete_feedthrough_cases(d11, d22):
    rng = np.random.default_rng(7)
    n = 5
    A = rng.normal(size=(n, n))
    A = 0.9 * A / np.max(np.abs(np.linalg.eigvals(A)))
    B = rng.normal(size=(n, 3))
    C = rng.normal(size=(3, n))
    D = np.array([[d11, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, d22]])
    P = control.ss(A, B, C, D, 0.01)
    K, rec = h2_design(P, 1, 1)
    norm = h2_norm(closed_loop_lft(P, K, 1, 1))
    assert abs(norm - rec["optimal_norm"]) <= 1e-9 * norm
    assert rec["loop_shifted"] == (d22 != 0)
    # impulse-response energy as an independent H2 norm
    cl = closed_loop_lft(P, K, 1, 1)
    Acl, Bcl, Ccl, Dcl = (np.asarray(x) for x in (cl.A, cl.B, cl.C, cl.D))
    x, tot = Bcl.copy(), float(np.sum(Dcl**2))
    for _ in range(3000):
        tot += float(np.sum((Ccl @ x) ** 2))
        x = Acl @ x
    assert np.sqrt(tot) == pytest.approx(norm, rel=1e-9)


def test_guards():
    s = preset("m1", n_modes=3).statespace()
    P, nm, nc = generalized_plant(s)
    Pd, _, _ = generalized_plant(discretize(s, 1e-3))
    with pytest.raises(DesignError, match="ignores dt"):
        h2_design(Pd, nm, nc, method="h2syn")
    A, B, C, D = (np.asarray(x) for x in (P.A, P.B, P.C, P.D))
    D11 = D.copy()
    D11[0, 0] = 1.0
    with pytest.raises(DesignError, match="D11 = 0"):
        h2_controller(control.ss(A, B, C, D11), nm, nc)
    D12 = D.copy()
    D12[:, -1] = 0.0
    with pytest.raises(DesignError, match="D12 must have full column rank"):
        h2_controller(control.ss(A, B, C, D12), nm, nc)
    with pytest.raises(DesignError, match="D21 must have full row rank"):
        h2_controller(generalized_plant(s, noise=0.0)[0], nm, nc)
    # unstable mode the actuators cannot reach
    n = A.shape[0]
    Au = np.block([[A, np.zeros((n, 1))], [np.zeros((1, n)), np.ones((1, 1))]])
    Bu = np.vstack([B, np.zeros((1, B.shape[1]))])
    Cu = np.hstack([C, np.ones((C.shape[0], 1))])
    with pytest.raises(DesignError, match="not stabilisable"):
        h2_controller(control.ss(Au, Bu, Cu, D), nm, nc)
    with pytest.raises(ModelError, match="actuators"):
        generalized_plant(s, actuators=[5])
    with pytest.raises(DesignError, match="unstable"):
        h2_norm(control.ss(Au, Bu, Cu, D))


def test_filter_riccati_cache_and_plate_library_against_h2syn():
    """The library reuses the filter Riccati solution across modes (it does not depend
    on the working actuators); every controller still equals control.h2syn's optimum
    (independent SB10HD), and a cached solve gives the record of a fresh one."""
    from ftavc.controllers import ControllerLibrary
    from ftavc.models import plate_preset

    plant = plate_preset("plate4", n_modes=12).statespace()
    lib = ControllerLibrary(plant, (0, 1), "h2")
    for mode in lib.modes:
        working = mode.working(4)
        P, nm, nc = generalized_plant(plant, R=1e-2, actuators=working)
        Kref = control.h2syn(_balanced(P), nm, nc)
        ref = h2_norm(closed_loop_lft(P, Kref, nm, nc))
        assert abs(lib.record(mode)["norm"] - ref) <= 1e-6 * ref, mode.name
    cache: dict = {}
    P, nm, nc = generalized_plant(plant, R=1e-2, actuators=[1, 2, 3])
    _, r1 = h2_design(P, nm, nc, cache=cache)
    P2, _, nc2 = generalized_plant(plant, R=1e-2, actuators=[2, 3])
    _, r2 = h2_design(P2, nm, nc2, cache=cache)
    _, r3 = h2_design(P2, nm, nc2)
    assert len(cache) == 1  # one filter equation shared
    assert r2["riccati"]["Y"] == r1["riccati"]["Y"]
    assert abs(r2["norm"] - r3["norm"]) <= 1e-10 * r3["norm"]
    assert r2["riccati_residual"]["Y"] < 1e-12


def test_solve_care_method_order_guard():
    from ftavc.lti import solve_care

    A = -np.eye(2)
    B = np.ones((2, 1))
    X1, i1 = solve_care(A, B, np.eye(2), np.eye(1), methods=("slycot.sb02md",))
    X2, i2 = solve_care(A, B, np.eye(2), np.eye(1), methods=("scipy",))
    assert i1.method.startswith("slycot.sb02md") and i2.method.startswith("scipy")
    np.testing.assert_allclose(X1, X2, rtol=1e-12)
    with pytest.raises(ModelError, match="methods"):
        solve_care(A, B, np.eye(2), np.eye(1), methods=("lapack",))
