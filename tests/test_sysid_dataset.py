"""Dataset schema: NPZ / CSV / .mat round trips and clear import errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.io

from ftavc.exceptions import ModelError
from ftavc.sysid import Dataset, Experiment, load_dataset, run_experiment


@pytest.fixture(scope="module")
def small():
    return run_experiment(seed=4, duration=0.2, inputs=["d", "u2"])


@pytest.mark.parametrize("suffix", [".npz", ".csv", ".mat"])
def test_round_trip(tmp_path, small, suffix):
    path = small.save(tmp_path / f"ds{suffix}")
    back = load_dataset(path)
    assert back.rate_hz == small.rate_hz
    assert back.input_labels == small.input_labels
    assert back.output_labels == small.output_labels
    assert back.band_hz == small.band_hz
    assert [e.excited for e in back.experiments] == ["d", "u2"]
    for a, b in zip(small.experiments, back.experiments):
        np.testing.assert_array_equal(a.u, b.u)  # %.17g in CSV: exact
        np.testing.assert_array_equal(a.y, b.y)
    assert back.meta["seed"] == 4


def test_missing_channel_and_field(tmp_path, small):
    p = small.save(tmp_path / "ds.npz")
    with pytest.raises(ModelError, match=r"missing input channel\(s\) \['u7'\]"):
        load_dataset(p, inputs=["d", "u7"])
    with pytest.raises(ModelError, match="missing output"):
        load_dataset(p, outputs=["y9"])
    z = dict(np.load(p))
    del z["y"]
    np.savez(tmp_path / "bad.npz", **z)
    with pytest.raises(ModelError, match=r"missing array\(s\) \['y'\]"):
        load_dataset(tmp_path / "bad.npz")
    m = scipy.io.loadmat(small.save(tmp_path / "ds.mat"))
    del m["rate_hz"], m["header"]  # the header's rate would be used
    scipy.io.savemat(tmp_path / "bad.mat", {k: v for k, v in m.items() if not k.startswith("__")})
    with pytest.raises(ModelError, match="rate_hz"):
        load_dataset(tmp_path / "bad.mat")


def test_nan_sample_is_reported_with_channel_and_index(tmp_path, small):
    p = small.save(tmp_path / "ds.csv")
    lines = p.read_text().splitlines()
    hdr = [i for i, ln in enumerate(lines) if not ln.startswith("#")][0]
    row = lines[hdr + 11].split(",")
    row[-1] = "nan"
    lines[hdr + 11] = ",".join(row)
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(ModelError, match=r"channel 'y6' has a NaN/Inf sample at index 10"):
        load_dataset(p)


def test_csv_without_rate_and_with_unknown_column(tmp_path, small):
    p = small.save(tmp_path / "ds.csv")
    text = p.read_text()
    (tmp_path / "norate.csv").write_text(
        "\n".join(ln for ln in text.splitlines() if not ln.startswith("# rate_hz")) + "\n")
    with pytest.raises(ModelError, match="rate_hz"):
        load_dataset(tmp_path / "norate.csv")
    (tmp_path / "col.csv").write_text(text.replace("experiment,d,", "experiment,force,"))
    with pytest.raises(ModelError, match="unknown column"):
        load_dataset(tmp_path / "col.csv")


def test_schema_checks_in_constructor():
    u = np.zeros((10, 2))
    y = np.zeros((10, 1))
    with pytest.raises(ModelError, match="excited input 'u9'"):
        Dataset((Experiment(u, y, "u9"),), 100.0, ("d", "u1"), ("y1",))
    with pytest.raises(ModelError, match="shape"):
        Dataset((Experiment(u, np.zeros((10, 2)), "d"),), 100.0, ("d", "u1"), ("y1",))
    with pytest.raises(ModelError, match="rate_hz"):
        Dataset((Experiment(u, y, "d"),), -1.0, ("d", "u1"), ("y1",))
    with pytest.raises(ModelError, match="band_hz"):
        Dataset((Experiment(u, y, "d"),), 100.0, ("d", "u1"), ("y1",), (0.0, 80.0))
    with pytest.raises(ModelError, match="does not exist"):
        load_dataset("/nonexistent/file.npz")


def test_header_is_documented_json(tmp_path, small):
    z = np.load(small.save(tmp_path / "ds.npz"))
    head = json.loads(str(z["header"]))
    assert head["schema"] == "ftavc-sysid-dataset/1"
    assert head["units"]["y1"] == "V"
    assert z["u"].shape == (small.n_samples, 7)
    assert set(np.unique(z["experiment"])) == {0, 1}
