"""Issue 2: piezo-beam model (Rayleigh-Ritz, eq. 3-1..3-3, 6-14)."""

from __future__ import annotations

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ftavc.exceptions import ModelError
from ftavc.models import (
    BeamProperties,
    Patch,
    PiezoBeam,
    PiezoMaterial,
    discretize,
    frequency_response,
    input_indices,
    preset,
    sin_overlap,
)

TABLE_HZ = [6.5, 26.1, 58.7, 104.3, 163.0, 234.7, 319.5, 417.3, 528.2]


def test_bare_beam_frequencies_match_dissertation():
    fn = preset("m1", n_modes=9, bare=True).natural_frequencies_hz
    assert np.all(np.abs(fn - TABLE_HZ) <= 0.1), fn


def test_bare_beam_frequencies_follow_n_squared_law():
    b = BeamProperties()
    f1 = (np.pi / b.length) ** 2 * np.sqrt(b.modulus * b.second_moment / (b.density * b.area))
    fn = preset("m1", n_modes=12, bare=True).natural_frequencies_hz
    np.testing.assert_allclose(fn, np.arange(1, 13) ** 2 * f1 / (2 * np.pi), rtol=1e-12)


def test_patches_shift_frequencies_slightly_upwards():
    bare = preset("m1", n_modes=9, bare=True).natural_frequencies_hz
    full = preset("m1", n_modes=9).natural_frequencies_hz
    shift = (full - bare) / bare
    # thin ceramic layers: stiffening beats added mass; shifts are small (< 0.2 %)
    assert np.all(np.abs(shift) < 2e-3)
    assert np.any(shift > 0)


def test_sin_overlap_against_quadrature():
    L, x1, x2 = 1.065, 0.2, 0.31
    n = np.arange(1, 8)
    S = sin_overlap(n, n, L, x1, x2)
    x = np.linspace(x1, x2, 20001)
    psi = np.sin(np.outer(x, np.pi * n / L))
    ref = np.trapezoid(psi[:, :, None] * psi[:, None, :], x, axis=0)
    np.testing.assert_allclose(S, ref, atol=1e-9)


def test_statespace_layout_and_names():
    sys = preset("m1", n_modes=5).statespace()
    assert sys.input_labels == ["d", "u1", "u2", "u3"]
    assert sys.output_labels == ["y1", "y2", "y3"]
    assert sys.nstates == 10 and sys.dt == 0
    assert input_indices(sys, "u") == [1, 2, 3]
    assert input_indices(sys, "d") == [0]
    # x = [q, qdot]: A has the kinematic identity block
    A = np.asarray(sys.A)
    np.testing.assert_array_equal(A[:5, 5:], np.eye(5))
    # strain-rate outputs read velocities only
    np.testing.assert_array_equal(np.asarray(sys.C)[:, :5], 0)


@pytest.mark.parametrize("n_modes", [3, 20])
def test_collocated_transfer_is_symmetric_and_passive(n_modes):
    sys = preset("m1", n_modes=n_modes).statespace()
    u = input_indices(sys, "u")
    f = np.linspace(0.5, 2000.0, 1500)
    H = frequency_response(sys, f, inputs=u)
    np.testing.assert_allclose(H, np.swapaxes(H, 1, 2), rtol=1e-8, atol=1e-12 * np.abs(H).max())
    for i in range(3):
        assert np.all(H[:, i, i].real >= -1e-9 * np.abs(H[:, i, i]).max())


def test_cb_grows_with_modes():
    cb = []
    for n in (3, 20):
        sys = preset("m1", n_modes=n).statespace()
        u = input_indices(sys, "u")
        CB = np.asarray(sys.C) @ np.asarray(sys.B)[:, u]
        np.testing.assert_allclose(CB, CB.T, rtol=1e-10)
        assert np.all(np.linalg.eigvalsh(CB) > 0)
        cb.append(np.linalg.norm(CB, 2))
    assert cb[1] / cb[0] > 100  # modes 13-20 dominate trace(CB) (pitfalls note)


@pytest.mark.parametrize("bare", [True, False])
def test_midspan_mass_keeps_even_modes_and_lowers_odd(bare):
    beam = preset("m1", n_modes=9, bare=bare)
    f0 = beam.natural_frequencies_hz
    f1 = beam.with_point_mass(0.1 * beam.beam.mass, beam.beam.length / 2).natural_frequencies_hz
    rel = (f1 - f0) / f0
    even, odd = rel[1::2], rel[0::2]
    # bare: exact; with patches the even mode shapes are perturbed by the
    # asymmetric patch layout, so a midspan mass moves them by < 1e-5 relative
    assert np.all(np.abs(even) < (1e-12 if bare else 1e-5))
    assert np.all(odd < -0.03)


def test_point_mass_matrix_is_eq_6_14():
    beam = preset("m1", n_modes=3, bare=True)
    z, m = 0.4, 0.05
    dM = beam.with_point_mass(m, z).mass_matrix - beam.mass_matrix
    phi = np.sin(np.arange(1, 4) * np.pi * z / beam.beam.length)
    np.testing.assert_allclose(dM, m * np.outer(phi, phi), atol=1e-15)


def test_stiffness_change_whole_beam_scales_bare_frequencies():
    beam = preset("m1", n_modes=4, bare=True)
    f = beam.with_stiffness_change(1.21).natural_frequencies_hz
    np.testing.assert_allclose(f, 1.1 * beam.natural_frequencies_hz, rtol=1e-12)


def test_modal_damping_applied_per_mode():
    beam = preset("m1", n_modes=4).with_damping([0.01, 0.02, 0.03, 0.04])
    poles = np.linalg.eigvals(np.asarray(beam.statespace().A))
    poles = poles[poles.imag > 0]
    poles = poles[np.argsort(np.abs(poles))]
    zeta = -poles.real / np.abs(poles)
    np.testing.assert_allclose(zeta, [0.01, 0.02, 0.03, 0.04], rtol=1e-8)
    np.testing.assert_allclose(np.abs(poles) / 2 / np.pi, beam.natural_frequencies_hz, rtol=1e-10)


def test_modal_statespace_has_same_transfer():
    beam = preset("m1", n_modes=6)
    f = np.linspace(1, 1500, 300)
    np.testing.assert_allclose(
        frequency_response(beam.statespace(), f),
        frequency_response(beam.modal_statespace(), f),
        rtol=1e-8, atol=1e-10,
    )


@pytest.mark.parametrize("n_modes", [3, 20])
def test_discrete_model_equals_c2d(n_modes):
    sys = preset("m1", n_modes=n_modes).statespace()
    dsys = discretize(sys, 1 / 5000)
    ref = control.c2d(sys, 1 / 5000, "zoh")
    for a, b in ((dsys.A, ref.A), (dsys.B, ref.B), (dsys.C, ref.C), (dsys.D, ref.D)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-14)
    assert dsys.dt == pytest.approx(2e-4)
    assert dsys.input_labels == sys.input_labels


def test_strain_sensing_reads_positions():
    sys = preset("m1", n_modes=3, sensing="strain").statespace()
    np.testing.assert_array_equal(np.asarray(sys.C)[:, 3:], 0)
    assert np.any(np.asarray(sys.C)[:, :3] != 0)


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "patches, match",
    [
        ((Patch(0.01),), "outside the beam"),
        ((Patch(1.06),), "outside the beam"),
        ((Patch(0.3), Patch(0.33)), "overlap"),
    ],
)
def test_bad_patch_layout(patches, match):
    with pytest.raises(ModelError, match=match):
        PiezoBeam(patches=patches)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"n_modes": 0}, "n_modes"),
        ({"n_modes": 2.5}, "n_modes"),
        ({"sensing": "voltage"}, "sensing"),
        ({"transimpedance": -1.0}, "transimpedance"),
    ],
)
def test_bad_beam_options(kwargs, match):
    with pytest.raises(ModelError, match=match):
        PiezoBeam(patches=(Patch(0.5),), **kwargs)


@pytest.mark.parametrize(
    "field, value",
    [("length", 0.0), ("thickness", -1.0), ("modulus", float("nan")), ("density", float("inf"))],
)
def test_bad_beam_properties(field, value):
    with pytest.raises(ModelError, match=f"beam.{field}"):
        BeamProperties(**{field: value})


@pytest.mark.parametrize("field, value", [("length", 0.0), ("width", -0.01), ("center", np.nan)])
def test_bad_patch_fields(field, value):
    kw = {"center": 0.5, field: value}
    with pytest.raises(ModelError, match=f"patch.{field}"):
        Patch(**kw)


def test_bad_material_and_mass():
    with pytest.raises(ModelError, match="material.thickness"):
        PiezoMaterial(thickness=0)
    beam = preset("m1", n_modes=3)
    with pytest.raises(ModelError, match="point mass position"):
        beam.with_point_mass(0.1, 2.0)
    with pytest.raises(ModelError, match="point mass"):
        beam.with_point_mass(-0.1, 0.5)
    with pytest.raises(ModelError, match="damping"):
        beam.with_damping([0.01, 0.02])
    with pytest.raises(ModelError, match="unknown preset"):
        preset("nope")


# ---------------------------------------------------------------- properties
@st.composite
def beams(draw):
    L = draw(st.floats(0.4, 2.0))
    t = draw(st.floats(0.001, 0.01))
    n_patch = draw(st.integers(1, 4))
    plen = draw(st.floats(0.01, 0.06))
    slots = np.linspace(0, L, n_patch + 2)[1:-1]
    roles = draw(st.lists(st.sampled_from(["pair", "actuator", "sensor", "disturbance"]),
                          min_size=n_patch, max_size=n_patch))
    patches = tuple(Patch(float(c), role=r, length=min(plen, L / (n_patch + 2)))
                    for c, r in zip(slots, roles))
    props = BeamProperties(length=L, thickness=t, width=draw(st.floats(0.01, 0.1)),
                           density=draw(st.floats(1000, 9000)),
                           modulus=draw(st.floats(1e9, 3e11)))
    return PiezoBeam(patches=patches, n_modes=draw(st.integers(1, 15)), beam=props,
                     bare=draw(st.booleans()))


@settings(max_examples=40, deadline=None)
@given(beams())
def test_mass_and_stiffness_symmetric_positive_definite(beam):
    for M in (beam.mass_matrix, beam.stiffness_matrix):
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0
    if beam.drive_patches + beam.disturbance_patches and beam.sensor_patches:
        poles = np.linalg.eigvals(np.asarray(beam.statespace().A))
        assert np.all(poles.real < 0)
    else:
        with pytest.raises(ModelError, match="at least one"):
            beam.statespace()
