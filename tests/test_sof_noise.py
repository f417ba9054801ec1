"""Sensor-noise criterion of the SOF design (issue 18, ``sensor_noise`` / ``noise_band_hz``).

The defining property: the design's cost equals the squared H2 norm of the closed loop
built here independently with python-control (``control.feedback`` of the plant with
``u = -K (C x + v)``, the noise filter as an explicit state-space block joined by
``control.series``/``control.append``), evaluated by a scipy Lyapunov solve including the
direct term ``tr(R K V K^T)``. No code of :mod:`ftavc.controllers._sof_noise` is used by
the reference.
"""

from __future__ import annotations

import importlib
import json
import warnings

import control
import numpy as np
import pytest
import scipy.linalg as sla
import scipy.signal as sig

from ftavc.controllers import ControllerLibrary, output_feedback, state_weight
from ftavc.exceptions import ModelError
from ftavc.models import discretize, plate_preset, preset
from ftavc.models.signals import input_indices
from test_sof_helpers import assert_same_gains

H2_RTOL = 1e-9  # design cost vs the independent squared H2 norm
DT = 2e-4  # s: the plate studies' 5 kHz sampling
BAND = 1000.0  # Hz: sensor-noise bandwidth of the continuous designs
R = 1e-2


@pytest.fixture(scope="module")
def beam() -> control.StateSpace:
    return preset("m1", n_modes=3).statespace()


def _plant(name: str, dt: float | None) -> control.StateSpace:
    base = (preset("m1", n_modes=3) if name == "beam"
            else plate_preset("plate4", n_modes=10)).statespace()
    return base if dt is None else discretize(base, dt)


def _psd_root(M: np.ndarray) -> np.ndarray:
    w, V = np.linalg.eigh((M + M.T) / 2)
    return (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T


def _disturbance_cov(P: control.StateSpace) -> np.ndarray:
    Bd = np.asarray(P.B, float)[:, input_indices(P, "d")]
    return Bd @ Bd.T


def _loop(P: control.StateSpace, K: np.ndarray, Q: np.ndarray) -> control.StateSpace:
    """Closed loop ``[d; v] -> [Q^{1/2} x; R^{1/2} u]`` with ``u = -K (C x + v)``."""
    A, B, C = (np.asarray(x, float) for x in (P.A, P.B, P.C))
    idd, iu = input_indices(P, "d"), input_indices(P, "u")
    n, p, m, nd = A.shape[0], C.shape[0], len(iu), len(idd)
    Bz = np.hstack([B[:, idd], np.zeros((n, p)), B[:, iu]])  # inputs d, v, u
    Cz = np.vstack([_psd_root(Q), np.zeros((m, n)), C])  # outputs zx, zu, y + v
    Dz = np.zeros((n + m + p, nd + p + m))
    Dz[n:n + m, nd + p:] = np.sqrt(R) * np.eye(m)
    Dz[n + m:, nd:nd + p] = np.eye(p)
    Pz = control.ss(A, Bz, Cz, Dz, *(() if not P.isdtime(strict=True) else (P.dt,)))
    Kfull = np.zeros((nd + p + m, n + m + p))
    Kfull[nd + p:, n + m:] = K
    return control.feedback(Pz, Kfull, sign=-1)[: n + m, : nd + p]


def _h2sq(S: control.StateSpace, discrete: bool) -> float:
    """Squared H2 norm by a scipy Lyapunov solve, in diagonally balanced coordinates
    (``scipy.linalg.matrix_balance``: a plate's modal ``A`` spans decades and the
    unbalanced solve loses ~4e-9 relative on the 10-mode plate)."""
    A, B, C, D = (np.asarray(x, float) for x in (S.A, S.B, S.C, S.D))
    _, (sc, _) = sla.matrix_balance(A, permute=False, separate=True)
    A, B, C = A * sc[None, :] / sc[:, None], B / sc[:, None], C * sc[None, :]
    if discrete:
        W = sla.solve_discrete_lyapunov(A, B @ B.T)
        return float(np.trace(C @ W @ C.T) + np.trace(D @ D.T))
    assert np.max(np.abs(D), initial=0.0) == 0.0  # finite H2 norm
    W = sla.solve_continuous_lyapunov(A, -B @ B.T)
    return float(np.trace(C @ W @ C.T))


def _gain(D: np.ndarray, dt: float | None) -> control.StateSpace:
    k = D.shape[0]
    args = (np.zeros((0, 0)), np.zeros((0, k)), np.zeros((k, 0)), D)
    return control.ss(*args) if dt is None else control.ss(*args, dt)


def ref_cost(P: control.StateSpace, K: np.ndarray, Q: np.ndarray, sigma: object,
             band: float | None = None, dist_band: float | None = None,
             direct: bool = True) -> float:
    """Independent ``E[x'Qx + u'Ru]`` (discrete: per sample) of the noisy loop.

    ``sigma``: noise RMS per sensor; ``band``: first-order noise bandwidth (Hz; the
    filter ``sigma sqrt(2a) / (s + a)`` as an explicit block, exactly sampled when
    discrete); ``dist_band``: 2nd-order Butterworth on ``d`` (scipy.signal.butter);
    ``direct=False`` drops the ``tr(R K V K^T)`` term (sabotage only).
    """
    discrete = P.isdtime(strict=True)
    G = _loop(P, K, Q)
    p = P.noutputs
    s = np.broadcast_to(np.asarray(sigma, float), (p,))
    nd = len(input_indices(P, "d"))
    if band is None:
        Fv = _gain(np.diag(s), P.dt if discrete else None)
    else:
        a = 2 * np.pi * band
        if discrete:
            phi = np.exp(-a * P.dt)
            Fv = control.ss(phi * np.eye(p), np.diag(s) * np.sqrt(1 - phi**2),
                            np.eye(p), np.zeros((p, p)), P.dt)
        else:
            Fv = control.ss(-a * np.eye(p), np.diag(s) * np.sqrt(2 * a), np.eye(p),
                            np.zeros((p, p)))
    if dist_band is None:
        Fd = _gain(np.eye(nd), P.dt if discrete else None)
    else:
        num, den = sig.butter(2, 2 * np.pi * dist_band, analog=True)
        Fd = control.ss(control.tf(num, den))
        Fd = control.c2d(Fd, P.dt, "zoh") if discrete else Fd
    S = control.series(control.append(Fd, Fv), G)
    J = _h2sq(S, discrete)
    if not direct:
        Dv = np.asarray(S.D, float)
        J -= float(np.trace(Dv @ Dv.T))
    return J


CASES = [("beam", DT, 3e-2, None), ("beam", None, 0.1, BAND), ("beam", DT, 3e-2, BAND),
         ("plate", DT, 3e-2, None), ("plate", None, 1.0, BAND)]


@pytest.mark.parametrize("name, dt, sigma, band", CASES)
def test_cost_is_h2_norm_of_noisy_loop(name, dt, sigma, band):
    P = _plant(name, dt)
    Q = state_weight(P, Ws=1.0)
    s = sigma * np.linspace(1.0, 2.0, P.noutputs)  # one RMS per sensor
    res = output_feedback(P, Q, R, X0=_disturbance_cov(P), sensor_noise=s, noise_band_hz=band)
    assert res.converged and res.gain.shape == (len(input_indices(P, "u")), P.noutputs)
    J = ref_cost(P, res.gain, Q, s, band)
    assert abs(res.cost - J) <= H2_RTOL * J
    # sabotage: the reference without the noise, or without tr(R K V K^T), misses clearly
    assert abs(res.cost - ref_cost(P, res.gain, Q, 0.0 * s, band)) > 1e-3 * J
    if band is None:  # white noise: the direct term is the whole instantaneous part
        assert abs(res.cost - ref_cost(P, res.gain, Q, s, band, direct=False)) > 1e-3 * J
    # block-triangular loop: the plant loop's poles plus p noise poles
    A, B, C = (np.asarray(x, float) for x in (P.A, P.B, P.C))
    iu = input_indices(P, "u")
    plant_poles = np.linalg.eigvals(A - B[:, iu] @ res.gain @ C)
    a = 2 * np.pi * band if band else np.inf
    zv = -a if dt is None else (np.exp(-a * dt) if band else 0.0)
    want = np.concatenate([plant_poles, np.full(P.noutputs, zv)])
    got = np.asarray(res.record["closed_loop_poles"])
    assert got.size == want.size
    gap = max(np.min(np.abs(got - w)) for w in want)
    assert gap <= 1e-7 * np.max(np.abs(want))
    assert res.record["plant_loop"]["stable"]
    key = "max_real_part" if dt is None else "spectral_radius"
    margin = np.max(plant_poles.real) if dt is None else np.max(np.abs(plant_poles))
    assert np.isclose(res.record["plant_loop"][key], margin, rtol=1e-9)
    info = res.record["sensor_noise"]
    assert np.allclose(info["rms"], s) and info["band_hz"] == band
    assert info["n_noise_states"] == P.noutputs


def test_composes_with_disturbance_shaping(beam):
    """Band-limited disturbance (600 Hz Butterworth) and band-limited sensor noise."""
    Q = state_weight(beam, Ws=1.0)
    res = output_feedback(beam, Q, R, disturbance_band_hz=600.0, sensor_noise=0.05,
                          noise_band_hz=BAND)
    assert res.converged and {"shaping", "sensor_noise", "plant_loop"} <= set(res.record)
    J = ref_cost(beam, res.gain, Q, 0.05, BAND, dist_band=600.0)
    assert abs(res.cost - J) <= H2_RTOL * J
    assert abs(res.cost - ref_cost(beam, res.gain, Q, 0.05, BAND)) > 1e-2 * J  # white d
    assert len(res.record["closed_loop_poles"]) == beam.nstates + 2 + beam.noutputs


def _fd_gradient(fun, K: np.ndarray, rel: float = 1e-5) -> np.ndarray:
    h = rel * np.linalg.norm(K)
    g = np.zeros_like(K)
    for idx in np.ndindex(K.shape):
        E = np.zeros_like(K)
        E[idx] = h
        g[idx] = (fun(K + E) - fun(K - E)) / (2 * h)
    return g


@pytest.mark.parametrize("name, dt, band", [("beam", DT, None), ("beam", None, BAND),
                                            ("plate", DT, None)])
def test_stationary_for_the_independent_noisy_cost(name, dt, band):
    """``||dJ/dK|| ||K|| / J`` of the reference cost (central differences) <= 1e-6 at the
    returned gain; at the noise-free gain it is clearly not stationary (sabotage)."""
    P = _plant(name, dt)
    Q = state_weight(P, Ws=1.0)
    X0 = _disturbance_cov(P)
    sigma = 3e-2
    res = output_feedback(P, Q, R, X0=X0, sensor_noise=sigma, noise_band_hz=band)
    free = output_feedback(P, Q, R, X0=X0, sensor_noise=None)

    def cost(K):
        return ref_cost(P, K, Q, sigma, band)

    def rel(K):
        return np.linalg.norm(_fd_gradient(cost, K)) * np.linalg.norm(K) / cost(K)

    assert rel(res.gain) <= 1e-6
    assert rel(free.gain) >= 1e-3


@pytest.mark.parametrize("dt, band", [(DT, None), (None, BAND)])
def test_small_noise_recovers_noise_free_design_and_gain_falls_with_noise(beam, dt, band):
    P = beam if dt is None else discretize(beam, dt)
    Q = state_weight(P, Ws=1.0)
    X0 = _disturbance_cov(P)
    free = output_feedback(P, Q, R, X0=X0, sensor_noise=None)
    tiny = output_feedback(P, Q, R, X0=X0, sensor_noise=1e-8, noise_band_hz=band)
    assert np.linalg.norm(tiny.gain - free.gain) <= 1e-6 * np.linalg.norm(free.gain)
    norms = [np.linalg.norm(output_feedback(P, Q, R, X0=X0, sensor_noise=s,
                                            noise_band_hz=band).gain)
             for s in (1e-3, 1e-2, 1e-1, 1.0)]
    assert np.linalg.norm(free.gain) >= norms[0]
    assert all(a > b for a, b in zip(norms, norms[1:], strict=False))
    assert norms[-1] < 0.5 * norms[0]


def test_library_uses_the_noisy_criterion_and_checks_the_plant(beam):
    lib = ControllerLibrary(beam, (0, 1), R=R, sensor_noise=0.05, noise_band_hz=BAND)
    res = output_feedback(beam, state_weight(beam, Ws=1.0), R, X0=_disturbance_cov(beam),
                          sensor_noise=0.05, noise_band_hz=BAND)
    K = -np.asarray(lib["none"].D)
    assert np.allclose(K, res.gain, rtol=1e-6, atol=1e-9 * np.max(np.abs(res.gain)))
    assert lib.design_plant.nstates == beam.nstates + beam.noutputs
    for m in lib.modes:
        r = lib.record(m)
        assert r["design_loop"]["stable"] and np.asarray(lib[m].D).shape == (3, 3)
        if "iterations" in r:
            assert r["converged"] and r["sensor_noise"]["rms"] == [0.05] * 3
    summary = json.loads(json.dumps(lib.summary()))
    assert summary["weights"]["sensor_noise"] == [0.05] * 3
    assert summary["weights"]["noise_band_hz"] == BAND
    white = ControllerLibrary(beam, (0, 1), R=R)  # continuous: "auto" is noise-free
    assert white.design_plant is white.plant
    assert not np.allclose(-np.asarray(white["none"].D), K, rtol=1e-3)


def _open_loop_rms(P: control.StateSpace) -> np.ndarray:
    """Per-sample sensor RMS of the discrete open loop under unit white ``d``:
    ``sqrt(diag(C W C^T))``, ``W = A W A^T + B_d B_d^T``."""
    A, C = np.asarray(P.A, float), np.asarray(P.C, float)
    W = sla.solve_discrete_lyapunov(A, _disturbance_cov(P))
    return np.sqrt(np.diag(C @ W @ C.T))


def _plate_libraries(n_modes: int):
    P = discretize(plate_preset("plate4", n_modes=n_modes).statespace(), DT)
    sn = 1e-2 * _open_loop_rms(P)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a noise-free design may not converge
        free = ControllerLibrary(P, (0, 1), "sof", R=R, sensor_noise=None)
        noisy = ControllerLibrary(P, (0, 1), "sof", R=R, sensor_noise=sn)
    return free, noisy


def _margins(lib: ControllerLibrary) -> list[float]:
    return [1.0 - lib.record(m)["design_loop"]["spectral_radius"] for m in lib.modes]


def _check_plate(n_modes: int) -> None:
    """Noise 1 % of the open-loop sensor RMS: every mode converges with 1 - max|z| >= 1e-4
    (measured ~1.3e-3: the lightly damped first plate mode, not a Nyquist pole); the
    noise-free nominal design hugs z = -1 (< 1e-5: the same check fails on it, the
    sabotage). Measured today every noise-free mode hugs at 60 and 100 states (2e-8..4e-6);
    only the nominal one is asserted, because the others' margins are rounding-dependent
    (at 200 states three of them do not hug)."""
    free, noisy = _plate_libraries(n_modes)
    assert all(noisy.record(m)["converged"] for m in noisy.modes)
    assert min(_margins(noisy)) >= 1e-4
    assert _margins(free)[0] < 1e-5 and free.modes[0].name == "none"


def test_sampled_plate_noise_removes_the_nyquist_hugging_optimum():
    _check_plate(30)  # 60 states, ~5 s


@pytest.mark.slow
def test_sampled_plate_100_states():
    _check_plate(50)  # ~12 s: both libraries


@pytest.mark.parametrize("kw, match", [
    ({"sensor_noise": [0.1, 0.1]}, "one per sensor"),
    ({"sensor_noise": -0.1}, ">= 0"),
    ({"sensor_noise": [0.1, np.nan, 0.1]}, "finite"),
    ({"sensor_noise": np.inf}, "finite"),
    ({"sensor_noise": [0.0, 0.0, 0.0]}, "zero on every sensor"),
    ({"sensor_noise": 0.0, "noise_band_hz": 100.0}, "needs sensor_noise"),
    ({"sensor_noise": "loud"}, "'auto', 'none'"),
    ({"sensor_noise": "0.1"}, "real numbers"),
    ({"sensor_noise": True}, "real numbers"),
    ({"sensor_noise": 0.1, "noise_band_hz": 0.0}, "positive"),
    ({"sensor_noise": 0.1, "noise_band_hz": -5.0}, "positive"),
    ({"sensor_noise": 0.1, "noise_band_hz": np.nan}, "positive"),
    ({"sensor_noise": None, "noise_band_hz": 100.0}, "needs sensor_noise"),
])
def test_bad_noise_named_error_before_design_work(beam, monkeypatch, kw, match):
    of = importlib.import_module("ftavc.controllers.output_feedback")

    def no_design(*a, **k):
        raise AssertionError("design work started")

    monkeypatch.setattr(of, "_Problem", no_design)
    Q = state_weight(beam, Ws=1.0)
    Pd = discretize(beam, DT)
    with pytest.raises(ModelError, match=match):
        output_feedback(Pd, Q, R, **kw)


def test_continuous_without_band_and_library_errors(beam, monkeypatch):
    import ftavc.controllers.library as lb
    of = importlib.import_module("ftavc.controllers.output_feedback")

    def no_design(*a, **k):
        raise AssertionError("design work started")

    monkeypatch.setattr(of, "_Problem", no_design)
    monkeypatch.setattr(lb, "output_feedback", no_design)
    Q = state_weight(beam, Ws=1.0)
    with pytest.raises(ModelError, match="continuous plant needs noise_band_hz"):
        output_feedback(beam, Q, R, sensor_noise=0.1)
    with pytest.raises(ModelError, match="continuous plant needs noise_band_hz"):
        ControllerLibrary(beam, (0, 1), sensor_noise=0.1)
    with pytest.raises(ModelError, match="method='sof'"):
        ControllerLibrary(beam, (0,), "h2", sensor_noise=0.1, noise_band_hz=BAND)
    with pytest.raises(ModelError, match="one per sensor"):
        ControllerLibrary(beam, (0,), sensor_noise=[0.1] * 4, noise_band_hz=BAND)


def test_scenario_keys_reach_the_library(beam):
    """``[controller] sensor_noise / noise_band_hz``: default "auto" (noise-free for this
    continuous beam, as before)."""
    from ftavc.exceptions import ScenarioError
    from ftavc.studies import build, parse_scenario

    text = ('[study]\nname = "t-noise"\n[controller]\ncontrol_weight = 0.01\n'
            'x0 = "disturbance"\n{extra}\n')
    c0 = parse_scenario(text.format(extra=""), "t.toml").settings["controller"]
    assert c0["sensor_noise"] == "auto" and c0["noise_band_hz"] == 0.0
    c1 = parse_scenario(text.format(extra="sensor_noise = 0.05\nnoise_band_hz = 1000.0"),
                        "t.toml").settings["controller"]
    lib1, _ = build._design_library(c1, beam, [0, 1])
    ref = ControllerLibrary(beam, (0, 1), Ws=1.0, R=0.01, sensor_noise=0.05,
                            noise_band_hz=BAND)
    lib0, _ = build._design_library(c0, beam, [0, 1])
    white = ControllerLibrary(beam, (0, 1), Ws=1.0, R=0.01)
    assert_same_gains(lib1, ref)
    assert_same_gains(lib0, white)
    with pytest.raises(ScenarioError, match="sensor_noise"):
        parse_scenario(text.format(extra="sensor_noise = -0.1"), "t.toml")
    with pytest.raises(ScenarioError, match="noise_band_hz"):
        build._design_library(dict(c1, noise_band_hz=0.0), beam, [0, 1])  # continuous
    with pytest.raises(ScenarioError, match="one per sensor"):
        build._design_library(dict(c1, sensor_noise=[0.1, 0.2]), beam, [0, 1])
    with pytest.raises(ScenarioError, match="type"):
        build._design_library(dict(c1, type="h2"), beam, [0, 1])
