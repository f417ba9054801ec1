"""Controller library: access, dissertation ordering, spillover flags, FRF, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ftavc.controllers import ControllerLibrary, closed_loop
from ftavc.exceptions import DesignError, ModelError
from ftavc.models import add_antialiasing, discretize, preset
from ftavc.modes import FaultMode

FS = 2000.0


@pytest.fixture(scope="module")
def sof3():
    return ControllerLibrary.from_preset("m1", n_modes=3, monitored=(0, 1), eval_modes=20)


def test_access_and_layout(sof3):
    lib = sof3
    assert len(lib) == 4 and [m.code for m in lib.modes] == [0, 1, 2, 3]
    for key in (FaultMode((0,)), 1, "u1"):
        assert lib[key] is lib[FaultMode((0,))]
    assert "u1+u2" in lib and "u3" not in lib
    K = lib["u1+u2"]
    assert list(K.input_labels) == ["y1", "y2", "y3"]
    assert list(K.output_labels) == ["u1", "u2", "u3"]
    np.testing.assert_array_equal(np.asarray(K.D)[:2], 0.0)
    assert np.any(np.asarray(K.D)[2] != 0)
    with pytest.raises(ModelError, match="u3.*not monitored"):
        lib["u3"]
    assert set(lib.records) == set(lib.modes)


@pytest.mark.parametrize("method", ["sof", "h2"])
def test_dissertation_ordering_3_modes(method):
    lib = ControllerLibrary.from_preset("m1", n_modes=3, monitored=(0, 1), method=method)
    h = lib.h2_norms("y1", "d")
    assert h["none"] < h["u1"] < h["u1+u2"]
    assert h["none"] < h["u2"] < h["u1+u2"]
    assert h["u1+u2"] < h["open_loop"]
    for mode in lib.modes:
        assert lib.record(mode)["design_loop"]["stable"]


def test_spillover_reported_not_hidden():
    # sampled-data design on 3 modes, checked on the 20-mode sampled plant
    lib = ControllerLibrary.from_preset("m1", n_modes=3, monitored=(0, 1), dt=1 / FS,
                                        antialias=(600.0, 4), eval_modes=20)
    flags = lib.spillover
    assert any(flags.values())
    for mode in lib.modes:
        ev = lib.record(mode)["evaluation"]
        assert ev["nstates"] == 52
        assert ev["spillover_unstable"] == (ev["spectral_radius"] >= 1)
    summary = json.loads(json.dumps(lib.summary()))
    assert summary["spillover_unstable"] == [m for m, v in flags.items() if v]
    with pytest.raises(DesignError, match="destabilises"):
        ControllerLibrary.from_preset("m1", n_modes=3, dt=1 / FS, antialias=(600.0, 4),
                                      eval_modes=20, strict=True)


def test_continuous_3_mode_design_stable_on_20_modes(sof3):
    # collocated strain-rate SOF does not spill over in continuous time
    assert not any(sof3.spillover.values())
    for mode in sof3.modes:
        assert sof3.record(mode)["evaluation"]["max_real_part"] < 0


def test_h2_library_discrete_20_modes():
    plant = discretize(add_antialiasing(preset("m1", n_modes=20).statespace()), 1 / FS)
    lib = ControllerLibrary(plant, monitored=(0, 1), method="h2")
    for mode in lib.modes:
        K = lib[mode]
        assert K.dt == pytest.approx(1 / FS)
        rec = lib.record(mode)
        assert abs(rec["norm"] - rec["optimal_norm"]) <= 1e-6 * rec["norm"]
        np.testing.assert_array_equal(np.asarray(K.C)[list(mode.failed)], 0.0)
        np.testing.assert_array_equal(np.asarray(K.D)[list(mode.failed)], 0.0)
        cl = closed_loop(plant, K)
        assert np.max(np.abs(np.linalg.eigvals(np.asarray(cl.A)))) < 1


def test_frf_data_and_figure(sof3, tmp_path):
    data = sof3.frf(np.linspace(1, 100, 50))
    assert data["open_loop"].shape == (50,)
    assert set(data["modes"]) == {"none", "u1", "u2", "u1+u2"}
    # near the first resonance the no-fault loop attenuates the most
    k = int(np.argmax(np.abs(data["open_loop"])))
    assert abs(data["modes"]["none"][k]) < abs(data["modes"]["u1+u2"][k]) < abs(
        data["open_loop"][k])
    paths = sof3.plot_frf(tmp_path / "frf")
    assert paths[0].exists() and paths[0].stat().st_size > 1000
    with pytest.raises(ModelError, match="unknown sensor"):
        sof3.frf(sensor="y9")


def test_bad_input():
    s = preset("m1", n_modes=3).statespace()
    with pytest.raises(ModelError, match="u4 unknown"):
        ControllerLibrary(s, monitored=(0, 3))
    with pytest.raises(ModelError, match="indefinite"):
        ControllerLibrary(s, Ws=-1.0)
    with pytest.raises(ModelError, match="method"):
        ControllerLibrary(s, method="lqr")
    with pytest.raises(ModelError, match="evaluation plant"):
        ControllerLibrary(s, evaluation=preset("sysid6", n_modes=3).statespace())


def test_unconverged_sof_design_warns():
    """A Levine-Athans design stopped by max_iter is returned (stabilising, usable) but
    never silently: a DesignWarning names the mode and the record says converged = False."""
    import warnings as _w

    from ftavc.controllers import ControllerLibrary
    from ftavc.exceptions import DesignWarning
    from ftavc.models import preset

    sys = preset("m1", n_modes=6).statespace()
    with pytest.warns(DesignWarning, match="did not converge"):
        lib = ControllerLibrary(sys, [0, 1], "sof", sof_options={"max_iter": 1})
    assert any(not lib.record(m).get("converged", True) for m in lib.modes)
    with _w.catch_warnings():
        _w.simplefilter("error", DesignWarning)
        ControllerLibrary(sys, [0, 1], "sof")  # converges: no warning
