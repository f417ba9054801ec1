"""Structured (decentralised) Levine-Athans SOF and the undetected-failure loops.

Defining properties: the diagonal gain is exactly diagonal and a *constrained*
stationary point (finite differences of an independently computed cost vanish along
the free entries, not along the others); nested structures give ordered costs; for
collocated strain-rate pairs the diagonal library keeps every loop -- matched and
"fault happened, not yet detected" -- stable, while the full library's
undetected-failure record reports the known unstable loop on 20 modes.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from ftavc.analysis.switching import closed_loop_modes
from ftavc.controllers import ControllerLibrary, output_feedback, state_weight
from ftavc.exceptions import DesignError, ModelError
from ftavc.models import preset
from ftavc.models.signals import input_indices


def _beam(n_modes: int):
    sys = preset("m1", n_modes=n_modes).statespace()
    Bd = np.asarray(sys.B)[:, input_indices(sys, "d")]
    return sys, state_weight(sys, Ws=1.0), Bd @ Bd.T


@pytest.fixture(scope="module")
def libs20():
    sys = preset("m1", n_modes=20).statespace()
    return sys, {st: ControllerLibrary(sys, (0, 1), structure=st)
                 for st in (None, "diagonal")}


def _cost(sys, Q, R, X0, K) -> float:
    """Independent cost tr(P X0) (scipy Lyapunov, balanced coordinates)."""
    iu = input_indices(sys, "u")
    A = np.asarray(sys.A)
    B = np.asarray(sys.B)[:, iu]
    C = np.asarray(sys.C)
    _, (s, _) = sla.matrix_balance(A, permute=False, separate=True)
    Ab, Bb, Cb = A * s[None, :] / s[:, None], B / s[:, None], C * s[None, :]
    Qb = s[:, None] * (Q + C.T @ K.T @ (R * np.eye(len(iu))) @ K @ C) * s[None, :]
    Ac = Ab - Bb @ K @ Cb
    assert np.max(np.linalg.eigvals(Ac).real) < 0
    P = sla.solve_continuous_lyapunov(Ac.T, -Qb)
    return float(np.sum(P * (X0 / s[:, None] / s[None, :])))


@pytest.mark.parametrize("n_modes", [3, 20])
def test_diagonal_sof_converges(n_modes):
    sys, Q, X0 = _beam(n_modes)
    full = output_feedback(sys, Q, 1e-2, X0=X0)
    diag = output_feedback(sys, Q, 1e-2, X0=X0, structure="diagonal")
    rec = diag.record
    assert rec["converged"] and rec["rel_gradient"] <= 1e-6, rec["stop_reason"]
    assert rec["structure"] == "diagonal" and rec["free_entries"] == 3
    np.testing.assert_array_equal(rec["structure_mask"], np.eye(3, dtype=bool))
    K = diag.gain
    assert np.all(K[~np.eye(3, dtype=bool)] == 0.0)  # exactly diagonal
    assert np.all(np.diag(K) > 0)  # positive collocated gains (passive)
    hist = np.asarray(rec["cost_history"])
    assert np.all(np.diff(hist) <= 0)
    assert rec["max_real_part"] < 0
    # constrained optimum: never below the full optimum
    assert full.record["structure"] == "full" and full.record["free_entries"] == 9
    assert diag.cost >= full.cost * (1 - 1e-12)
    print(f"\n{n_modes} modes: J_full = {full.cost:.6g}, J_diag = {diag.cost:.6g} "
          f"(+{100 * (diag.cost / full.cost - 1):.3f} %)")


def test_diagonal_is_constrained_stationary_point():
    sys, Q, X0 = _beam(3)
    res = output_feedback(sys, Q, 1e-2, X0=X0, structure="diagonal")
    K = res.gain
    J0 = _cost(sys, Q, 1e-2, X0, K)
    assert J0 == pytest.approx(res.cost, rel=1e-9)
    h = 1e-4
    fd = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            E = np.zeros((3, 3))
            E[i, j] = h
            fd[i, j] = (_cost(sys, Q, 1e-2, X0, K + E) - _cost(sys, Q, 1e-2, X0, K - E)) / (2 * h)
    off = np.abs(fd[~np.eye(3, dtype=bool)]).max()
    assert off > 1e-3  # the unconstrained gradient does not vanish ...
    assert np.abs(np.diag(fd)).max() < 1e-6 * off  # ... its projection does


def test_mask_structure_nested_costs():
    sys, Q, X0 = _beam(3)
    tri = np.tril(np.ones((3, 3), bool))
    costs = {}
    for name, st in (("full", None), ("tri", tri), ("diag", "diagonal")):
        r = output_feedback(sys, Q, 1e-2, X0=X0, structure=st)
        assert r.converged and np.all(np.diff(r.record["cost_history"]) <= 0)
        costs[name] = r.cost
        if name == "tri":
            assert r.record["structure"] == "mask" and r.record["free_entries"] == 6
            assert np.all(r.gain[~tri] == 0.0)
    assert costs["full"] <= costs["tri"] * (1 + 1e-12)
    assert costs["tri"] <= costs["diag"] * (1 + 1e-12)
    # a structured start is kept structured; full-mask array = unconstrained
    r = output_feedback(sys, Q, 1e-2, X0=X0, structure=np.ones((3, 3), bool))
    assert r.record["structure"] == "full" and r.cost == pytest.approx(costs["full"],
                                                                       rel=1e-9)


def test_structure_errors():
    sys, Q, X0 = _beam(3)
    with pytest.raises(ModelError, match="structure"):
        output_feedback(sys, Q, 1e-2, X0=X0, structure="banded")
    with pytest.raises(ModelError, match="mask"):
        output_feedback(sys, Q, 1e-2, X0=X0, structure=np.ones((2, 3), bool))
    with pytest.raises(ModelError, match="no free entry"):
        output_feedback(sys, Q, 1e-2, X0=X0, structure=np.zeros((3, 3), bool))
    with pytest.raises(ModelError, match="outside the gain structure"):
        output_feedback(sys, Q, 1e-2, X0=X0, K0=np.ones((3, 3)), structure="diagonal")
    with pytest.raises(ModelError, match="method='sof'"):
        ControllerLibrary(sys, (0, 1), method="h2", structure="diagonal")
    with pytest.raises(ModelError, match="actuators x sensors"):
        ControllerLibrary(sys, (0, 1), structure=np.eye(2, dtype=bool))


def _nine_loops(sys, lib):
    sw = closed_loop_modes(sys, lib, "reconfiguration")
    return {lm.name: float(np.max(np.linalg.eigvals(lm.A).real)) for lm in sw.modes}


def test_diagonal_library_all_loops_stable(libs20):
    sys, libs = libs20
    lib = libs["diagonal"]
    assert lib.undetected_unstable == []
    loops = _nine_loops(sys, lib)
    assert len(loops) == 9 and max(loops.values()) < 0, loops
    n_undetected = 0
    for mode in lib.modes:
        rec = lib.record(mode)
        assert rec["structure"] == "diagonal" or not rec.get("working")
        K = np.asarray(lib[mode].D)
        assert np.all(K[~np.eye(3, dtype=bool)] == 0.0)
        assert rec["design_loop"]["stable"]
        for extra, e in rec["undetected_failures"].items():
            n_undetected += 1
            assert e["stable"] and not e["unstable"]
            name = f"plant {e['plant']} / ctrl {mode.name}"
            assert e["max_real_part"] == pytest.approx(loops[name], rel=1e-6, abs=1e-9)
            assert e["additional_failed"] == extra.split("+")
    assert n_undetected == 5  # 4 matched + 5 undetected = the 9 loops
    summ = lib.summary()
    assert summ["structure"] == "diagonal" and summ["undetected_failure_unstable"] == []
    # the diagonal library is stable for any subset of disconnected actuators, u3 too
    from ftavc.controllers.library import _disconnect, loop_poles

    for mode in lib.modes:
        assert loop_poles(_disconnect(sys, [2]), lib[mode])["stable"]


def test_full_library_reports_unstable_undetected_loop(libs20):
    sys, libs = libs20
    full, diag = libs[None], libs["diagonal"]
    assert full.undetected_unstable == ["plant u2 / ctrl none"]
    e = full.record("none")["undetected_failures"]["u2"]
    assert not e["stable"] and e["unstable"] and e["plant"] == "u2"
    assert 200.0 < e["max_real_part"] < 2000.0  # +518 1/s (docs/notes/switching.md)
    loops = _nine_loops(sys, full)
    assert e["max_real_part"] == pytest.approx(loops["plant u2 / ctrl none"], rel=1e-6)
    assert sum(v >= 0 for v in loops.values()) == 1
    summ = full.summary()
    assert summ["undetected_failure_unstable"] == ["plant u2 / ctrl none"]
    entry = next(m for m in summ["modes"] if m["name"] == "none")
    assert entry["undetected_failures"]["u2"]["stable"] is False
    with pytest.raises(DesignError, match="undetected"):
        ControllerLibrary(sys, (0, 1), strict=True)
    # price of the passive structure: cost per mode, constrained >= full
    pen = {}
    for mode in full.modes:
        cf, cd = full.record(mode)["cost"], diag.record(mode)["cost"]
        assert cd >= cf * (1 - 1e-12)
        pen[mode.name] = 100 * (cd / cf - 1)
    print("\n20-mode cost penalty of diagonal vs full (%):",
          {k: round(v, 2) for k, v in pen.items()})
    assert max(pen.values()) < 50.0  # a modest price, not a different design


def test_structure_mask_per_mode_rows():
    sys = preset("m1", n_modes=3).statespace()
    mask = np.eye(3, dtype=bool)
    mask[2, 1] = True  # u3 also sees y2
    lib = ControllerLibrary(sys, (0, 1), structure=mask)
    K = np.asarray(lib["u1"].D)
    assert np.all(K[~mask] == 0.0) and np.all(K[0] == 0.0)
    assert lib.record("u1")["structure_mask"].shape == (2, 3)
    assert lib.record("u1")["converged"]
