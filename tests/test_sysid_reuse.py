"""Reusing identified models: load_model round trip, scenario snippet, model-file studies."""

from __future__ import annotations

import tomllib

import control
import numpy as np
import pytest

from ftavc.exceptions import DatasetError, ScenarioError
from ftavc.studies.schema import parse_scenario
from ftavc.sysid import load_model, save_model, scenario_snippet


@pytest.fixture
def model():
    rng = np.random.default_rng(7)
    n, nu, ny = 6, 3, 2
    A = np.diag(rng.uniform(0.2, 0.9, n))
    sys = control.ss(A, rng.standard_normal((n, nu)), rng.standard_normal((ny, n)),
                     rng.standard_normal((ny, nu)), 1 / 5000, inputs=["d", "u1", "u2"],
                     outputs=["y1", "y2"], name="m")
    return sys


@pytest.mark.parametrize("suffix", [".npz", ".mat"])
def test_round_trip(tmp_path, model, suffix):
    paths = save_model(model, tmp_path / "model", {"note": "x"})
    back = load_model([p for p in paths if p.suffix == suffix][0])
    for k in "ABCD":
        np.testing.assert_array_equal(np.asarray(getattr(back, k)), np.asarray(getattr(model, k)))
    assert back.dt == pytest.approx(1 / 5000, rel=0, abs=0)
    assert list(back.input_labels) == ["d", "u1", "u2"]
    assert list(back.output_labels) == ["y1", "y2"]
    # an independent check: the frequency responses agree
    w = np.array([10.0, 1000.0])
    np.testing.assert_allclose(back.frequency_response(w).complex,
                               model.frequency_response(w).complex, rtol=1e-14)


def test_plain_file_defaults_and_errors(tmp_path, model):
    np.savez(tmp_path / "plain.npz", A=model.A, B=model.B, C=model.C, D=model.D, dt=2e-4)
    back = load_model(tmp_path / "plain.npz")
    assert list(back.input_labels) == ["u1", "u2", "u3"] and back.dt == 2e-4
    np.savez(tmp_path / "noD.npz", A=model.A, B=model.B, C=model.C, dt=2e-4)
    with pytest.raises(DatasetError, match=r"missing matrix/matrices \['D'\]"):
        load_model(tmp_path / "noD.npz")
    np.savez(tmp_path / "shape.npz", A=model.A, B=model.B, C=model.C, D=np.zeros((3, 3)),
             dt=2e-4)
    with pytest.raises(DatasetError, match="inconsistent shapes"):
        load_model(tmp_path / "shape.npz")
    (tmp_path / "text.mat").write_text("not a mat file\n" * 5)
    with pytest.raises(DatasetError, match="not a readable MATLAB"):
        load_model(tmp_path / "text.mat")
    with pytest.raises(DatasetError, match="does not exist"):
        load_model(tmp_path / "none.npz")


def test_snippet_is_valid_toml_and_a_valid_scenario(tmp_path, model):
    save_model(model, tmp_path / "model")
    text = scenario_snippet(tmp_path / "model.npz", model, dataset=tmp_path / "lab.npz")
    doc = tomllib.loads(text)
    assert doc["plant"] == {"source": "model-file", "file": str(tmp_path / "model.npz")}
    assert doc["controller"]["sample_rate_hz"] == 5000
    sc = parse_scenario(text + '\n[study]\nname = "reuse"\n',
                        source=str(tmp_path / "scenario.toml"))
    assert sc.settings["plant"]["source"] == "model-file"


def test_model_file_scenario_errors_and_relative_path(tmp_path, model):
    save_model(model, tmp_path / "sub" / "model")
    ok = parse_scenario('[plant]\nsource = "model-file"\nfile = "sub/model.npz"\n',
                        source=str(tmp_path / "s.toml"))
    assert ok.settings["plant"]["file"] == str(tmp_path / "sub" / "model.npz")
    with pytest.raises(ScenarioError, match="no such file"):
        parse_scenario('[plant]\nsource = "model-file"\nfile = "nope.npz"\n',
                       source=str(tmp_path / "s.toml"))
    with pytest.raises(ScenarioError, match="needs file"):
        parse_scenario('[plant]\nsource = "model-file"\n', source=str(tmp_path / "s.toml"))
    cont = control.ss(-np.eye(2), np.ones((2, 2)), np.ones((1, 2)), np.zeros((1, 2)),
                      inputs=["d", "u1"], outputs=["y1"])
    save_model(cont, tmp_path / "cont")
    with pytest.raises(ScenarioError, match="continuous"):
        parse_scenario('[plant]\nsource = "model-file"\nfile = "cont.npz"\n',
                       source=str(tmp_path / "s.toml"))
    with pytest.raises(ScenarioError, match=r"\[identification\] dataset.*no such file"):
        parse_scenario('[plant]\nsource = "identified"\n[identification]\n'
                       'dataset = "missing.npz"\n', source=str(tmp_path / "s.toml"))


def test_model_file_plant_is_the_file(tmp_path, model):
    from ftavc.studies import build

    save_model(model, tmp_path / "model")
    sc = parse_scenario('[plant]\nsource = "model-file"\nfile = "model.npz"\n'
                        '[controller]\nmonitored = [1, 2]\n',
                        source=str(tmp_path / "s.toml"))
    s = sc.settings
    sys, info = build.simulated_plant(s, ctx=None)
    assert info["states"] == 6 and sys.dt == model.dt
    np.testing.assert_array_equal(np.asarray(sys.D), np.asarray(model.D))
    dm = build.design_models(s, None, "fdi")
    np.testing.assert_array_equal(np.asarray(dm.A), np.asarray(model.A))
