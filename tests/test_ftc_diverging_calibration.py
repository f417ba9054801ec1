"""A fault-free calibration run that diverges is refused with a named error that says why
(an unstable loop on the simulated plant), not with "threshold must be finite, got nan"
(found running a sampled plate-ftc variant whose 30-mode discrete design spills over on
the 100-mode plant: max |z| 3.1 .. 4.6)."""

from __future__ import annotations

import numpy as np
import pytest

import ftavc.studies.ftc as ftc
from ftavc.exceptions import DesignError
from ftavc.studies import run_study
from ftavc.studies.runner import Context


def test_diverging_calibration_is_a_named_error(monkeypatch, tmp_path):
    real = ftc._simulate

    def diverging(s, plant, lib, mon, sup, faults, *a, **k):
        res = real(s, plant, lib, mon, sup, faults, *a, **k)
        if not faults:  # the calibration runs: the residual overflows half way
            r = np.array(res.residual, float)
            r[r.shape[0] // 2:] = np.nan
            res.residual = r
        return res

    monkeypatch.setattr(ftc, "_simulate", diverging)
    # the process-wide design cache may hold this study's calibration from another test
    monkeypatch.setattr(Context, "_memo", {})
    with pytest.raises(DesignError, match="calibration run 1 diverged.*unstable"):
        run_study("m2-high-order", tmp_path / "out", quick=True, progress=False)
