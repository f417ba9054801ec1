"""Issue 2: anti-aliasing filters, noise inputs, reduction helpers, fault modes."""

from __future__ import annotations

import control
import numpy as np
import pytest

from ftavc.exceptions import ModelError
from ftavc.models import (
    add_antialiasing,
    add_noise_inputs,
    balanced_reduction,
    discretize,
    frequency_response,
    input_indices,
    modal_reduction,
    preset,
    residualize,
)
from ftavc.modes import FaultMode, all_modes, mode_from_code, mode_from_name


def test_antialiasing_is_4_pole_butterworth_at_600hz():
    sys = preset("m1", n_modes=3).statespace()
    aa = add_antialiasing(sys, 600.0, 4)
    assert aa.nstates == sys.nstates + 3 * 4
    assert aa.input_labels == sys.input_labels and aa.output_labels == sys.output_labels
    f = np.array([10.0, 600.0, 2400.0])
    ratio = frequency_response(aa, f)[:, 0, 1] / frequency_response(sys, f)[:, 0, 1]
    # Butterworth: |H| = 1/sqrt(1 + (f/fc)^8)
    np.testing.assert_allclose(np.abs(ratio), 1 / np.sqrt(1 + (f / 600.0) ** 8), rtol=1e-6)
    with pytest.raises(ModelError, match="continuous"):
        add_antialiasing(discretize(sys, 1e-3))


def test_noise_inputs_add_scaled_noise_to_each_sensor():
    sys = preset("m1", n_modes=3).statespace()
    noisy = add_noise_inputs(sys, [0.1, 0.2, 0.3])
    n = input_indices(noisy, "n")
    assert [noisy.input_labels[i] for i in n] == ["n1", "n2", "n3"]
    np.testing.assert_array_equal(np.asarray(noisy.D)[:, n], np.diag([0.1, 0.2, 0.3]))
    with pytest.raises(ModelError, match="rms"):
        add_noise_inputs(sys, [0.1, 0.2])


def test_strain_rate_residualisation_keeps_d_zero_strain_gives_d_nonzero():
    rate = modal_reduction(preset("m1", n_modes=20), 6, "residualize")
    assert rate.nstates == 12
    np.testing.assert_allclose(np.asarray(rate.D), 0, atol=1e-12)
    strain = modal_reduction(preset("m1", n_modes=20, sensing="strain"), 6, "residualize")
    assert np.abs(np.asarray(strain.D)).max() > 1e-3
    full = preset("m1", n_modes=20, sensing="strain").statespace()
    np.testing.assert_allclose(frequency_response(strain, [0.0]), frequency_response(full, [0.0]),
                               rtol=1e-8)


def test_residualize_matches_dc_gain_discrete():
    sys = discretize(preset("m1", n_modes=8, sensing="strain").modal_statespace(), 2e-4)
    red = residualize(sys, [0, 1, 2, 8, 9, 10])
    np.testing.assert_allclose(frequency_response(red, [0.0]), frequency_response(sys, [0.0]),
                               rtol=1e-8)


def test_balanced_reduction_uses_discrete_gramians():
    sys = preset("m1", n_modes=12, sensing="strain").modal_statespace()
    dsys = discretize(sys, 1 / 2500)
    red, hsv = balanced_reduction(dsys, 10, method="residualize")
    assert red.dt == dsys.dt and red.nstates == 10
    assert np.all(np.abs(np.linalg.eigvals(np.asarray(red.A))) < 1)
    # discrete Hankel singular values equal those of the continuous-time system only
    # approximately; python-control's balred would have used the continuous ones
    _, hsv_ct = balanced_reduction(sys, 10)
    assert not np.allclose(hsv, hsv_ct, rtol=1e-6)
    # error bound of balanced truncation/SPA: ||G - Gr||_inf <= 2 sum(tail hsv)
    f = np.linspace(0, 1250, 3000)
    err = np.abs(frequency_response(dsys, f) - frequency_response(red, f)).max()
    assert err <= 2 * hsv[10:].sum() * (1 + 1e-6)
    assert np.abs(np.asarray(red.D)).max() > 0


def test_balanced_reduction_rejects_unstable():
    sys = control.ss([[1.0]], [[1.0]], [[1.0]], [[0.0]])
    with pytest.raises(ModelError, match="stable"):
        balanced_reduction(sys, 1)


def test_fault_modes():
    modes = all_modes([0, 1])
    assert [m.name for m in modes] == ["none", "u1", "u2", "u1+u2"]
    assert [m.code for m in modes] == [0, 1, 2, 3]
    assert mode_from_code(3) == FaultMode((1, 0)) == mode_from_name("u2+u1")
    assert FaultMode((1,)).working(3) == [0, 2]
    with pytest.raises(ModelError, match="actuator"):
        mode_from_name("x1")
