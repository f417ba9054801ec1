"""Shared builders for the simulation/supervisor tests (no tests here).

``plain_bj`` is an independent first-order Beard-Jones filter (fault directions = the
actuator columns b_i, ``L = (A B - B Lam)(C B)^-1``), used to test the engine without
relying on ``ftavc.fdi``; ``velocity_library`` is a static velocity-feedback library
(collocated, so every mode's continuous loop is stable).
"""

from __future__ import annotations

from functools import cache

import control
import numpy as np

from ftavc.controllers import static_library
from ftavc.models import input_indices, preset
from ftavc.modes import all_modes


def plain_bj(sys: control.StateSpace, lam: float = -200.0, monitored=(0, 1)) -> control.StateSpace:
    A, B, C = (np.asarray(m) for m in (sys.A, sys.B, sys.C))
    iu = input_indices(sys, "u")
    Bu = B[:, iu]
    m = len(iu)
    CB = C @ Bu
    Lam = lam * np.eye(m)
    L = (A @ Bu - Bu @ Lam) @ np.linalg.inv(CB)
    # unit DC gain in fault units: continuous -Lam (CB)^-1, discrete (I - Lam)(CB)^-1
    S = (np.eye(m) - Lam) if sys.dt else -Lam
    M = (S @ np.linalg.inv(CB))[list(monitored)]
    k = len(monitored)
    ins = [f"u{i + 1}" for i in range(m)] + [f"y{i + 1}" for i in range(C.shape[0])]
    return control.ss(A - L @ C, np.hstack([Bu, L]), -M @ C,
                      np.hstack([np.zeros((k, m)), M]), sys.dt if sys.dt else 0,
                      inputs=ins, outputs=[f"f{i + 1}" for i in range(k)])


def velocity_library(m: int, gain: float, monitored=(0, 1), dt=None) -> dict:
    """Collocated velocity feedback ``u = -gain y`` per fault mode (failed rows zeroed)."""
    return static_library(gain * np.eye(m), monitored, dt)


@cache
def beam(n_modes: int) -> control.StateSpace:
    return preset("m1", n_modes=n_modes).statespace()


@cache
def sof_library(n_modes: int, R: float = 0.1, monitored=(0, 1)) -> dict:
    """Levine-Athans static output feedback per fault mode (issue 3's
    ``output_feedback``), designed on the plant with the failed actuators removed and
    embedded as a full (all sensors -> all actuators) gain with zero rows."""
    from ftavc.controllers import output_feedback, state_weight

    P = beam(n_modes)
    iu = input_indices(P, "u")
    m = len(iu)
    Q = state_weight(P, 1.0)
    out = {}
    for mode in all_modes(monitored):
        work = [i for i in range(m) if i not in mode.failed]
        sub = control.ss(P.A, np.asarray(P.B)[:, [iu[i] for i in work]], P.C,
                         np.zeros((P.noutputs, len(work))),
                         inputs=[f"u{i + 1}" for i in work], outputs=list(P.output_labels))
        res = output_feedback(sub, Q, R)
        K = np.zeros((m, P.noutputs))
        K[work, :] = np.asarray(res.gain)
        out[mode] = control.ss(np.zeros((0, 0)), np.zeros((0, P.noutputs)), np.zeros((m, 0)), -K)
    return out


def scan_all(sup, raw: np.ndarray, names=("u1", "u2"), dt: float = 1e-3, chunk=None):
    """Drive the supervisor kernel like the engine: restart after every switch.

    ``chunk`` feeds the samples in pieces (as the block engine does). Returns the
    continuous residual, discrete bits, mode codes and the ``(sample, mode)`` switches.
    """
    st = sup.bind(list(names), raw.shape[1]).new_state(dt)
    n = raw.shape[0]
    c = np.zeros((n, raw.shape[1]))
    b = np.zeros((n, raw.shape[1]), np.int8)
    m = np.zeros(n, np.int64)
    pos, switches = 0, []
    while pos < n:
        end = n if chunk is None else min(n, pos + chunk)
        i = st.scan(raw[pos:end], c[pos:end], b[pos:end], m[pos:end])
        if i < 0:
            pos = end
            continue
        switches.append((pos + i + 1, st.mode))
        pos += i + 1
    return c, b, m, switches


@cache
def discrete_bj_setup(dt: float = 1e-3, gain: float = 0.05):
    """3-mode beam, its ZOH Beard-Jones filter (u1, u2; disturbance ignored), a discrete
    velocity-feedback library: the shared fixture of the runtime and dwell tests."""
    from ftavc.fdi import design_beard_jones
    from ftavc.models import discretize

    P = beam(3)
    F = design_beard_jones(discretize(P, dt), ["u1", "u2"], disturbance="ignore")
    return P, F, velocity_library(3, gain, dt=dt)
