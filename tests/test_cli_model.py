"""Issue 2: ``ftavc model`` prints natural frequencies and writes the FRF figure."""

from __future__ import annotations

import json

import numpy as np

from ftavc.cli import main


def test_model_json_bare_frequencies(capsys):
    assert main(["model", "--preset", "m1", "--modes", "9", "--bare", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(
        data["natural_frequencies_hz"],
        [6.5, 26.1, 58.7, 104.3, 163.0, 234.7, 319.5, 417.3, 528.2], atol=0.1,
    )
    assert data["n_modes"] == 9 and data["bare"] is True


def test_model_table_and_figure(tmp_path, capsys):
    assert main(["model", "--modes", "5", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "mode   1" in out and "Hz" in out
    assert (tmp_path / "frf_disturbance.png").stat().st_size > 10_000
    assert (tmp_path / "frf_disturbance.svg").exists()


def test_model_bad_modes_is_a_clear_error(capsys):
    assert main(["model", "--modes", "0"]) == 2
    err = capsys.readouterr().err
    assert "--modes = 0" in err and "between 1 and" in err


def test_model_out_writes_the_frf_data_as_csv(tmp_path, capsys):
    """``--out`` writes the figure's data: checked against C (jwI - A)^-1 b_d + d_d solved
    directly (an independent evaluation, not the plotting path)."""
    from ftavc.models import preset

    assert main(["model", "--modes", "4", "--fmax", "300", "--out", str(tmp_path)]) == 0
    assert "frf_disturbance.csv" in capsys.readouterr().out
    path = tmp_path / "frf_disturbance.csv"
    header = path.read_text().splitlines()[0].split(",")
    assert header == ["f_hz", "d->y1_db", "d->y1_deg", "d->y2_db", "d->y2_deg",
                      "d->y3_db", "d->y3_deg"]
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    f = data[:, 0]
    assert f[0] == 1.0 and abs(f[-1] - 300.0) < 1e-6 and np.all(np.diff(f) > 0)
    sys = preset("m1", n_modes=4).statespace()
    A, B, C, D = (np.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))
    d = list(sys.input_labels).index("d")
    for i in (0, len(f) // 2, len(f) - 1):
        h = C @ np.linalg.solve(2j * np.pi * f[i] * np.eye(A.shape[0]) - A, B[:, d]) + D[:, d]
        np.testing.assert_allclose(data[i, 1::2], 20 * np.log10(np.abs(h)), atol=1e-5)
        np.testing.assert_allclose(np.exp(1j * np.radians(data[i, 2::2])), h / np.abs(h),
                                   atol=1e-5)
