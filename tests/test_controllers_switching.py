"""Switching stability of a controller library: dwell-time bound and common quadratic
Lyapunov function (:func:`ftavc.analysis.switching_stability`, merged from the former
``ftavc.controllers.switching``)."""

from __future__ import annotations

import numpy as np
import pytest

from ftavc.analysis import (
    SwitchedSystem,
    common_lyapunov,
    dwell_time_bound,
    switching_stability,
)
from ftavc.controllers import ControllerLibrary


def _cqlf(As):
    return common_lyapunov(SwitchedSystem.from_matrices(As))


def _dwell(As):
    return dwell_time_bound(SwitchedSystem.from_matrices(As)).details["tau_seconds"]


def test_cqlf_known_cases():
    # classic pair: each stable, but switching between them can diverge -> no CQLF
    A1 = np.array([[-0.1, 1.0], [-10.0, -0.1]])
    A2 = np.array([[-0.1, 10.0], [-1.0, -0.1]])
    assert _cqlf([A1, A2]).verdict == "not proven"
    assert 0 < _dwell([A1, A2]) < np.inf
    # symmetric negative definite pair: P = I works
    B1, B2 = -np.eye(2), -np.diag([1.0, 3.0])
    assert _cqlf([B1, B2]).verdict == "proven"
    assert _dwell([B1]) == 0.0  # one mode: mu = 1


def test_library_switching_report():
    lib = ControllerLibrary.from_preset("m1", n_modes=3, monitored=(0, 1))
    rep = switching_stability(lib)
    assert rep["modes"] == ["none", "u1", "u2", "u1+u2"]
    # measured for this library: a common quadratic Lyapunov function is found; its
    # necessary condition, checked independently from the closed loops: every mode stable
    assert rep["cqlf"]["status"] == "proven" and rep["cqlf"]["margin"] > 0
    for m in lib.modes:
        assert np.max(np.linalg.eigvals(np.asarray(lib.closed_loop(m).A)).real) < 0, m
    assert rep["dwell_time"]["dwell"] > 0
    libd = ControllerLibrary.from_preset("m1", n_modes=3, dt=1 / 2000, antialias=(600.0, 4))
    repd = switching_stability(libd)
    assert repd["dwell_time"]["unit"] == "samples"
    assert repd["dwell_time"]["dwell_s"] == pytest.approx(repd["dwell_time"]["dwell"] / 2000,
                                                          rel=1e-12)
