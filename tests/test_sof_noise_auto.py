"""``sensor_noise="auto"``, the default of the discrete SOF criterion (issue 18).

Without noise the discrete Levine-Athans optimum on collocated strain-rate structures puts
a pole within rounding of ``z = -1`` (a Nyquist oscillation ``X0 = B_d B_d^T`` never
excites), so where the search ends depends on the solver's rounding. ``"auto"`` adds white
sensor noise of 1e-3 of each sensor's open-loop RMS. Checked: the value against an
independent scipy Gramian; that "auto" is exactly the explicit design with that RMS; that
continuous plants stay noise-free (the dissertation's criterion); the effect on designs
(interior optimum: cost within 1e-8; boundary-hugging ones get the plant's own margin and a
noise-free cost no worse), the opt-out, and the scenario keys.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.linalg as sla

from ftavc.controllers import ControllerLibrary, output_feedback, state_weight
from ftavc.controllers._sof_noise import AUTO_NOISE_FRACTION
from ftavc.lti._schur_lyap import lyapunov
from ftavc.models import input_indices, plate_preset, preset
from ftavc.models.signals import discretize

DT = 2e-4


def _setup(P):
    Q = state_weight(P, 1.0)
    R = 1e-2 * np.eye(len(input_indices(P, "u")))
    Bd = np.asarray(P.B)[:, input_indices(P, "d")]
    return Q, R, Bd @ Bd.T


def _noise_free_cost(P, K, Q, R, X0) -> tuple[float, float]:
    """``(tr(P X0), 1 - max|z|)`` of the noise-free criterion at gain ``K``."""
    A, B, C = (np.asarray(x, float) for x in (P.A, P.B, P.C))
    Ac = A - B[:, input_indices(P, "u")] @ K @ C
    Pm = lyapunov(Ac, Q + C.T @ K.T @ R @ K @ C, True, transpose=True)
    return float(np.sum(Pm * X0)), 1.0 - float(np.max(np.abs(np.linalg.eigvals(Ac))))


def test_auto_is_a_fraction_of_the_open_loop_sensor_rms_and_equals_the_explicit_design():
    P = discretize(preset("m1", n_modes=3).statespace(), DT)
    Q, R, X0 = _setup(P)
    res = output_feedback(P, Q, R, X0=X0)
    A, C = np.asarray(P.A), np.asarray(P.C)
    W = sla.solve_discrete_lyapunov(A, X0)  # independent Gramian
    sigma = AUTO_NOISE_FRACTION * np.sqrt(np.diag(C @ W @ C.T))
    rec = res.record["sensor_noise"]
    assert rec["auto"] is True and rec["band_hz"] is None
    np.testing.assert_allclose(rec["rms"], sigma, rtol=1e-9)
    explicit = output_feedback(P, Q, R, X0=X0, sensor_noise=sigma)
    np.testing.assert_allclose(res.gain, explicit.gain, rtol=1e-8,
                               atol=1e-12 * np.abs(explicit.gain).max())
    # sabotage: ten times the noise is a different design (the check can fail)
    loud = output_feedback(P, Q, R, X0=X0, sensor_noise=10 * sigma)
    assert np.linalg.norm(loud.gain - res.gain) > 1e-3 * np.linalg.norm(res.gain)


def test_continuous_auto_is_noise_free_and_opt_outs_agree():
    P = preset("m1", n_modes=3).statespace()
    Q, R, X0 = _setup(P)
    auto = output_feedback(P, Q, R, X0=X0)
    assert "sensor_noise" not in auto.record
    for off in (None, "none", 0.0):
        free = output_feedback(P, Q, R, X0=X0, sensor_noise=off)
        assert np.array_equal(free.gain, auto.gain)
    lib = ControllerLibrary(P, (0, 1))
    assert lib.design_plant is lib.plant


@pytest.mark.parametrize("name,n_modes", [("m1", 3), ("m1", 8), ("plate4", 10)])
def test_auto_keeps_interior_optima_and_lifts_boundary_ones(name, n_modes):
    """Measured: m1 3 modes (interior optimum, 1 - max|z| = 5.6e-4) noise-free cost
    +2.6e-9; m1 8 modes (noise-free optimum at 1 - max|z| = 2.5e-6) +4.5e-5; plate 10 modes
    (noise-free search ends at 5.4e-10 after 72 iterations) -3.5 %, 7.8e-3."""
    base = preset("m1", n_modes=n_modes) if name == "m1" else plate_preset(
        "plate4", n_modes=n_modes)
    P = discretize(base.statespace(), DT)
    Q, R, X0 = _setup(P)
    free = output_feedback(P, Q, R, X0=X0, sensor_noise=None)
    auto = output_feedback(P, Q, R, X0=X0)
    assert auto.converged
    j_free, m_free = _noise_free_cost(P, free.gain, Q, R, X0)
    j_auto, m_auto = _noise_free_cost(P, auto.gain, Q, R, X0)
    assert j_auto <= j_free * (1 + 1e-3)  # no worse on the noise-free criterion (0.1 %)
    assert m_auto >= 1e-4  # the plant's own margin, not a Nyquist pole
    if name == "m1" and n_modes == 3:
        assert abs(j_auto - j_free) <= 1e-8 * j_free
    else:  # the noise-free design hugs the unit circle (measured 2.5e-6, 5.4e-10)
        assert m_free < 0.1 * m_auto


def test_default_discrete_plate_library_has_margins():
    """60-state plate at 5 kHz: the default library converges in every mode with
    1 - max|z| >= 1e-4; the noise-free one's nominal design hugs the unit circle (a
    tenth of that margin or less)."""
    P = discretize(plate_preset("plate4", n_modes=30).statespace(), DT)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        auto = ControllerLibrary(P, (0, 1), R=1e-2)
        free = ControllerLibrary(P, (0, 1), R=1e-2, sensor_noise=None)
    for m in auto.modes:
        r = auto.record(m)
        assert r["converged"] and r["sensor_noise"]["auto"] is True
        assert 1 - r["design_loop"]["spectral_radius"] >= 1e-4
    nominal = auto.modes[0]
    m_auto = 1 - auto.record(nominal)["design_loop"]["spectral_radius"]
    assert 1 - free.record(nominal)["design_loop"]["spectral_radius"] < 0.1 * m_auto


def test_scenario_auto_and_none():
    from ftavc.studies import build, parse_scenario

    beam = discretize(preset("m1", n_modes=3).statespace(), DT)
    text = ('[study]\nname = "t-auto"\n[controller]\ncontrol_weight = 0.01\n'
            'x0 = "disturbance"\n{extra}\n')
    c_auto = parse_scenario(text.format(extra=""), "t.toml").settings["controller"]
    c_none = parse_scenario(text.format(extra='sensor_noise = "none"'),
                            "t.toml").settings["controller"]
    lib_a, rec_a = build._design_library(c_auto, beam, [0, 1])
    lib_n, _ = build._design_library(c_none, beam, [0, 1])
    ref_a = ControllerLibrary(beam, (0, 1), Ws=1.0, R=0.01)
    ref_n = ControllerLibrary(beam, (0, 1), Ws=1.0, R=0.01, sensor_noise=None)
    for m in ref_a.modes:
        assert np.array_equal(np.asarray(lib_a[m].D), np.asarray(ref_a[m].D))
        assert np.array_equal(np.asarray(lib_n[m].D), np.asarray(ref_n[m].D))
    nominal = ref_a.modes[0]
    assert not np.allclose(np.asarray(lib_a[nominal].D), np.asarray(lib_n[nominal].D),
                           rtol=1e-6, atol=0)
    from ftavc.exceptions import ScenarioError

    with pytest.raises(ScenarioError, match="auto"):
        parse_scenario(text.format(extra='sensor_noise = "loud"'), "t.toml")


def test_hessian_auto_rule_and_both_paths_agree_when_well_posed():
    """"auto" takes the eigen-basis Hessian for a discrete design with sensor noise and the
    Schur path otherwise; on the well-posed (noisy) 60-state sampled plate both paths end
    at the same gains (the reason the faster one is the default there)."""
    P = discretize(plate_preset("plate4", n_modes=30).statespace(), DT)
    sub = P[:, ["u2", "u3", "u4"]]
    Q, _, X0 = _setup(P)
    R = 1e-2 * np.eye(3)
    auto = output_feedback(sub, Q, R, X0=X0)
    schur = output_feedback(sub, Q, R, X0=X0, hessian="schur")
    free = output_feedback(sub, Q, R, X0=X0, sensor_noise=None)
    assert auto.record["hessians"]["schur"] == 0 < auto.record["hessians"]["eigen"]
    assert schur.record["hessians"]["eigen"] == 0 < schur.record["hessians"]["schur"]
    assert free.record["hessians"]["eigen"] == 0
    assert auto.converged and schur.converged
    np.testing.assert_allclose(auto.gain, schur.gain, rtol=1e-6,
                               atol=1e-9 * np.abs(schur.gain).max())
    assert abs(auto.cost - schur.cost) <= 1e-10 * schur.cost
    lib = ControllerLibrary(P, (0, 1), R=1e-2)
    assert all(lib.record(m)["hessians"]["schur"] == 0 for m in lib.modes)


def test_h2_library_accepts_the_noise_free_spellings():
    """``sensor_noise`` is SOF's: for H2 the default and the noise-free spellings are
    accepted (nothing to add), an RMS is a named error."""
    from ftavc.exceptions import ModelError

    P = preset("m1", n_modes=3).statespace()
    for off in ("auto", None, "none"):
        assert ControllerLibrary(P, (0,), "h2", sensor_noise=off).design_plant is not None
    with pytest.raises(ModelError, match="method='sof' only"):
        ControllerLibrary(P, (0,), "h2", sensor_noise=0.1)
