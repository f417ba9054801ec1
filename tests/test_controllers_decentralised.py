"""Decentralised (block-diagonal) H2 controllers (ftavc.controllers.decentralised).

References independent of the design code: python-control's ``StateSpace.lft`` and
``control.norm(p=2)`` for the closed loop and its H2 norm, the centralised H2 optimum
(:func:`ftavc.controllers.h2_design`, a lower bound on every controller's cost), the
frequency response of the controller for its structure, and hand-closed loops for the
undetected failures.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from ftavc.controllers import ControllerLibrary, generalized_plant, h2_design
from ftavc.controllers.decentralised import (
    collocated_pairs,
    decentralised_h2,
    decentralised_h2_design,
)
from ftavc.exceptions import ModelError
from ftavc.models import discretize, preset


@pytest.fixture(scope="module")
def beam():
    return preset("m1", n_modes=3).statespace()


@pytest.fixture(scope="module")
def beam20():
    return preset("m1", n_modes=20).statespace()


def _cost(P, K, nmeas, ncon) -> float:
    """||T_zw||_2 by python-control (lower LFT, Lyapunov-based norm)."""
    return float(control.norm(P.lft(K, ncon, nmeas), p=2))


def _offdiag_gain(K, pairs: list[int]) -> float:
    """max |K_kj(jw)| over j != pairs[k] on a frequency grid, relative to the max."""
    w = np.logspace(0, 4, 25)
    H = np.stack([K(1j * x) if not K.isdtime(strict=True)
                  else K(np.exp(1j * x * K.dt)) for x in w])
    mask = np.ones(H.shape[1:], bool)
    for k, s in enumerate(pairs):
        mask[k, s] = False
    return float(np.max(np.abs(H[:, mask])) / np.max(np.abs(H)))


@pytest.mark.parametrize("discrete", [False, True])
def test_block_diagonal_cost_between_centralised_and_open_loop(beam, discrete):
    plant = discretize(beam, 1e-3) if discrete else beam
    P, nmeas, ncon = generalized_plant(plant, R=1e-2, noise=1e-2)
    pairs = collocated_pairs(plant, [0, 1, 2])
    assert pairs == [0, 1, 2]
    K, rec = decentralised_h2_design(P, nmeas, ncon, pairs)
    Kc, crec = h2_design(P, nmeas, ncon)
    dec, cen = _cost(P, K, nmeas, ncon), _cost(P, Kc, nmeas, ncon)
    open_loop = _cost(P, control.ss([], [], [], np.zeros((ncon, nmeas)),
                                    *([plant.dt] if discrete else [])), nmeas, ncon)
    # the design's own cost agrees with python-control's
    assert rec["cost"] == pytest.approx(dec, rel=1e-6)
    # decentralised >= centralised optimum (a lower bound), and well below open loop
    assert cen <= dec * (1 + 1e-9)
    assert dec < 0.6 * open_loop
    # structure: u_k depends on y_k only
    assert _offdiag_gain(K, pairs) < 1e-12
    # sabotage of the structure check: the centralised controller is not block diagonal
    assert _offdiag_gain(Kc, pairs) > 1e-3
    # the loop is stable
    cl = P.lft(K, ncon, nmeas)
    eig = np.linalg.eigvals(cl.A)
    assert (np.max(np.abs(eig)) < 1) if discrete else (np.max(eig.real) < 0)


def test_cost_never_increases_and_last_loop_is_optimal(beam):
    P, nmeas, ncon = generalized_plant(beam, R=1e-2, noise=1e-2)
    pairs = [0, 1, 2]
    K, rec = decentralised_h2_design(P, nmeas, ncon, pairs, sweeps=2)
    h = np.asarray(rec["cost_history"])
    assert h.size == 1 + 2 * ncon and np.all(np.diff(h) <= 1e-9 * h[:-1])
    K1, rec1 = decentralised_h2_design(P, nmeas, ncon, pairs, sweeps=1)
    assert rec["cost"] <= rec1["cost"] * (1 + 1e-9)  # a second sweep helps (or not hurts)
    # the last loop designed is H2-optimal for its channel given the others: scaling
    # its output by 1 +- 10 % (a sabotaged design) costs more
    base = _cost(P, K1, nmeas, ncon)
    last = ncon - 1
    for f in (0.9, 1.1):
        C, D = np.array(K1.C), np.array(K1.D)
        C[last] *= f
        D[last] *= f
        assert _cost(P, control.ss(K1.A, K1.B, C, D), nmeas, ncon) > base * (1 + 1e-6)


def test_wrapper_reports_ratio_and_pairs(beam):
    K, rec = decentralised_h2(beam, [0, 2])
    assert rec["pairs"] == ["u1-y1", "u3-y3"]
    assert rec["cost_ratio"] >= 1.0 - 1e-9 and rec["cost_ratio"] < 1.5
    assert K.noutputs == 2 and K.ninputs == 3
    with pytest.raises(ModelError, match="sensor_of"):
        P, nm, nc = generalized_plant(beam)
        decentralised_h2_design(P, nm, nc, [0, 0, 1])
    with pytest.raises(ModelError, match="sweeps"):
        decentralised_h2_design(P, nm, nc, [0, 1, 2], sweeps=0)
    with pytest.raises(ModelError, match="working actuator"):
        decentralised_h2(beam, [])


def test_library_undetected_failures_checked_by_hand(beam, beam20):
    lib = ControllerLibrary(beam, monitored=(0, 1), method="h2-decentralised",
                            evaluation=beam20)
    assert [m.name for m in lib.modes] == ["none", "u1", "u2", "u1+u2"]
    for m in lib.modes:
        K = lib[m]
        rec = lib.record(m)
        assert rec["design_loop"]["stable"]
        # failed actuators' rows are zero; working rows use their own sensor only
        H = K(1j * 2 * np.pi * 40.0)
        for a in m.failed:
            assert np.all(H[a] == 0)
        off = H - np.diag(np.diag(H))
        assert np.max(np.abs(off)) <= 1e-12 * max(np.max(np.abs(H)), 1e-300)
        assert set(rec["undetected_failures"]) == {
            x.name for x in lib.modes if x.failed and not set(x.failed) & set(m.failed)}
    # hand-closed loop: the nominal controller while u1 has failed undetected
    K = lib["none"]
    B = np.array(beam.B, float)
    iu = [list(beam.input_labels).index(f"u{k}") for k in (1, 2, 3)]
    B[:, iu[0]] = 0.0
    A, C = np.asarray(beam.A, float), np.asarray(beam.C, float)
    Bu = B[:, iu]
    Acl = np.block([[A + Bu @ np.asarray(K.D) @ C, Bu @ np.asarray(K.C)],
                    [np.asarray(K.B) @ C, np.asarray(K.A)]])
    mre = float(np.max(np.linalg.eigvals(Acl).real))
    entry = lib.record("none")["undetected_failures"]["u1"]
    assert entry["max_real_part"] == pytest.approx(mre, rel=1e-6, abs=1e-9)
    assert entry["stable"] == (mre < 0)
    # measured on m1 (3-mode design, 20-mode evaluation): every undetected-failure loop
    # of the decentralised H2 library is stable, on both plants, and no spillover
    assert lib.undetected_unstable == []
    assert not any(lib.spillover.values())


def test_centralised_h2_library_has_unstable_undetected_loops(beam, beam20):
    """The contrast the decentralised library is for (fails if the check goes blind):
    the centralised H2 library on the same plants loses loops with u1+u2 failed."""
    lib = ControllerLibrary(beam, monitored=(0, 1), method="h2", evaluation=beam20)
    assert "plant u1+u2 / ctrl none" in lib.undetected_unstable
