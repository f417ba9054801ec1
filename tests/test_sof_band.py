"""Band-limited disturbance criterion of the SOF design (issue 18, ``disturbance_band_hz``).

The defining property: the design's cost equals the squared H2 norm, computed
independently (python-control interconnection + ``control.norm(., 2)`` or a scipy Lyapunov
solve), of the closed loop from white ``w`` through a Butterworth low-pass (built here from
``scipy.signal.butter``) into the disturbance input, to ``z = [Q^{1/2} x; R^{1/2} u]``.
"""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest
import scipy.linalg as sla
import scipy.signal as sig

from ftavc.controllers import ControllerLibrary, output_feedback, state_weight
from ftavc.controllers._sof_shaping import shape_disturbance
from ftavc.exceptions import ModelError
from ftavc.models import discretize, plate_preset, preset
from test_sof_helpers import assert_same_gains

H2_RTOL = 1e-7  # cost vs independent squared H2 norm
FC = 600.0  # Hz: the plate-ftc disturbance band [0, 600] Hz


@pytest.fixture(scope="module")
def beam() -> control.StateSpace:
    return preset("m1", n_modes=4).statespace()


def _psd_root(M: np.ndarray) -> np.ndarray:
    w, V = np.linalg.eigh((M + M.T) / 2)
    return (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T


def _h2_squared(plant: control.StateSpace, K: np.ndarray, Q: np.ndarray, R: float,
                fc: float, dt: float | None = None) -> float:
    """||z||^2 from white w through Butterworth(2, fc) into d, loop u = -K y (independent)."""
    A, B, C = (np.asarray(x, float) for x in (plant.A, plant.B, plant.C))
    n, p = A.shape[0], C.shape[0]
    m = B.shape[1] - 1
    Cz = np.vstack([C, _psd_root(Q), np.zeros((m, n))])
    Dz = np.zeros((Cz.shape[0], 1 + m))
    Dz[p + n:, 1:] = np.sqrt(R) * np.eye(m)
    args = (A, B, Cz, Dz) if dt is None else (A, B, Cz, Dz, dt)
    Pz = control.ss(*args)
    Kfull = np.zeros((1 + m, Cz.shape[0]))
    Kfull[1:, :p] = K
    loop = control.feedback(Pz, Kfull, sign=-1)  # inputs r = [d; u_ref]
    G = loop[p:, 0]  # d -> z
    num, den = sig.butter(2, 2 * np.pi * fc, analog=True)
    F = control.ss(control.tf(num, den))
    if dt is not None:
        F = control.c2d(F, dt, "zoh")
    S = control.series(F, G)
    if dt is None:
        return float(control.norm(S, 2)) ** 2
    W = sla.solve_discrete_lyapunov(np.asarray(S.A), np.asarray(S.B) @ np.asarray(S.B).T)
    Cs, Ds = np.asarray(S.C), np.asarray(S.D)
    return float(np.trace(Cs @ W @ Cs.T) + np.trace(Ds @ Ds.T))


@pytest.mark.parametrize("which, dt", [("beam", None), ("beam", 2e-4), ("plate", None)])
def test_cost_is_h2_norm_of_shaped_loop(beam, which, dt):
    base = beam if which == "beam" else plate_preset("plate4", n_modes=10).statespace()
    P = base if dt is None else discretize(base, dt)
    Q = state_weight(P, Ws=1.0)
    # noise-free (the reference is the shaped loop alone; "auto" would add sensor noise
    # to the 5 kHz case: tests/test_sof_noise.py checks that composition)
    res = output_feedback(P, Q, 1e-2, disturbance_band_hz=FC, sensor_noise=None)
    assert res.converged
    h2 = _h2_squared(P, res.gain, Q, 1e-2, FC, dt)
    assert abs(res.cost - h2) <= H2_RTOL * h2
    # the augmented loop's poles are the plant loop's and the filter's: both stable
    key = "max_real_part" if dt is None else "spectral_radius"
    assert res.record["plant_loop"]["stable"]
    assert res.record[key] < (0.0 if dt is None else 1.0)
    A, B, C = (np.asarray(x, float) for x in (P.A, P.B, P.C))
    plant_poles = np.linalg.eigvals(A - B[:, 1:] @ res.gain @ C)
    num, den = sig.butter(2, 2 * np.pi * FC, analog=True)
    f_poles = np.roots(den) if dt is None else np.exp(np.roots(den) * dt)
    want = np.concatenate([plant_poles, f_poles])
    got = np.asarray(res.record["closed_loop_poles"])
    assert got.size == want.size
    gap = max(np.min(np.abs(got - w)) for w in want) + max(np.min(np.abs(want - g)) for g in got)
    assert gap <= 1e-8 * np.max(np.abs(want))


def test_sabotage_wrong_covariance_fails_h2_check(beam):
    """A design whose X0 is not B_w B_w^T of the augmented model (here the white X0 padded
    with zeros, i.e. the filter not driven) must fail the H2 check."""
    Q = state_weight(beam, Ws=1.0)
    sh = shape_disturbance(beam, FC)
    Bd = np.asarray(beam.B)[:, [0]]
    X0 = np.zeros((sh.n_plant + sh.n_filter,) * 2)
    X0[: sh.n_plant, : sh.n_plant] = Bd @ Bd.T
    bad = output_feedback(sh.sys, sh.weight(Q), 1e-2, X0=X0)
    h2 = _h2_squared(beam, bad.gain, Q, 1e-2, FC)
    assert abs(bad.cost - h2) > 1e-2 * h2


def test_wide_band_approaches_white_design(beam):
    """f_c far above every mode: the cost ratio band-limited / white tends to 1 (~1/f_c)."""
    Q = state_weight(beam, Ws=1.0)
    white = output_feedback(beam, Q, 1e-2, X0=np.asarray(beam.B)[:, [0]] @
                            np.asarray(beam.B)[:, [0]].T)
    errs = [abs(output_feedback(beam, Q, 1e-2, disturbance_band_hz=fc).cost / white.cost - 1)
            for fc in (1e4, 1e5, 1e6)]
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 1e-4


def test_library_matches_output_feedback(beam):
    lib = ControllerLibrary(beam, (0, 1), disturbance_band_hz=FC)
    res = output_feedback(beam, state_weight(beam, Ws=1.0), 1e-2, disturbance_band_hz=FC)
    K = -np.asarray(lib["none"].D)
    assert np.allclose(K, res.gain, rtol=1e-6, atol=1e-9 * np.max(np.abs(res.gain)))
    for m in lib.modes:
        r = lib.record(m)
        assert r["design_loop"]["stable"]
        if "iterations" in r:
            assert r["shaping"]["band_hz"] == FC and r["converged"]
    assert lib.design_plant.nstates == beam.nstates + 2
    white = ControllerLibrary(beam, (0, 1))
    assert white.design_plant is white.plant


def test_named_errors(beam):
    Q = state_weight(beam, Ws=1.0)
    with pytest.raises(ModelError, match="X0"):
        output_feedback(beam, Q, 1e-2, X0=np.eye(beam.nstates), disturbance_band_hz=FC)
    with pytest.raises(ModelError, match="positive"):
        shape_disturbance(beam, -1.0)
    with pytest.raises(ModelError, match="method='sof'"):
        ControllerLibrary(beam, (0,), "h2", disturbance_band_hz=FC)
    with pytest.raises(ModelError, match="stable"):
        shape_disturbance(beam, filt=control.ss([[1.0]], [[1.0]], [[1.0]], [[0.0]]))
    D = np.asarray(beam.D).copy()
    D[0, 0] = 1e-3
    fed = control.ss(beam.A, beam.B, beam.C, D, inputs=beam.input_labels,
                     outputs=beam.output_labels)
    with pytest.raises(ModelError, match="feed-through"):
        shape_disturbance(fed, FC)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ModelError, match="exactly one"):
            shape_disturbance(beam)


def test_scenario_key_reaches_the_library(beam):
    """``[controller] disturbance_band_hz``: default 0 = white (unchanged), 600 = shaped."""
    from ftavc.exceptions import ScenarioError
    from ftavc.studies import build, parse_scenario

    text = ('[study]\nname = "t-band"\n[controller]\ncontrol_weight = 0.01\n'
            'x0 = "disturbance"\n{extra}\n')
    c0 = parse_scenario(text.format(extra=""), "t.toml").settings["controller"]
    assert c0["disturbance_band_hz"] == 0.0
    c1 = dict(c0, disturbance_band_hz=FC)
    lib0, _ = build._design_library(c0, beam, [0, 1])
    lib1, rec1 = build._design_library(c1, beam, [0, 1])
    ref = ControllerLibrary(beam, (0, 1), Ws=1.0, R=0.01, disturbance_band_hz=FC)
    white = ControllerLibrary(beam, (0, 1), Ws=1.0, R=0.01)
    assert_same_gains(lib1, ref)
    assert_same_gains(lib0, white)
    with pytest.raises(ScenarioError, match="disturbance_band_hz"):
        build._design_library(dict(c1, x0="identity"), beam, [0, 1])
    # identified models (actuator feed-through) take the per-mode path: same criterion
    D = np.asarray(beam.D).copy()
    D[0, 1] = 1e-9
    fed = control.ss(beam.A, beam.B, beam.C, D, inputs=beam.input_labels,
                     outputs=beam.output_labels, states=beam.state_labels)
    lib2, _ = build._design_library(c1, fed, [0, 1])
    for m in ref.modes:
        assert np.allclose(np.asarray(lib2[m].D), np.asarray(ref[m].D), rtol=1e-6, atol=1e-9)
