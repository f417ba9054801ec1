"""Scenario validation, event metrics, claims and the runner's outputs (no dependencies)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ftavc.exceptions import ScenarioError
from ftavc.studies import check_claims, evaluate_run, list_studies, parse_scenario, scenario_text
from ftavc.studies import runner as runner_mod
from ftavc.studies.outputs import load_timeseries
from ftavc.studies.runner import RunData, StudyOutput

STUDIES = ("m1-parity-vs-bj", "m2-high-order", "m2-truncated", "m2-feedthrough", "sysid",
           "m3-discrete", "m4-h2-ftc", "m5-parametric")

BASE = """
[study]
name = "t"
title = "test"
[plant]
n_modes = 3
[faults]
events = [{ actuator = 1, onset = 1.0, clear = 3.0 }, { actuator = 2, onset = 2.0 }]
[run]
duration = 4.0
quick_duration = 2.0
"""


def test_every_study_is_shipped_and_valid():
    names = dict(list_studies())
    for s in STUDIES:
        assert s in names, s
        assert names[s]  # a one-line description
        sc = parse_scenario(scenario_text(s), s)
        assert sc.settings["claim"]["checks"], f"{s} asserts nothing"
        assert sc.settings["study"]["figures"], f"{s} names no dissertation figure"


def test_defaults_and_actuator_numbering():
    sc = parse_scenario(BASE)
    s = sc.settings
    assert s["plant"]["preset"] == "m1" and s["plant"]["n_modes"] == 3
    ev = s["faults"]["events"]
    assert ev[0]["kind"] == "additive" and ev[1]["clear"] == math.inf
    assert [v["name"] for v in sc.variants] == ["main"]


@pytest.mark.parametrize("toml, words", [
    ("[plant]\nnmodes = 3", ["[plant]", "unknown key 'nmodes'", "n_modes"]),
    ("[plnt]\nn_modes = 3", ["unknown section [plnt]", "plant"]),
    ("[fdi]\nmethod = 'bj'", ["[fdi] method", "'beard_jones'", "'parity'"]),
    ("[plant]\nn_modes = 0", ["[plant] n_modes", ">= 1"]),
    ("[plant]\nn_modes = 2.5", ["[plant] n_modes", "integer"]),
    ("[supervisor]\nthreshold = -1.0", ["[supervisor] threshold", "> 0"]),
    ("[supervisor]\npolicy = 'sticky'", ["policy", "'latch'", "'probe'"]),
    ("[faults]\nevents = [{ actuator = 4, onset = 0.5 }]", ["actuator = 4", "1..3"]),
    ("[faults]\nevents = [{ onset = 0.5 }]", ["missing required key 'actuator'"]),
    ("[faults]\nevents = [{ actuator = 1, onset = 0.5, clear = 0.2 }]", ["clear", "after"]),
    ("[faults]\nevents = [{ actuator = 1, onset = 9.0 }]", ["onset = 9.0", "duration"]),
    ("[faults]\nevents = [{ actuator = 1, start = 0.5 }]", ["unknown key 'start'", "onset"]),
    ("[faults]\nevents = [{ actuator = 1, onset = 0.5, kind = 'broken' }]",
     ["kind", "'disconnect'"]),
    ("[disturbance]\nband_hz = [600.0, 5.0]", ["band_hz", "low < high"]),
    ("[claim]\nchecks = [{ metric = 'nope.detected', value = true }]", ["variant 'nope'"]),
    ("[claim]\nchecks = [{ metric = 'detected' }]", ["'value' or 'ref'"]),
    ("[claim]\nchecks = [{ metric = 'detected', op = '=>', value = 1 }]", ["op", "'>='"]),
    ("[[variant]]\nname = 'a b'", ["'name'"]),
    ("[[variant]]\nname = 'a'\nset = { plant = { n_modes = -2 } }", ["[[variant]] 'a'", "n_modes"]),
    ("[plant]\nn_modes = [", ["not valid TOML"]),
])
def test_errors_name_the_key_and_allowed_values(toml, words):
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(toml, "my.toml")
    msg = str(exc.value)
    assert msg.startswith("my.toml")
    for w in words:
        assert w in msg, (w, msg)


def test_variants_merge_and_quick_scales_fault_times():
    text = BASE + """
[[variant]]
name = "a"
[[variant]]
name = "b"
primary = true
set = { plant = { n_modes = 5 }, noise = { sensor_rms = 0.1 } }
"""
    sc = parse_scenario(text)
    a, b = sc.variants
    assert a["settings"]["plant"]["n_modes"] == 3 and b["settings"]["plant"]["n_modes"] == 5
    assert b["settings"]["noise"]["sensor_rms"] == 0.1 and a["settings"]["noise"][
        "sensor_rms"] == 0.0
    assert sc.primary["name"] == "b"
    q = sc.quick()
    ev = q.variants[0]["settings"]["faults"]["events"]
    assert q.variants[0]["settings"]["run"]["duration"] == 2.0
    assert ev[0]["onset"] == 0.5 and ev[0]["clear"] == 1.5 and ev[1]["clear"] == math.inf
    assert sc.variants[0]["settings"]["run"]["duration"] == 4.0  # original untouched
    assert sc.with_seed(7).variants[1]["settings"]["run"]["seed"] == 7
    with pytest.raises(ScenarioError):
        sc.with_seed(-1)


def _synthetic(dt=1e-3, T=4.0):
    t = np.arange(0.0, T, dt)
    fa = np.zeros((t.size, 2), bool)
    fa[(t >= 1.0) & (t < 3.0), 0] = True
    fa[t >= 2.0, 1] = True
    mode = np.zeros(t.size, np.int64)
    mode[(t >= 1.02) & (t < 3.05)] |= 1
    mode[t >= 2.01] |= 2
    mode[(t >= 0.5) & (t < 0.6)] = 2  # a false alarm on u2
    return t, fa, mode


def test_event_metrics_against_hand_counts():
    t, fa, mode = _synthetic()
    res = evaluate_run(t, mode, fa, [0, 1], ["u1", "u2"], [0, 1, 2, 3],
                       ["none", "u1", "u2", "u1+u2"], y=np.ones((t.size, 1)))
    ev, m = res["events"], res["metrics"]
    assert [e["fault"] for e in ev] == ["u1", "u2"]
    assert ev[0]["detection_delay"] == pytest.approx(0.02, abs=1.5e-3)
    assert ev[1]["detection_delay"] == pytest.approx(0.01, abs=1.5e-3)
    assert ev[0]["isolated_as"] == "u1" and ev[0]["isolated_correctly"]
    assert ev[0]["clearance"] == pytest.approx(3.0) and ev[0]["recovery_delay"] == pytest.approx(
        0.05, abs=1.5e-3)
    assert ev[1]["clearance"] is None
    assert m["false_alarms"] == 1 and res["false_alarm_list"][0]["flagged"] == "u2"
    # none, u2 (false), none, u1, u1+u2, u2 -> 5 changes
    assert m["switches"] == 5
    assert m["mode_sequence"] == ["none", "u2", "none", "u1", "u1+u2", "u2"]
    assert m["expected_mode_sequence"] == ["none", "u1", "u1+u2", "u2"]
    assert not m["mode_sequence_ok"]
    res2 = evaluate_run(t, mode, fa, [0, 1], ["u1", "u2"], [0, 1, 2, 3],
                        ["none", "u1", "u2", "u1+u2"], settle=0.7)
    assert res2["metrics"]["false_alarms"] == 0


def test_missed_and_misisolated_faults():
    t = np.arange(0.0, 2.0, 1e-3)
    fa = np.zeros((t.size, 2), bool)
    fa[t >= 1.0, 0] = True
    mode = np.where(t >= 1.1, 2, 0)  # u1 fails, u2 is flagged
    res = evaluate_run(t, mode, fa, [0, 1], ["u1", "u2"], [0, 1, 2, 3],
                       ["none", "u1", "u2", "u1+u2"])
    e = res["events"][0]
    assert not e["detected"] and e["isolated_as"] == "u2" and not e["isolated_correctly"]
    assert res["metrics"]["missed"] == 1 and res["metrics"]["false_alarms"] == 1
    assert res["metrics"]["detected"] is False


def test_cross_talk_and_nominal_ratio():
    t = np.arange(0.0, 2.0, 1e-3)
    fa = np.zeros((t.size, 2), bool)
    fa[t >= 1.0, 0] = True
    r = np.zeros((t.size, 2))
    r[:, 0] = np.where(t >= 1.0, 2.0, 0.01)
    r[:, 1] = np.where(t >= 1.0, 0.2, 0.03)
    res = evaluate_run(t, np.where(t >= 1.0, 1, 0), fa, [0, 1], ["u1", "u2"], [0, 1, 2, 3],
                       ["none", "u1", "u2", "u1+u2"], residual=r, threshold=[0.5, 0.5])
    assert res["metrics"]["cross_talk"] == pytest.approx(0.1)
    assert res["metrics"]["nominal_residual_peak_ratio"] == pytest.approx(0.06)


def test_claims_paths_refs_and_missing():
    runs = {"a": {"metrics": {"x": 2.0, "ok": True, "seq": ["none", "u1"], "none_": None}},
            "b": {"metrics": {"x": 1.0}}}
    study = {"y": 5}
    checks = [
        {"metric": "a.x", "op": ">", "ref": "b.x", "factor": 1.5, "value": None},
        {"metric": "a.ok", "op": "==", "value": True, "ref": ""},
        {"metric": "a.seq", "op": "==", "value": ["none", "u1"], "ref": ""},
        {"metric": "y", "op": "<=", "value": 4, "ref": ""},
        {"metric": "x", "op": "==", "value": 2.0, "ref": ""},  # primary run 'a'
        {"metric": "a.none_", "op": "==", "value": 0, "ref": ""},
        {"metric": "a.missing", "op": "==", "value": 0, "ref": ""},
    ]
    out = check_claims(checks, runs, study, "a")
    assert [c["passed"] for c in out] == [True, True, True, False, True, False, False]
    assert "not measured" in out[6]["why"]


class _Kind:
    """A study kind that fabricates a run (tests the runner without dependencies)."""

    @staticmethod
    def execute(sc, ctx):
        runs = []
        for v in sc.variants:
            s = v["settings"]
            rng = np.random.default_rng(s["run"]["seed"])
            t, fa, mode = _synthetic(T=s["run"]["duration"])
            arrays = {
                "t": t, "mode": mode, "mode_codes": [0, 1, 2, 3],
                "mode_names": ["none", "u1", "u2", "u1+u2"],
                "residual": rng.standard_normal((t.size, 2)) * 0.01 + fa,
                "threshold": np.array([0.5, 0.5]), "discrete": mode[:, None] > 0,
                "fault_active": fa, "fault_names": ["u1", "u2"], "fault_bits": [0, 1],
                "y": rng.standard_normal((t.size, 3)),
            }
            runs.append(RunData(v["name"], arrays, metrics={"custom": 1.5}))
        return StudyOutput(runs=runs, metrics={"study_metric": 3.0}, notes=["a note"])


def test_runner_writes_every_file_and_checks_claim(tmp_path, monkeypatch):
    monkeypatch.setattr(runner_mod, "_kind_module", lambda kind: _Kind)
    from ftavc.studies import metric_names  # the fabricated kind registers its metric

    monkeypatch.setattr(metric_names, "KNOWN_METRICS",
                        metric_names.KNOWN_METRICS | {"study_metric"})
    text = BASE + """
[[variant]]
name = "one"
[[variant]]
name = "two"
[claim]
text = "synthetic"
checks = [
  { metric = "one.detected", value = true },
  { metric = "two.false_alarms", op = "==", value = 0, why = "a false alarm at 0.5 s" },
  { metric = "study_metric", op = ">", value = 2.0 },
]
"""
    sc = parse_scenario(text, "syn.toml")
    res = runner_mod.run_scenario(sc, tmp_path, seed=3, progress=False)
    names = {p.name for p in tmp_path.iterdir()}
    assert {"summary.json", "timeseries.npz", "timeseries_two.npz", "report.html",
            "timeseries.png", "timeseries_two.png", "scenario.toml"} <= names
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["seed"] == 3 and s["study"] == "t" and s["primary_run"] == "one"
    assert s["events"][0]["fault"] == "u1" and s["false_alarms"] == 1
    assert s["runs"]["two"]["metrics"]["custom"] == 1.5
    assert [c["passed"] for c in s["claim"]["checks"]] == [True, False, True]
    assert s["claim"]["passed"] is False and not res.passed
    html = (tmp_path / "report.html").read_text()
    assert "Claim: FAIL" in html and "data:image/png;base64," in html
    assert "a false alarm at 0.5 s." in html.lower() and "quick_duration" in html
    ts = load_timeseries(tmp_path / "timeseries.npz")
    assert ts["residual"].shape == (ts["t"].size, 2) and ts["mode_names"][3] == "u1+u2"
    # same seed -> same arrays bit for bit; another seed -> different noise
    res2 = runner_mod.run_scenario(sc, tmp_path / "again", seed=3, progress=False)
    ts2 = load_timeseries(res2.out / "timeseries.npz")
    assert all(np.array_equal(ts[k], ts2[k]) for k in ts)
    res3 = runner_mod.run_scenario(sc, tmp_path / "other", seed=4, progress=False)
    assert not np.array_equal(ts["y"], load_timeseries(res3.out / "timeseries.npz")["y"])


def test_study_kind_dispatch_names_unknown_study():
    with pytest.raises(ScenarioError, match="unknown study 'nope'"):
        runner_mod.get_scenario("nope")


