"""Stability under switching (ftavc.analysis.switching): checks that can fail."""

from __future__ import annotations

import json

import control
import numpy as np
import pytest
import scipy.linalg as sla

from ftavc.analysis import (
    SwitchedSystem,
    check_switching_stability,
    closed_loop_modes,
    common_lyapunov,
    dwell_time_bound,
    falsify_switching,
    mode_stability,
)
from ftavc.analysis import switching as sw
from ftavc.exceptions import ModelError
from ftavc.modes import FaultMode, all_modes

# Liberzon, "Switching in Systems and Control" (2003), Sec. 1.1.3: both stable, the
# switched system is not (switching on the quadrants).
A1 = np.array([[-0.1, 1.0], [-2.0, -0.1]])
A2 = np.array([[-0.1, 2.0], [-1.0, -0.1]])
# both have A + A' = -2 I: P = I is a common quadratic Lyapunov function
B1 = np.array([[-1.0, 2.0], [-2.0, -1.0]])
B2 = np.array([[-1.0, -3.0], [3.0, -1.0]])

needs_cvxpy = pytest.mark.skipif(not sw.cvxpy_available(), reason="cvxpy not installed")


def _rho(M):
    return float(np.max(np.abs(np.linalg.eigvals(M))))


# ----------------------------------------------------------------------- textbook pairs
def test_liberzon_pair_individually_stable_but_switching_unstable():
    S = SwitchedSystem.from_matrices([A1, A2])
    a = mode_stability(S)
    assert a.verdict == "proven"
    assert a.details["modes"][0]["abscissa"] == pytest.approx(-0.1)
    d = falsify_switching(S, 0.5)
    assert d.verdict == "unstable"
    assert "unstable switching sequence found" in d.message
    u = d.details["unstable_sequence"]
    assert sorted(u["sequence"]) == ["A1", "A2"]
    # independent: the monodromy matrix of the reported holds grows
    h1, h2 = u["holds_s"]
    first = {"A1": A1, "A2": A2}
    M = sla.expm(first[u["sequence"][1]] * h2) @ sla.expm(first[u["sequence"][0]] * h1)
    assert _rho(M) == pytest.approx(u["rho"], rel=1e-9)
    assert _rho(M) > 1.0
    x = np.array([1.0, 0.0])
    for _ in range(20):
        x = M @ x
    assert np.linalg.norm(x) > 100.0
    # a short hold is too fast to destabilise it (both systems barely move)
    assert falsify_switching(S, 0.05, dwell_multiples=(1.0,)).verdict == "not proven"


@needs_cvxpy
def test_liberzon_pair_has_no_cqlf():
    S = SwitchedSystem.from_matrices([A1, A2])
    b = common_lyapunov(S)
    assert b.verdict == "not proven"
    assert "P" not in b.data
    # and it proves that none exists: theorem-of-alternatives certificate, checked here
    assert b.details["no_cqlf_certificate"] is True
    Z1, Z2 = b.data["Z"]
    assert min(np.linalg.eigvalsh(Z1)[0], np.linalg.eigvalsh(Z2)[0]) >= -1e-12
    S_ = A1 @ Z1 + Z1 @ A1.T + A2 @ Z2 + Z2 @ A2.T
    assert np.linalg.eigvalsh((S_ + S_.T) / 2)[0] > 0
    # <P, S_> = -sum <Q_i, Z_i> must then be > 0 for any P > 0: e.g. the per-mode Lyapunov P
    for A in (A1, A2):
        P = sla.solve_continuous_lyapunov(A.T, -np.eye(2))
        assert np.trace(P @ S_) > 0


@needs_cvxpy
@pytest.mark.parametrize("dt", [None, 0.1])
def test_known_cqlf_pair_passes_and_p_is_validated(dt):
    S = SwitchedSystem.from_matrices([B1, B2])
    if dt is not None:
        S = S.discretize(dt)
    b = common_lyapunov(S)
    assert b.verdict == "proven", b.message
    P = b.data["P"]
    assert np.all(np.linalg.eigvalsh(P) > 0)
    for A in (m.A for m in S.modes):
        L = A.T @ P @ A - P if dt else A.T @ P + P @ A
        assert np.max(np.linalg.eigvalsh((L + L.T) / 2)) < 0
    # CQLF + identity jumps: no dwell needed
    c = dwell_time_bound(S, common_P=P, use_lmi=False)
    assert c.details["tau_seconds"] == pytest.approx(0.0, abs=1e-12)


def test_cqlf_with_jumps_must_not_increase_at_switch():
    # P = I works for the flows, but a jump that doubles the state breaks any CQLF
    S = SwitchedSystem.from_matrices([B1, B2], jumps={(0, 1): 2 * np.eye(2)})
    if sw.cvxpy_available():
        assert common_lyapunov(S).verdict == "not proven"
    c = dwell_time_bound(S, use_lmi=False)
    # mu >= 4 from the jump (V(2x) = 4 V(x) for any P), decay of V at most 2 (A + A' = -2I)
    assert c.details["mu"] >= 4.0 - 1e-9
    assert c.details["tau_seconds"] >= np.log(4.0) / 2.0 - 1e-9


# ----------------------------------------------------------------------- dwell time
def _simulate_switching(S, dwells, order, x0):
    """Switching signal with given dwell times; returns V_sigma at switching instants."""
    x = np.asarray(x0, float)
    states = []
    for k, (i, h) in enumerate(zip(order, dwells)):
        if k:
            x = S.jump(order[k - 1], i) @ x
        states.append((i, x.copy()))
        x = S.transition(i, h) @ x
    return states, x


@pytest.mark.parametrize("dt", [None, 0.05])
def test_dwell_bound_respected_by_brute_force(dt):
    S = SwitchedSystem.from_matrices([A1, A2])
    if dt is not None:
        S = S.discretize(dt)
    c = dwell_time_bound(S, use_lmi=False)
    assert c.verdict == "proven"
    tau = c.details["tau_seconds"]
    Ps = c.data["P"]
    # the falsification search finds instability at 1 s: the bound must lie above it
    assert falsify_switching(S, 1.0).verdict == "unstable"
    assert tau > 1.0
    # every periodic sequence at or above the bound is stable
    assert falsify_switching(S, tau, dwell_multiples=(1.0, 1.2, 1.5, 2.0)).verdict != "unstable"
    # random switching signals with dwell >= tau: V at switching instants decreases
    # (the defining property of the Hespanha-Morse argument) and the state decays
    rng = np.random.default_rng(3)
    for trial in range(30):
        n_sw = 12
        order = [int(trial % 2)]
        for _ in range(n_sw - 1):
            order.append(1 - order[-1])
        dwells = tau * (1.0 + rng.random(n_sw))
        if dt is not None:
            dwells = np.ceil(dwells / dt).astype(int)
        x0 = rng.normal(size=2)
        states, xT = _simulate_switching(S, dwells, order, x0)
        V = [float(x @ Ps[i] @ x) for i, x in states]
        assert all(b < a for a, b in zip(V, V[1:])), V
        assert np.linalg.norm(xT) < np.linalg.norm(x0)


@needs_cvxpy
def test_dwell_lmi_not_worse_and_validated():
    S = SwitchedSystem.from_matrices([A1, A2], jumps={(0, 1): np.diag([1.0, 0.5]),
                                                      (1, 0): np.diag([0.5, 1.0])})
    plain = dwell_time_bound(S, use_lmi=False)
    best = dwell_time_bound(S, use_lmi=True)
    assert best.details["tau_seconds"] <= plain.details["tau_seconds"] + 1e-12
    for P, A in zip(best.data["P"], (A1, A2)):
        assert np.all(np.linalg.eigvalsh(P) > 0)
        L = A.T @ P + P @ A
        assert np.max(np.linalg.eigvalsh(L)) < 0


# ----------------------------------------------------------------------- closed loops
def _beam(n):
    from ftavc.models import preset

    return preset("m1", n_modes=n).statespace()


def _dynamic_library(seed=0):
    rng = np.random.default_rng(seed)
    lib = {}
    for m in all_modes((0, 1)):
        K = 0.2 * np.eye(3)
        K[list(m.failed)] = 0.0
        Ck = rng.normal(size=(3, 2))
        Ck[list(m.failed)] = 0.0
        lib[m] = control.ss(-50 * np.eye(2), rng.normal(size=(2, 3)), Ck, -K)
    return lib


def test_closed_loops_match_the_simulator_configurations():
    from ftavc.simulation import Simulator

    P, lib = _beam(3), _dynamic_library()
    S = closed_loop_modes(P, lib, "all")
    assert len(S) == 16
    sim = Simulator(P, lib, None, None, dt=1e-3)
    for lm in S.modes:
        g = tuple(0.0 if i in lm.plant_mode.failed else 1.0 for i in range(3))
        cfg = sim.config(lm.controller_mode, 0, g, (1.0,) * 3, (0.0,) * 3, (0,))
        assert cfg.sizes[:2] == (lm.n_plant, lm.n_controller)
        assert np.allclose(cfg.Phi, sla.expm(lm.A * 1e-3), rtol=0, atol=1e-12)


def test_scenarios_and_jump_rules():
    P, lib = _beam(3), _dynamic_library()
    matched = closed_loop_modes(P, lib, "matched")
    rec = closed_loop_modes(P, lib, "reconfiguration")
    assert [m.name for m in matched.modes] == [f"plant {m} / ctrl {m}" for m in all_modes((0, 1))]
    # undetected faults: plant F strictly containing controller M (5 loops) + 4 matched
    assert len(rec) == 9
    assert all(set(m.controller_mode.failed) <= set(m.plant_mode.failed) for m in rec.modes)
    i = rec.names.index("plant u1 / ctrl none")
    j = rec.names.index("plant u1 / ctrl u1")
    k = rec.names.index("plant u1+u2 / ctrl none")
    npl = rec.modes[i].n_plant
    # plant change only: identity; controller change, reset: controller state zeroed
    assert np.array_equal(rec.jump(i, k), np.eye(npl + 2))
    Jr = rec.jump(i, j)
    assert np.array_equal(Jr[:npl, :npl], np.eye(npl)) and not Jr[npl:].any()
    keep = closed_loop_modes(P, lib, controller_init="keep")
    assert np.array_equal(keep.jump(i, j), np.eye(npl + 2))
    # bumpless: the new controller reproduces the last command (least squares)
    bl = closed_loop_modes(P, lib, controller_init="bumpless")
    x = np.random.default_rng(1).normal(size=npl + 2)
    S_old = bl.modes[i].S
    my = 3
    y, u_prev = S_old[:my] @ x, S_old[my:] @ x
    Ak, Bk, Ck, Dk = (np.asarray(M, float) for M in (lib[FaultMode((0,))].A,
                                                     lib[FaultMode((0,))].B,
                                                     lib[FaultMode((0,))].C,
                                                     lib[FaultMode((0,))].D))
    xk = (bl.jump(i, j) @ x)[npl:]
    resid = Ck @ xk + Dk @ y - u_prev
    target = u_prev - Dk @ y
    lsq = np.linalg.lstsq(Ck, target, rcond=None)[0]
    assert np.allclose(xk, lsq)
    assert np.linalg.norm(resid) <= np.linalg.norm(target) + 1e-12


def test_bad_input_is_named():
    P = _beam(3)
    lib = _dynamic_library()
    with pytest.raises(ModelError, match="scenario"):
        closed_loop_modes(P, lib, "sometimes")
    with pytest.raises(ModelError, match="controller_init"):
        closed_loop_modes(P, lib, controller_init="smooth")
    bad = dict(lib)
    bad[FaultMode()] = control.ss([], [], [], np.zeros((2, 3)))
    with pytest.raises(ModelError, match="expected all 3 sensors"):
        closed_loop_modes(P, bad)
    with pytest.raises(ModelError, match="square"):
        SwitchedSystem.from_matrices([np.ones((2, 3))])


def test_unstable_loop_is_reported_unstable():
    S = SwitchedSystem.from_matrices([A1, -A1 + 0.0])  # -A1 has eigenvalues +0.1 +- j
    assert mode_stability(S).verdict == "unstable"
    assert falsify_switching(S, 1.0).verdict == "unstable"
    assert dwell_time_bound(S).verdict == "unstable"


def test_without_cvxpy_graceful(monkeypatch):
    from ftavc.analysis import systems

    monkeypatch.setattr(systems, "cvxpy_available", lambda: False)
    S = SwitchedSystem.from_matrices([B1, B2])
    assert common_lyapunov(S).verdict == "not checked: cvxpy missing"
    rep = check_switching_stability(S, min_dwell=0.1)
    assert rep.checks["b"].verdict == "not checked: cvxpy missing"
    assert rep.verdict == "proven"  # the dwell bound (0 for this pair) still proves it


# ----------------------------------------------------------------------- the beam
def _sof_library(P):
    """One Levine-Athans SOF gain per mode (R = 1, X0 = I: lower gains than the
    ControllerLibrary default) over monitored u1, u2, failed rows zero."""
    from ftavc.controllers import output_feedback, state_weight, static_controller
    from ftavc.models import input_indices

    iu = input_indices(P, "u")
    lib = {}
    for mode in all_modes((0, 1)):
        work = mode.working(3)
        res = output_feedback(P[:, [iu[i] for i in work]], state_weight(P, Ws=1.0), R=1.0)
        assert res.record["converged"]
        K = np.zeros((3, 3))
        K[work] = res.gain
        lib[mode] = static_controller(K)
    return lib


@pytest.mark.parametrize("n_modes", [3, 20])
def test_beam_controller_library(n_modes):
    """The project's SOF ControllerLibrary (defaults, not tuned) on the beam."""
    from ftavc.controllers import ControllerLibrary, closed_loop
    from ftavc.models import input_indices
    from ftavc.supervisor import Supervisor

    P = _beam(n_modes)
    lib = ControllerLibrary(P, monitored=(0, 1))
    sup = Supervisor(threshold=1.0)
    # the CQLF LMI at 40 states takes minutes: see benchmarks/switching_check.py
    rep = check_switching_stability(P, lib, supervisor=sup, lmi_max_states=12)
    assert rep.min_dwell == sup.debounce
    S = rep.system
    assert len(S) == 9
    # independent loop construction: the library's own closed_loop on a plant whose
    # failed actuators' columns are zero (disconnected)
    iu = input_indices(P, "u")
    for m, row in zip(S.modes, rep.checks["a"].details["modes"]):
        B = np.array(P.B, float)
        B[:, [iu[k] for k in m.plant_mode.failed]] = 0.0
        Pf = control.ss(P.A, B, P.C, P.D, inputs=P.input_labels, outputs=P.output_labels)
        ev = np.linalg.eigvals(np.asarray(closed_loop(Pf, lib[m.controller_mode]).A, float))
        assert np.max(ev.real) == pytest.approx(row["abscissa"], rel=1e-6, abs=1e-6)
    a, b, c, d = (rep.checks[k] for k in "abcd")
    if a.verdict == "unstable":  # a loop the supervisor passes through is unstable
        assert rep.verdict == "unstable" and d.verdict == "unstable"
        assert all(v > 0 for v in a.details["e_folding_ms"].values())
        assert c.verdict == "unstable"
    else:
        tau = c.details["tau_seconds"]
        assert c.verdict == "proven" and 0 <= tau < 10.0
        # consistency: no periodic sequence at the guaranteed dwell may be unstable
        assert falsify_switching(S, max(tau, 1e-3), max_length=3).verdict != "unstable"
        if b.verdict == "proven":  # validate the CQLF independently
            Pm = b.data["P"]
            assert np.all(np.linalg.eigvalsh(Pm) > 0)
            for m in S.modes:
                L = m.A.T @ Pm + Pm @ m.A
                assert np.max(np.linalg.eigvalsh((L + L.T) / 2)) < 0
            assert rep.verdict == "proven" and tau == 0.0
        else:
            assert rep.verdict == ("proven" if sup.debounce >= tau else "not proven")
    s = rep.summary()
    json.dumps(s)
    assert s["verdict"] == rep.verdict
    assert "switching stability" in rep.report()


def test_sampled_data_loops_match_simulator_and_run_discrete_checks():
    from ftavc.controllers import static_controller
    from ftavc.simulation import Simulator

    P = _beam(3)
    dt = 2e-4
    lib = {}
    for m in all_modes((0, 1)):
        K = 0.2 * np.eye(3)
        K[list(m.failed)] = 0.0
        lib[m] = static_controller(K, dt)
    S = closed_loop_modes(P, lib)
    assert S.discrete and S.dt == dt
    sim = Simulator(P, lib, None, None)
    for lm in S.modes:
        g = tuple(0.0 if i in lm.plant_mode.failed else 1.0 for i in range(3))
        cfg = sim.config(lm.controller_mode, 0, g, (1.0,) * 3, (0.0,) * 3, (0,))
        assert np.allclose(cfg.Phi, lm.A, rtol=0, atol=1e-13)
    rep = check_switching_stability(S, min_dwell=0.002)
    assert rep.checks["a"].verdict == "proven"
    c = rep.checks["c"]
    # discrete bound: counted in samples of dt
    assert c.details["tau_samples"] is not None
    assert c.details["tau_seconds"] == pytest.approx(c.details["tau_samples"] * dt)
    assert rep.checks["d"].details["holds_s"][0] == pytest.approx(0.002)
    json.dumps(rep.summary())


@needs_cvxpy
@pytest.mark.slow
def test_beam_20_modes_cqlf_lmi_on_two_loops():
    """The LMI path on the real 40-state plant (nominal loop + undetected u1 fault):
    a CQLF is found and validated here (~15-30 s with Clarabel)."""
    P = _beam(20)
    S = closed_loop_modes(P, _sof_library(P), "reconfiguration")
    pair = SwitchedSystem([S.modes[S.names.index("plant none / ctrl none")],
                           S.modes[S.names.index("plant u1 / ctrl none")]])
    b = common_lyapunov(pair)
    assert b.verdict == "proven", b.message
    # independent validation in the record's scaled coordinates and the decay rate
    Pt, T = b.data["P_scaled"], b.data["T"]
    assert np.linalg.eigvalsh(Pt)[0] > 0
    for m in pair.modes:
        At = np.linalg.solve(T, m.A @ T)
        L = At.T @ Pt + Pt @ At
        assert np.max(sla.eigh((L + L.T) / 2, Pt, eigvals_only=True)) < 0
    assert b.details["common_decay_rate_per_s"] > 0.5
