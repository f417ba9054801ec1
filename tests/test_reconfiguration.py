"""Reconfiguration gain of the ftc studies (:func:`ftavc.studies.ftc._reconfiguration_gain`).

The metric compares, per fault mode, the nominal controller with the failed actuators'
commands dropped against the mode's own Levine-Athans controller, on the disturbance ->
all-sensors band RMS (``reconfiguration_gain_db``) and on sensor 1 alone
(``reconfiguration_gain_y1_db``). References here are independent: closed loops
``A + B_u K C`` assembled by hand, frequency responses by a dense complex solve per
frequency, design costs ``J = tr(C_z X C_z^T)`` from scipy's Lyapunov solver.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sl

from ftavc.controllers import ControllerLibrary
from ftavc.models import input_indices, preset
from ftavc.modes import FaultMode
from ftavc.studies import build, ftc

R = 0.01


def _library(n_modes: int) -> tuple:
    plant = preset("m1", n_modes=n_modes).with_damping(0.05).statespace()
    lib = ControllerLibrary(plant, monitored=(0, 1), method="sof", Ws=1.0, R=R,
                            X0="disturbance", structure="diagonal")
    return plant, {m: lib[m] for m in lib.modes}, lib


@pytest.fixture(scope="module")
def small():
    return _library(6)


def _matrices(plant):
    A, B, C = (np.asarray(x, float) for x in (plant.A, plant.B, plant.C))
    iu = input_indices(plant, "u")
    return A, B[:, input_indices(plant, "d")[:1]], B[:, iu], C


def _band_rms(plant, K: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Independent band RMS per sensor: dense complex solve at every frequency."""
    A, Bd, Bu, C = _matrices(plant)
    Acl = A + Bu @ K @ C
    n = A.shape[0]
    H = np.array([C @ np.linalg.solve(2j * np.pi * fi * np.eye(n) - Acl, Bd)[:, 0] for fi in f])
    return np.sqrt(np.mean(np.abs(H) ** 2, axis=0))


def _cost(plant, K: np.ndarray) -> float:
    """Levine-Athans criterion J = tr(P X0), X0 = B_d B_d^T, Q = C^T C (W_s = 1)."""
    A, Bd, Bu, C = _matrices(plant)
    Acl = A + Bu @ K @ C
    assert np.linalg.eigvals(Acl).real.max() < 0
    Cz = np.vstack([C, np.sqrt(R) * K @ C])
    X = sl.solve_continuous_lyapunov(Acl, -Bd @ Bd.T)
    return float(np.trace(Cz @ X @ Cz.T))


def _lost(K0: np.ndarray, mode: FaultMode) -> np.ndarray:
    K = K0.copy()
    K[list(mode.failed)] = 0.0
    return K


def _reference(plant, lib: dict, f: np.ndarray) -> tuple[dict, dict]:
    K0 = np.asarray(lib[FaultMode()].D, float)
    all_s, y1 = {}, {}
    for m, K in lib.items():
        if not m.failed:
            continue
        r_lost = _band_rms(plant, _lost(K0, m), f)
        r_own = _band_rms(plant, np.asarray(K.D, float), f)
        all_s[m.name] = 20 * np.log10(np.linalg.norm(r_lost) / np.linalg.norm(r_own))
        y1[m.name] = 20 * np.log10(r_lost[0] / r_own[0])
    return all_s, y1


def _check_against_reference(plant, lib: dict, f: np.ndarray) -> None:
    got = ftc._reconfiguration_gain(build._du(plant), lib, f)
    ref_all, ref_y1 = _reference(plant, lib, f)
    assert set(got["reconfiguration_gain_db"]) == set(ref_all) == {"u1", "u2", "u1+u2"}
    for name in ref_all:  # two code paths (balanced chunked solve vs dense solve): 1e-6 dB
        assert got["reconfiguration_gain_db"][name] == pytest.approx(ref_all[name], abs=1e-6)
        assert got["reconfiguration_gain_y1_db"][name] == pytest.approx(ref_y1[name], abs=1e-6)
    assert got["reconfiguration_gain_min_db"] == pytest.approx(min(ref_all.values()), abs=1e-6)
    assert got["reconfiguration_gain_y1_min_db"] == pytest.approx(min(ref_y1.values()),
                                                                  abs=1e-6)


def test_gain_matches_independent_band_rms(small):
    plant, lib, _ = small
    f = np.linspace(1.0, 600.0, 600)
    _check_against_reference(plant, lib, f)


def test_sabotaged_metric_is_caught(small, monkeypatch):
    """The comparison can fail: a metric that silently used sensor 1 for 'all sensors'."""
    plant, lib, _ = small
    f = np.linspace(1.0, 600.0, 600)
    real = ftc._band_rms_by_sensor
    monkeypatch.setattr(ftc, "_band_rms_by_sensor", lambda cl, f: real(cl, f)[:1])
    with pytest.raises(AssertionError):
        _check_against_reference(plant, lib, f)


def test_own_controller_is_optimal_for_its_criterion(small):
    """The defining property behind the metric: the mode's converged design has the lowest
    J among the gains available in that mode, so J(own) <= J(nominal, failed rows lost)."""
    plant, lib, full = small
    K0 = np.asarray(lib[FaultMode()].D, float)
    for m, K in lib.items():
        if not m.failed:
            continue
        assert full.record(m)["converged"]
        j_own = _cost(plant, np.asarray(K.D, float))
        assert j_own == pytest.approx(full.record(m)["cost"], rel=1e-3)
        assert j_own < _cost(plant, _lost(K0, m))


def test_demo_u2_trades_sensor1_for_the_criterion():
    """The demo plant (20 modes, 0-600 Hz): with u2 failed the u2 controller is worse on
    sensor 1 (about -9.5 dB) but better on the design criterion (J 5511 vs 6130) and on
    all sensors together (about +1.0 dB): sensor 1 alone is not what the design optimises.
    With u1 failed the band RMS of all sensors is 0.7 dB worse although J is 15 % lower:
    J (X0 = B_d B_d^T, a white disturbance) is ~97 % made above the 600 Hz band."""
    plant, lib, full = _library(20)
    f = np.linspace(1.0, 1000.0, 3000)
    f = f[f <= 600.0]
    got = ftc._reconfiguration_gain(build._du(plant), lib, f)
    u2 = FaultMode((1,))
    K0 = np.asarray(lib[FaultMode()].D, float)
    j_lost, j_own = _cost(plant, _lost(K0, u2)), _cost(plant, np.asarray(lib[u2].D, float))
    assert j_own < 0.95 * j_lost
    assert got["reconfiguration_gain_y1_db"]["u2"] == pytest.approx(-9.47, abs=0.1)
    assert got["reconfiguration_gain_db"]["u2"] == pytest.approx(1.0, abs=0.1)
    assert got["reconfiguration_gain_db"]["u1"] == pytest.approx(-0.73, abs=0.1)
    for m in (FaultMode((0,)), u2, FaultMode((0, 1))):
        assert _cost(plant, np.asarray(lib[m].D, float)) < _cost(plant, _lost(K0, m))
