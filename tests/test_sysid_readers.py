"""Plain laboratory files (NPZ / .mat / CSV / HDF5 with just u, y and a rate) and bad files."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.io

from ftavc.cli import main
from ftavc.exceptions import DatasetError, FtavcError, ModelError
from ftavc.sysid import load_dataset, run_experiment


@pytest.fixture(scope="module")
def rec():
    rng = np.random.default_rng(3)
    u = rng.standard_normal((500, 3))
    y = rng.standard_normal((500, 2))
    return u, y


def test_plain_npz_with_rate_only_defaults_labels_and_infers_excitation(tmp_path, rec):
    u, y = rec
    np.savez(tmp_path / "a.npz", u=u, y=y, rate_hz=5000.0)
    ds = load_dataset(tmp_path / "a.npz")
    assert ds.rate_hz == 5000.0 and ds.band_hz is None
    assert ds.input_labels == ("u1", "u2", "u3") and ds.output_labels == ("y1", "y2")
    assert [e.excited for e in ds.experiments] == ["all"]  # several inputs non-zero
    np.testing.assert_array_equal(ds.experiments[0].u, u)


@pytest.mark.parametrize("key,value,rate", [("fs", 2500, 2500.0), ("dt", 4e-4, 2500.0),
                                            ("rate_hz", np.array([[1000.0]]), 1000.0)])
def test_rate_as_fs_or_dt(tmp_path, rec, key, value, rate):
    u, y = rec
    np.savez(tmp_path / "b.npz", u=u, y=y, **{key: value})
    assert load_dataset(tmp_path / "b.npz").rate_hz == pytest.approx(rate, rel=1e-12)


def test_experiment_index_labels_and_one_at_a_time(tmp_path, rec):
    u, y = rec
    u = u.copy()
    u[:250, 1:] = 0.0  # experiment 0 excites only the first input
    u[250:, 0] = 0.0
    idx = np.repeat([0, 1], 250)
    scipy.io.savemat(tmp_path / "c.mat", {"u": u, "y": y, "fs": 2000.0, "experiment": idx,
                                          "input_labels": np.array(["d", "u1", "u2"],
                                                                   dtype=object)})
    ds = load_dataset(tmp_path / "c.mat")
    assert ds.input_labels == ("d", "u1", "u2") and len(ds.experiments) == 2
    assert [e.excited for e in ds.experiments] == ["d", "all"]
    assert ds.experiments[1].n_samples == 250


def test_plain_csv_with_time_column(tmp_path, rec):
    u, y = rec
    t = np.arange(u.shape[0]) / 4000.0
    rows = np.column_stack([t, u, y])
    np.savetxt(tmp_path / "d.csv", rows, delimiter=",", header="t,u1,u2,u3,y1,y2",
               comments="", fmt="%.17g")
    ds = load_dataset(tmp_path / "d.csv")
    assert ds.rate_hz == pytest.approx(4000.0, rel=1e-9)
    np.testing.assert_array_equal(ds.experiments[0].y, y)


def test_hdf5(tmp_path, rec):
    h5py = pytest.importorskip("h5py")
    u, y = rec
    with h5py.File(tmp_path / "e.h5", "w") as f:
        f["u"], f["y"] = u, y
        f.attrs["fs"] = 5000.0
    ds = load_dataset(tmp_path / "e.h5")
    assert ds.rate_hz == 5000.0 and ds.n_inputs == 3


def test_ftavc_csv_carries_sample_count_and_truncation_is_an_error(tmp_path):
    ds = run_experiment(seed=1, duration=0.1, inputs=["d", "u1"])
    p = ds.save(tmp_path / "f.csv")
    text = p.read_text()
    assert f"# samples: {ds.n_samples}" in text
    lines = text.splitlines()
    (tmp_path / "g.csv").write_text("\n".join(lines[:-7]) + "\n")  # ends between two rows
    with pytest.raises(DatasetError, match="truncated.*says 500 samples.*493 rows"):
        load_dataset(tmp_path / "g.csv")
    cut = text[: len(text) - 40]  # ends inside a row
    (tmp_path / "h.csv").write_text(cut)
    with pytest.raises(DatasetError, match="h.csv"):
        load_dataset(tmp_path / "h.csv")


def _bad_files(tmp_path, rec):
    u, y = rec
    good = tmp_path / "good.npz"
    np.savez(good, u=u, y=y, rate_hz=1000.0)
    raw = good.read_bytes()
    cases = {
        "empty.npz": (b"", "empty"),
        "truncated.npz": (raw[: len(raw) // 2], "not a zip archive"),
        "text.npz": (b"u,y\n1,2\n", "not a zip archive"),
        "text.mat": (b"this is not a MATLAB file\n" * 4, "not a readable MATLAB"),
        "empty.mat": (b"", "empty"),
    }
    out = []
    for name, (data, msg) in cases.items():
        (tmp_path / name).write_bytes(data)
        out.append((tmp_path / name, msg))
    np.savez(tmp_path / "rate_str.npz", u=u, y=y, rate_hz=np.array("fast"))
    out.append((tmp_path / "rate_str.npz", "rate_hz must be a number"))
    np.savez(tmp_path / "rate_neg.npz", u=u, y=y, rate_hz=-5.0)
    out.append((tmp_path / "rate_neg.npz", "rate_hz must be a positive number"))
    np.savez(tmp_path / "norate.npz", u=u, y=y)
    out.append((tmp_path / "norate.npz", "no sample rate"))
    np.savez(tmp_path / "rows.npz", u=u, y=y[:-1], fs=1000.0)
    out.append((tmp_path / "rows.npz", "u has 500 rows but y has 499"))
    bad = u.copy()
    bad[7, 2] = np.nan
    np.savez(tmp_path / "nan.npz", u=bad, y=y, fs=1000.0)
    out.append((tmp_path / "nan.npz", "NaN/Inf sample at index 7"))
    (tmp_path / "x.txt").write_text("1,2\n")
    out.append((tmp_path / "x.txt", "must end in one of"))
    return out


def test_bad_files_raise_named_errors(tmp_path, rec):
    for path, msg in _bad_files(tmp_path, rec):
        with pytest.raises(DatasetError, match=msg) as info:
            load_dataset(path)
        assert isinstance(info.value, ModelError) and isinstance(info.value, FtavcError)
        assert path.name in str(info.value) or "must end" in str(info.value)


def test_cli_bad_files_exit_2_without_traceback(tmp_path, rec, capsys):
    for path, msg in _bad_files(tmp_path, rec):
        out = tmp_path / f"out_{path.stem}"
        assert main(["identify", str(path), "--out", str(out), "--no-progress"]) == 2, path
        err = capsys.readouterr().err
        assert "Traceback" not in err and msg.split(".")[0][:12] in err, (path, err)
        assert not out.exists()


@pytest.mark.parametrize("sep", [";", "\t", " "])
def test_csv_separator_of_the_header_row_is_used(tmp_path, rec, sep):
    """Semicolon, tab and whitespace CSV read to the same samples as the comma form."""
    u, y = rec
    rows = [sep.join(["u1", "u2", "u3", "y1", "y2"])]
    rows += [sep.join(repr(float(v)) for v in r) for r in np.hstack([u, y])]
    (tmp_path / "s.csv").write_text("# rate_hz: 1000\n" + "\n".join(rows) + "\n")
    ds = load_dataset(tmp_path / "s.csv")
    assert ds.rate_hz == 1000.0
    np.testing.assert_array_equal(ds.experiments[0].u, u)
    np.testing.assert_array_equal(ds.experiments[0].y, y)


def test_csv_decimal_comma_and_missing_rate_say_what_to_write(tmp_path):
    (tmp_path / "dc.csv").write_text("# rate_hz: 10\nu1;y1\n0,5;1,0\n0,25;2,0\n")
    with pytest.raises(DatasetError, match="semicolon-separated.*decimal commas"):
        load_dataset(tmp_path / "dc.csv")
    (tmp_path / "nr.csv").write_text("u1,y1\n0.5,1.0\n0.25,2.0\n")
    with pytest.raises(DatasetError, match=r"# rate_hz: <Hz>.*'t'/'time' column"):
        load_dataset(tmp_path / "nr.csv")
