"""Identification chain on the virtual laboratory (the issue's "Must show" items)."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from ftavc.cli import main
from ftavc.exceptions import ModelError
from ftavc.models import discretize, input_indices
from ftavc.sysid import (
    compare_resonances,
    identify,
    load_dataset,
    load_model,
    resonances,
    run_experiment,
    true_plant,
    virtual_lab_model,
)


@pytest.fixture(scope="module")
def full():
    """The default laboratory (60 s x 7 experiments, 1 % sensor noise), order 36.

    ``default``: ``identify`` with its defaults (ARX orders 12/16/20 by validation fit,
    input-weighted balanced truncation, low-band mode search and refit); ``plain``: the
    same ARX factorisation without the low-band search.
    """
    ds = run_experiment(seed=0, duration=60.0)
    default = identify(ds, order=36)
    plain = identify(ds, order=36, low_band=None, arx_fit=default.arx_fit)
    return ds, default, plain


def _true_first_nine():
    # natural frequencies of the true (30-mode) continuous plant, from its poles
    f, _ = resonances(true_plant(), fmax=600.0)
    return f[:9]


def _d_fit(res):
    return [e for e in res.validation["experiments"] if e["excited"] == "d"][0]["fit"]


def _peak_errors(res):
    return np.array([r["error_pct"] for r in
                     compare_resonances(res.model, _true_first_nine(), fmax=600.0)])


@pytest.mark.slow
def test_model_is_36_state_discrete_stable_with_feedthrough(full):
    ds, default, plain = full
    for res in (default, plain):
        m = res.model
        assert m.nstates == 36 and m.dt == pytest.approx(1 / 2500)
        assert list(m.input_labels) == ["d", "u1", "u2", "u3", "u4", "u5", "u6"]
        assert list(m.output_labels) == [f"y{i}" for i in range(1, 7)]
        assert np.abs(np.linalg.eigvals(np.asarray(m.A))).max() < 1
        D = np.asarray(m.D)
        # D != 0 where the held-out data support it (feedthrough="auto"), else D = 0
        ft = res.info["feedthrough"]
        assert ft["kept"] == (ft["val_fit_median_with_D"]
                              >= ft["val_fit_median_without_D"] + 0.25)
        if ft["kept"]:
            assert np.linalg.norm(D) > 1e-3 * np.abs(ds.experiments[0].y).std()
        else:
            assert not np.any(D)


@pytest.mark.slow
def test_fit_over_90_percent_on_every_disturbance_channel(full):
    _, default, plain = full
    for res in (default, plain):
        assert np.all(_d_fit(res) >= 90.0), _d_fit(res)
        assert np.all(res.validation["fit"] >= 90.0)  # every path, every experiment


@pytest.mark.slow
def test_first_nine_resonances_within_2_percent(full):
    _, default, _ = full
    err = _peak_errors(default)
    assert np.all(np.abs(err) < 2.0), err
    assert {round(m["f_hz"]) for m in default.info["added_modes"]} >= {6, 26}
    assert default.info["refined"]


@pytest.mark.slow
def test_without_low_band_search_the_weak_modes_are_lost(full):
    # why the low-band search is the default: the plain chain keeps modes 3-9 (< 2 %)
    # but its 36 states hold no resonance near 6.5 or 26 Hz
    _, _, plain = full
    err = _peak_errors(plain)
    assert np.all(np.abs(err[2:]) < 2.0), err
    assert np.all(np.abs(err[:2]) > 10.0), err


@pytest.mark.slow
def test_weighting_matters_plain_truncation_is_worse(full):
    ds, default, _ = full
    # the 120-state ARX (order 20) reduced to 36 states with and without the weight
    kw = dict(order=36, arx_orders=(20,), arx_fit=default.arx_fit, low_band=None)
    weighted = identify(ds, **kw)
    unweighted = identify(ds, weighted=False, **kw)
    assert weighted.info["weighted"] and not unweighted.info["weighted"]
    assert np.mean(weighted.validation["fit"]) > 95.0
    assert np.mean(weighted.validation["fit"]) > np.mean(unweighted.validation["fit"]) + 10.0


def test_quick_model_feeds_beard_jones_feedthrough_path():
    fdi = pytest.importorskip("ftavc.fdi.beard_jones",
                              reason="ftavc.fdi.design_beard_jones (issue 4) not available")
    model, plant, rep = virtual_lab_model(pairs=(0, 2, 4), quick=True)
    assert model.nstates == 36 and model.ninputs == 4 and model.noutputs == 3
    assert list(model.input_labels) == ["d", "u1", "u2", "u3"]
    assert np.linalg.norm(np.asarray(model.D)[:, input_indices(model, "u")]) > 0
    assert rep["pairs"] == [1, 3, 5] and rep["quick"]
    assert plant.dt == 0 and list(plant.input_labels) == ["d", "u1", "u2", "u3"]
    # the true plant restricted to pairs 1/3/5 is the preset's pair columns
    full_plant = true_plant()
    np.testing.assert_array_equal(np.asarray(plant.B)[:, 1],
                                  np.asarray(full_plant.B)[:, 1])
    np.testing.assert_array_equal(np.asarray(plant.B)[:, 2],
                                  np.asarray(full_plant.B)[:, 3])
    bj = fdi.design_beard_jones(model, faults=[0, 1])
    assert bj.monitor.noutputs == 2
    assert np.abs(np.linalg.eigvals(np.asarray(bj.filter.A))).max() < 1
    assert bj.info["invariance_residual"] < 1e-8
    # quick model still fits the disturbance paths
    d_fit = [e for e in rep["validation"] if e["excited"] == "d"][0]["fit_pct"]
    assert min(d_fit.values()) > 85.0


def test_identify_errors():
    ds = run_experiment(seed=1, duration=0.05, inputs=["d", "u1"])
    with pytest.raises(ModelError, match="too short"):
        identify(ds, arx_orders=(60,))
    with pytest.raises(ModelError, match="select"):
        identify(ds, select="r2")


def test_cli_experiment_and_identify(tmp_path):
    data = tmp_path / "lab.mat"
    assert main(["experiment", "--out", str(data), "--duration", "4", "--seed", "5",
                 "--no-progress"]) == 0
    ds = load_dataset(data)
    assert ds.n_inputs == 7 and ds.rate_hz == 2500.0 and ds.meta["seed"] == 5
    out = tmp_path / "id"
    assert main(["identify", str(data), "--order", "36", "--arx-orders", "10", "--out",
                 str(out), "--no-progress", "--no-low-band"]) == 0
    fit = json.loads((out / "fit.json").read_text())
    assert fit["order"] == 36 and fit["stable"]
    assert len(fit["validation"]) == 7 and len(fit["resonances"]) == 9
    z = np.load(out / "model.npz")
    assert z["A"].shape == (36, 36) and z["D"].shape == (6, 7)
    assert (out / "model.mat").exists()
    ft = fit["feedthrough"]  # D kept only where the held-out data support it
    assert ft["kept"] == (ft["val_fit_median_with_D"] >= ft["val_fit_median_without_D"] + 0.25)
    assert (np.abs(z["D"]).max() > 0) == ft["kept"]
    snippet = tomllib.loads((out / "scenario-snippet.toml").read_text())
    assert snippet["plant"]["source"] == "model-file"
    np.testing.assert_array_equal(np.asarray(load_model(snippet["plant"]["file"]).A), z["A"])
    assert (out / "frf_d_y1.png").exists() and (out / "frf_d_y4.png").exists()
    # the model in the file against an independent reference, the true plant's ZOH
    # equivalent: every input -> output frequency response over 50-550 Hz (modes 3-9)
    # within 15 % relative RMS error (measured 5 % at most)
    sysd = discretize(true_plant(), 1 / 2500)
    assert sysd.noutputs == z["C"].shape[0]
    import control

    from ftavc.models import frequency_response

    model = control.ss(z["A"], z["B"], z["C"], z["D"], 1 / 2500)
    f = np.linspace(50.0, 550.0, 400)
    Ht, Hm = frequency_response(sysd, f), frequency_response(model, f)
    err = np.sqrt(np.mean(np.abs(Ht - Hm) ** 2, axis=0) / np.mean(np.abs(Ht) ** 2, axis=0))
    assert np.max(err) < 0.15, err
