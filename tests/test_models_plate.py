"""Issue 18 item 1: simply supported piezo plate (Rayleigh-Ritz, sin-sin modes).

References are independent of the model code: the Navier closed form, Gauss-Legendre
quadrature of the energy and boundary integrals written out here, the beam model as
the one-dimensional limit, and reciprocity/passivity of collocated pairs.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from ftavc.exceptions import ModelError, ResourceError
from ftavc.models import (
    BeamProperties,
    Patch,
    PiezoBeam,
    PiezoMaterial,
    PiezoPlate,
    PlatePatch,
    PlateProperties,
    frequency_response,
    input_indices,
    plate_preset,
)
from ftavc.models.plate import plot_plate


def gauss(x1, x2, n=40):
    t, w = np.polynomial.legendre.leggauss(n)
    return (x2 - x1) / 2 * t + (x1 + x2) / 2, (x2 - x1) / 2 * w


def derivs(mn, a, b, x, y):
    """psi, psi_xx, psi_yy, psi_xy, psi_x, psi_y of sin(m pi x/a) sin(n pi y/b)."""
    k = np.pi * mn[:, 0] / a
    l_ = np.pi * mn[:, 1] / b
    sx, cx = np.sin(np.outer(x, k)), np.cos(np.outer(x, k))
    sy, cy = np.sin(np.outer(y, l_)), np.cos(np.outer(y, l_))
    return (sx * sy, -k**2 * sx * sy, -l_**2 * sx * sy, k * l_ * cx * cy, k * cx * sy,
            l_ * sx * cy)


def test_bare_plate_matches_navier_closed_form():
    pl = PlateProperties()
    plate = plate_preset("plate4", n_modes=60, bare=True)
    mn = plate.mode_indices
    D = pl.modulus * pl.thickness**3 / (12 * (1 - pl.poisson**2))
    ref = math.pi**2 * ((mn[:, 0] / pl.length_x) ** 2 + (mn[:, 1] / pl.length_y) ** 2) * \
        math.sqrt(D / (pl.density * pl.thickness)) / (2 * math.pi)
    np.testing.assert_allclose(plate.natural_frequencies_hz, ref, rtol=1e-3)
    np.testing.assert_allclose(plate.natural_frequencies_hz, ref, rtol=1e-12)
    assert abs(ref[0] - 49.7) < 0.2  # 0.5 x 0.4 x 2 mm aluminium: first mode ~50 Hz


def test_modes_are_the_lowest_in_frequency_order():
    for a, b, n in ((0.5, 0.4, 57), (1.0, 0.13, 40), (0.3, 0.9, 120)):
        plate = PiezoPlate(patches=(), n_modes=n, plate=PlateProperties(a, b), bare=True)
        mn = plate.mode_indices
        brute = sorted(((m / a) ** 2 + (k / b) ** 2, m, k)
                       for m in range(1, 80) for k in range(1, 80))[:n]
        assert [tuple(r) for r in mn.tolist()] == [(m, k) for _, m, k in brute]
        assert np.all(np.diff(plate.natural_frequencies_hz) >= 0)


def _random_case(seed: int):
    rng = np.random.default_rng(seed)
    pl = PlateProperties(length_x=rng.uniform(0.2, 1.0), length_y=rng.uniform(0.2, 1.0),
                         poisson=rng.uniform(0.2, 0.4))
    size = (rng.uniform(0.02, 0.1), rng.uniform(0.02, 0.1))
    c = (rng.uniform(size[0] / 2, pl.length_x - size[0] / 2),
         rng.uniform(size[1] / 2, pl.length_y - size[1] / 2))
    face = ("top", "bottom")[seed % 2]
    return pl, PlatePatch(c, role="actuator", size=size, face=face,
                          poisson=rng.uniform(0.25, 0.4))


@pytest.mark.parametrize("seed", [None, 1, 2, 3])
def test_patch_mass_and_stiffness_against_quadrature(seed):
    if seed is None:
        pl = PlateProperties(poisson=0.3)
        p = PlatePatch((0.21, 0.17), role="actuator", size=(0.06, 0.035))
    else:
        pl, p = _random_case(seed)
    plate = PiezoPlate(patches=(p,), n_modes=15, plate=pl)
    bare = replace(plate, bare=True)
    mn = plate.mode_indices
    xs, wx = gauss(p.x1, p.x2)
    ys, wy = gauss(p.y1, p.y2)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    W = np.outer(wx, wy).ravel()
    psi, pxx, pyy, pxy, _, _ = derivs(mn, pl.length_x, pl.length_y, X.ravel(), Y.ravel())
    mat, nu = p.material, p.poisson
    M_ref = mat.density * mat.thickness * (psi * W[:, None]).T @ psi
    h2 = pl.thickness / 2
    Dl = mat.modulus / (1 - nu**2) * ((h2 + mat.thickness) ** 3 - h2**3) / 3
    lap = pxx + pyy
    Wc = W[:, None]
    K_ref = Dl * ((lap * Wc).T @ lap - (1 - nu) * ((pxx * Wc).T @ pyy + (pyy * Wc).T @ pxx
                                                   - 2 * (pxy * Wc).T @ pxy))
    scale = np.abs(K_ref).max()
    np.testing.assert_allclose(plate.mass_matrix - bare.mass_matrix, M_ref, atol=1e-12)
    np.testing.assert_allclose(plate.stiffness_matrix - bare.stiffness_matrix, K_ref,
                               atol=1e-10 * scale)


@pytest.mark.parametrize("seed", [None, 4, 5])
def test_coupling_is_the_patch_edge_moment_integral(seed):
    """Theta_i = e z_c oint d psi_i/dn ds (edge quadrature) = e z_c int lap psi_i dA."""
    if seed is None:
        pl = PlateProperties()
        p = PlatePatch((0.33, 0.12), role="pair", size=(0.05, 0.03))
    else:
        pl, p = _random_case(seed)
    plate = PiezoPlate(patches=(p,), n_modes=30, plate=pl)
    mn = plate.mode_indices
    a, b = pl.length_x, pl.length_y
    e = abs(p.material.d31) * p.material.modulus / (1 - p.poisson)
    zc = (pl.thickness + p.material.thickness) / 2
    ys, wy = gauss(p.y1, p.y2)
    xs, wx = gauss(p.x1, p.x2)
    line = np.zeros(len(mn))
    for xe, sign in ((p.x2, 1), (p.x1, -1)):  # outward normal +-x
        line += sign * wy @ derivs(mn, a, b, np.full_like(ys, xe), ys)[4]
    for ye, sign in ((p.y2, 1), (p.y1, -1)):  # outward normal +-y
        line += sign * wx @ derivs(mn, a, b, xs, np.full_like(xs, ye))[5]
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    _, pxx, pyy, *_ = derivs(mn, a, b, X.ravel(), Y.ravel())
    area = np.outer(wx, wy).ravel() @ (pxx + pyy)
    theta = plate.coupling(p)
    np.testing.assert_allclose(theta, e * zc * line, rtol=1e-10, atol=1e-14 * abs(theta).max())
    np.testing.assert_allclose(theta, e * zc * area, rtol=1e-9, atol=1e-12 * abs(theta).max())


def _strip(width: float, nu: float, bare: bool, centers=(0.255, 0.6)):
    """A beam and the plate of the same length, width = patch width, n = 1 modes only."""
    beam_p = BeamProperties(width=width)
    beam = PiezoBeam(patches=tuple(Patch(c, role="pair", width=width) for c in centers),
                     n_modes=8, beam=beam_p, bare=bare)
    pl = PlateProperties(length_x=beam_p.length, length_y=width, thickness=beam_p.thickness,
                         density=beam_p.density, modulus=beam_p.modulus, poisson=nu)
    patches = tuple(PlatePatch((c, width / 2), role="pair", size=(0.055, width), poisson=nu)
                    for c in centers)
    plate = PiezoPlate(patches=patches, mode_set=tuple((m, 1) for m in range(1, 9)), plate=pl,
                       bare=bare)
    return beam, plate


def test_one_dimensional_limit_exact_relations():
    """Patches spanning the full width, modes (m, 1) only, plate width b = beam width.

    Exact: M_plate = M_beam / 2; bare frequencies omega_m1 = omega_beam,m (1 + (a/(m b))^2)
    / sqrt(1 - nu^2); Theta_m1 = Theta_beam,m (2/pi) (1 + (a/(m b))^2) / (1 - nu_p).
    """
    a = BeamProperties().length
    m = np.arange(1, 9)
    for nu in (0.0, 0.33):
        beam, plate = _strip(2.0, nu, bare=False)
        np.testing.assert_allclose(plate.mass_matrix, beam.mass_matrix / 2, rtol=1e-12,
                                   atol=1e-15)
        corr = 1 + (a / (m * 2.0)) ** 2
        for pp, bp in zip(plate.patches, beam.patches):
            np.testing.assert_allclose(plate.coupling(pp),
                                       beam.coupling(bp) * 2 / np.pi * corr / (1 - nu),
                                       rtol=1e-10, atol=1e-14)
        beam, plate = _strip(2.0, nu, bare=True)
        np.testing.assert_allclose(plate.natural_frequencies_hz,
                                   beam.natural_frequencies_hz * corr / math.sqrt(1 - nu**2),
                                   rtol=1e-12)


def test_one_dimensional_limit_with_patch_stiffness_converges_like_b_squared():
    """nu = nu_p = 0: patched-plate (m, 1) frequencies -> beam frequencies as (a/b)^2."""
    errs = []
    for width in (10.0, 40.0):
        beam, plate = _strip(width, 0.0, bare=False)
        errs.append(np.max(np.abs(plate.natural_frequencies_hz / beam.natural_frequencies_hz
                                  - 1)))
    assert errs[1] < 1e-3
    assert 12 < errs[0] / errs[1] < 20  # (40/10)^2 = 16


@pytest.mark.parametrize("n_modes", [10, 40])
def test_collocated_pairs_reciprocal_and_passive(n_modes):
    sys = plate_preset("plate4", n_modes=n_modes).statespace()
    u = input_indices(sys, "u")
    f = np.linspace(1.0, 4000.0, 800)
    H = frequency_response(sys, f, inputs=u)
    np.testing.assert_allclose(H, np.swapaxes(H, 1, 2), rtol=1e-8,
                               atol=1e-12 * np.abs(H).max())
    for i in range(4):
        assert np.all(H[:, i, i].real >= -1e-9 * np.abs(H[:, i, i]).max())
    # a sabotaged (non-collocated) sensor breaks the symmetry the test checks
    C = np.asarray(sys.C).copy()
    C[0] = np.roll(C[0], 1)
    import control

    bad = control.ss(sys.A, sys.B, C, sys.D, inputs=sys.input_labels, outputs=sys.output_labels)
    Hb = frequency_response(bad, f, inputs=u)
    assert np.max(np.abs(Hb - np.swapaxes(Hb, 1, 2))) > 1e-3 * np.abs(Hb).max()


def test_layout_names_and_modal_form():
    plate = plate_preset("plate4", n_modes=12)
    sys = plate.statespace()
    assert sys.input_labels == ["d", "u1", "u2", "u3", "u4"]
    assert sys.output_labels == ["y1", "y2", "y3", "y4"]
    assert sys.nstates == 24 and sys.dt == 0
    np.testing.assert_array_equal(np.asarray(sys.A)[:12, 12:], np.eye(12))
    np.testing.assert_array_equal(np.asarray(sys.C)[:, :12], 0)
    ms = plate.modal_statespace()
    f = np.linspace(10, 2000, 300)
    H1 = frequency_response(sys, f)
    H2 = frequency_response(ms, f)
    np.testing.assert_allclose(H2, H1, rtol=1e-8, atol=1e-10 * np.abs(H1).max())


def test_strain_sensing_is_integrated_strain_rate():
    rate = plate_preset("plate4", n_modes=15)
    strain = replace(rate, sensing="strain")
    f = np.array([30.0, 120.0, 777.0])
    Hr = frequency_response(rate.statespace(), f)
    Hs = frequency_response(strain.statespace(), f)
    s = 2j * np.pi * f[:, None, None]
    np.testing.assert_allclose(Hr, s * rate.transimpedance / rate.charge_gain * Hs, rtol=1e-9)


def test_patches_shift_frequencies_slightly():
    full = plate_preset("plate4", n_modes=20).natural_frequencies_hz
    bare = plate_preset("plate4", n_modes=20, bare=True).natural_frequencies_hz
    assert np.all(np.abs(full / bare - 1) < 0.02) and np.any(full != bare)


def test_bad_input_errors():
    with pytest.raises(ModelError, match="length_x must be positive"):
        PlateProperties(length_x=0.0)
    with pytest.raises(ModelError, match="thickness must be positive"):
        PlateProperties(thickness=-1e-3)
    with pytest.raises(ModelError, match="size must be positive"):
        PlatePatch((0.1, 0.1), size=(0.0, 0.02))
    with pytest.raises(ModelError, match="face"):
        PlatePatch((0.1, 0.1), face="side")
    with pytest.raises(ModelError, match="center must be two"):
        PlatePatch((0.1,))
    with pytest.raises(ModelError, match=r"patches\[1\].*outside the plate"):
        PiezoPlate(patches=(PlatePatch((0.1, 0.1)), PlatePatch((0.49, 0.2))))
    with pytest.raises(ModelError, match="overlap on the top face"):
        PiezoPlate(patches=(PlatePatch((0.1, 0.1), role="actuator"),
                            PlatePatch((0.13, 0.11), role="disturbance")))
    with pytest.raises(ModelError, match="overlap on the bottom face"):
        PiezoPlate(patches=(PlatePatch((0.1, 0.1), role="pair"),
                            PlatePatch((0.12, 0.1), role="sensor", face="bottom")))
    # actuator on top and sensor on the bottom at the same place is legal
    PiezoPlate(patches=(PlatePatch((0.1, 0.1), role="actuator"),
                        PlatePatch((0.1, 0.1), role="sensor", face="bottom")))
    with pytest.raises(ModelError, match="n_modes must be at least 1"):
        plate_preset("plate4", n_modes=0)
    with pytest.raises(ModelError, match="mode_set"):
        PiezoPlate(patches=(), mode_set=((1, 0),))
    with pytest.raises(ModelError, match="unknown plate preset"):
        plate_preset("plate9")
    with pytest.raises(ResourceError, match="needs about .* available"):
        plate_preset("plate4", n_modes=10**7)
    with pytest.raises(ModelError, match="patches\\[0\\] must be a PlatePatch"):
        PiezoPlate(patches=(Patch(0.2),))
    with pytest.raises(ModelError, match="needs at least one driven patch"):
        PiezoPlate(patches=(PlatePatch((0.1, 0.1), role="sensor"),)).statespace()


def test_material_change_scales_coupling():
    p1 = plate_preset("plate4", n_modes=8)
    mat = PiezoMaterial(d31=-2 * 171e-12)
    patches = tuple(replace(p, material=mat) for p in p1.patches)
    p2 = replace(p1, patches=patches, bare=True)
    np.testing.assert_allclose(p2.actuation_matrix, 2 * p1.actuation_matrix, rtol=1e-12)


def test_plate_figure(tmp_path):
    paths = plot_plate(plate_preset("plate4", n_modes=12), mode=3, path=tmp_path / "plate")
    assert paths and all(p.stat().st_size > 5000 for p in paths)
    with pytest.raises(ModelError, match="mode must be"):
        plot_plate(plate_preset("plate4", n_modes=4), mode=9)
