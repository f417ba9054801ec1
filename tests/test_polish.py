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


def test_report_labels_do_not_repeat_the_unit_column():
    from ftavc.studies.report import GLOSSARY, _words, unit_of

    assert unit_of("reconfiguration_gain_db") == "dB"
    assert " db" not in _words("reconfiguration_gain_db")  # glossary or rule: no unit word
    assert _words("isolation_gain_db") == "isolation gain"
    assert not any(" db" in g.lower().split("(")[0] for g in GLOSSARY.values())
    assert _words("reconfiguration_gain_min_db") == "reconfiguration gain min"
    assert _words("delay_median_s") == "delay median"
    assert _words("nominal_residual_peak_ratio") == "nominal residual peak ratio"
    assert _words("switches") == "switches"  # a key that ends in s is not "switche"


def test_eigenvalues_carry_their_unit_in_the_report():
    from ftavc.studies.report import _metric_table, _record

    cont = {"detection_eigenvalues": [-1500.0, -1800.0], "movable_max_real_part": -2.0}
    assert "-1500, -1800&nbsp;1/s" in _record(cont)
    disc = {"detection_eigenvalues": [0.5, 0.45], "movable_spectral_radius": 0.99}
    html = _record(disc)
    assert "z-plane, no unit" in html and "1/s" not in html
    row = _metric_table([("filter fixed eigenvalues", "filter_fixed_eigenvalues",
                          [{"re": -1.0, "im": 2.0}, {"re": -1.0, "im": -2.0}])],
                        discrete=False)
    assert "<td>1/s</td>" in row


def test_one_false_alarm_per_hour_is_singular():
    from ftavc.evaluation.calibration import _calibration_statement

    text = _calibration_statement(["u1"], [0.1], 1.0, 1, 0.01, 10, 1.0, 0.1, False, [0.1],
                                  [0], np.array([3.0]), np.array([[0.0, 1.0]]), 5,
                                  [(0.0, 0.0, 1.0)], [1.0])
    assert text.startswith("Target: 1 false alarm per hour") and "alarms per" not in text


def test_quick_changes_list_every_changed_setting_including_fault_onsets():
    from ftavc.studies.runner import get_scenario, quick_changes

    sc = get_scenario("demo")
    q = sc.quick()
    text = " ".join(quick_changes(sc, q))
    ev0 = sc.variants[0]["settings"]["faults"]["events"]
    ev1 = q.variants[0]["settings"]["faults"]["events"]
    assert ev1[0]["onset"] < ev0[0]["onset"]  # --quick moves the faults
    for a, b in zip(ev0, ev1, strict=True):
        assert f"{a['onset']:g} s -> {b['onset']:g} s" in text, text
    d0 = sc.variants[0]["settings"]["run"]["duration"]
    d1 = q.variants[0]["settings"]["run"]["duration"]
    assert f"run.duration {d0:g} s -> {d1:g} s" in text
    assert "parametric" not in text  # unused by a disconnect study


def test_automaton_thresholds_have_a_unit():
    from ftavc.supervisor import Supervisor
    from ftavc.supervisor.diagram import automaton_model

    a = automaton_model(Supervisor(threshold=0.3, fault_names=["u1", "u2"]))
    line = next(x for x in a.annotations if x.startswith("u1: th_on"))
    assert line.count("fault units") == 2, line


def test_model_snippet_teaches_ftavc_run():
    import control

    from ftavc.sysid.modelfile import scenario_snippet

    text = scenario_snippet("m.npz", control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 0.01))
    assert "(ftavc run <scenario.toml>)" in text and "ftavc study" not in text


def test_experiment_refuses_a_missing_parent_directory(tmp_path, capsys):
    from ftavc.cli import main

    out = tmp_path / "missing" / "x.npz"
    assert main(["experiment", "--out", str(out), "--duration", "0.1"]) == 2
    err = capsys.readouterr().err
    assert "does not exist" in err and "Traceback" not in err
    assert not (tmp_path / "missing").exists()
