"""Study runs also write their time series as MATLAB .mat (same arrays as the NPZ)."""

from __future__ import annotations

import numpy as np
import scipy.io

from ftavc.studies import run_study


def test_demo_writes_mat_equal_to_npz(tmp_path):
    run_study("demo", tmp_path, seed=0, quick=True, progress=False)
    npz = np.load(tmp_path / "timeseries.npz")
    mat = scipy.io.loadmat(tmp_path / "timeseries.mat")
    for key in ("t", "mode", "residual", "fault_active"):
        a, b = np.asarray(npz[key]), np.asarray(mat[key])
        np.testing.assert_array_equal(b.reshape(a.shape), a.astype(b.dtype))
    names = [str(s).strip() for s in mat["mode_names"]]
    assert names == [str(s) for s in npz["mode_names"]]
