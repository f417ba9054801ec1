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
