"""Regression tests of the user-acceptance polish items (messages, leftovers, paths)."""

from __future__ import annotations

import numpy as np
import pytest

from ftavc.exceptions import ModelError
from ftavc.sysid import Dataset, Experiment, identify


def test_unweighted_hint_names_the_python_argument_and_the_cli_behaviour():
    rng = np.random.default_rng(0)
    u = rng.standard_normal((400, 1))
    y = 0.01 * rng.standard_normal((400, 1))
    for k in range(2, 400):  # a lightly damped 2nd-order response plus noise
        y[k] += 1.6 * y[k - 1] - 0.9 * y[k - 2] + u[k - 1]
    ds = Dataset((Experiment(u, y, "all"),), 100.0, ("u1",), ("y1",))
    assert ds.band_hz is None
    with pytest.raises(ModelError, match=r"weighted=False to identify\(\)") as info:
        identify(ds, order=2, arx_orders=[4])
    assert "ftavc identify" in str(info.value) and "--unweighted" in str(info.value)


def _two_fault_run():
    """10 kHz grid, u1 at sample 1800 (0.18 s) detected 52 samples later, u2 at 0.3 s."""
    n, dt = 4000, 1e-4
    t = np.arange(n) * dt  # t[1800] is 0.18000000000000002 in floating point
    fa = np.zeros((n, 2), bool)
    fa[1800:, 0] = True
    fa[3000:, 1] = True
    mode = np.zeros(n, int)
    mode[1852:] = 1  # u1
    mode[3030:] = 3  # u1+u2
    return t, mode, fa


def test_event_times_are_on_the_sample_grid_with_exact_indices():
    from ftavc.evaluation.events import evaluate_run

    t, mode, fa = _two_fault_run()
    ev = evaluate_run(t, mode, fa, [0, 1], ["u1", "u2"], [0, 1, 2, 3],
                      ["none", "u1", "u2", "u1+u2"])["events"]
    assert repr(ev[0]["onset"]) == "0.18" and repr(ev[0]["detection_delay"]) == "0.0052"
    assert repr(ev[0]["detection_time"]) == "0.1852"
    assert (ev[0]["onset_sample"], ev[0]["detection_sample"]) == (1800, 1852)
    assert ev[0]["clearance_sample"] is None
    assert repr(ev[1]["detection_delay"]) == "0.003" and ev[1]["detection_sample"] == 3030


def test_mode_after_is_the_mode_entered_after_that_event_not_the_final_mode():
    from ftavc.evaluation.events import evaluate_run

    t, mode, fa = _two_fault_run()
    ev = evaluate_run(t, mode, fa, [0, 1], ["u1", "u2"], [0, 1, 2, 3],
                      ["none", "u1", "u2", "u1+u2"])["events"]
    assert [e["mode_after"] for e in ev] == ["u1", "u1+u2"]
    assert [e["mode_at_end"] for e in ev] == ["u1+u2", "u1+u2"]
    quiet = evaluate_run(t, np.zeros_like(mode), fa, [0, 1], ["u1", "u2"], [0, 1, 2, 3],
                         ["none", "u1", "u2", "u1+u2"])["events"]
    assert quiet[0]["mode_after"] is None and quiet[0]["mode_at_end"] == "none"
