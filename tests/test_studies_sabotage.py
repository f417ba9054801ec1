"""Every study's claim can fail: sabotaged scenarios must give the verdict FAIL.

For each shipped study a reduced scenario (a few of its variants, the checks on them)
is run as shipped and sabotaged: the faults removed, a fault moved to another
actuator, the filter broken (wrong eigenvalues or a wrong design model). The shipped
form must not FAIL (PASS, or DEVIATION when only declared deviations fail); every
sabotage must FAIL. A check that no sabotage can flip would be a defect. Also here:
the verdict vocabulary and exit codes, and reproducibility (same seed, same bytes).
"""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from pathlib import Path

import pytest

from ftavc.studies import get_scenario, run_scenario
from ftavc.studies.runner import claim_verdict, derive_seed

# ---------------------------------------------------------------- helpers


def _reduced(name: str, keep: list[str] | None = None, calibration_runs: int = 3):
    """The shipped study ``name`` with only the variants ``keep`` and their checks."""
    sc = copy.deepcopy(get_scenario(name))
    if keep is not None:
        sc.variants = [v for v in sc.variants if v["name"] in keep]
        sc.variants[0]["primary"] = True
        for v in sc.variants[1:]:
            v["primary"] = False

        def ok(path: str) -> bool:
            return not path or path.split(".", 1)[0] in set(keep) | {"study"}

        checks = [c for c in sc.settings["claim"]["checks"] if ok(c["metric"]) and ok(c["ref"])]
        assert checks, name
        sc.settings["claim"]["checks"] = checks
    for st in [sc.settings] + [v["settings"] for v in sc.variants]:
        st["thresholds"]["calibration_runs"] = calibration_runs  # the same rule, fewer runs
    return sc


def _each(sc, fn: Callable[[dict], None]):
    return sc.edited(fn)


def no_faults(st: dict) -> None:
    st["faults"]["events"] = []


def move_fault(st: dict) -> None:
    """The first fault hits the other monitored actuator."""
    ev = st["faults"]["events"]
    mon = st["controller"]["monitored"]
    if ev:
        ev[0]["actuator"] = mon[1] if ev[0]["actuator"] == mon[0] else mon[0]


def _verdict(sc, out: Path) -> str:
    res = run_scenario(sc, out, quick=True, progress=False)
    s = json.loads((out / "summary.json").read_text())
    assert s["claim"]["verdict"] == res.verdict
    assert s["claim"]["passed"] == (res.verdict == "PASS")
    assert res.exit_code == {"PASS": 0, "DEVIATION": 3, "FAIL": 1}[res.verdict]
    return res.verdict


def _assert_sabotage(sc, sabotages: dict[str, Callable[[dict], None]], tmp_path: Path,
                     baseline: bool = True) -> None:
    if baseline:
        v = _verdict(sc, tmp_path / "shipped")
        assert v in ("PASS", "DEVIATION"), v
    for label, fn in sabotages.items():
        v = _verdict(_each(sc, fn), tmp_path / label)
        assert v == "FAIL", (label, v)


# ---------------------------------------------------------------- verdict vocabulary


def test_verdict_vocabulary():
    ok = {"metric": "a", "passed": True, "deviation": ""}
    dev = {"metric": "b", "passed": False, "deviation": "declared"}
    bad = {"metric": "c", "passed": False, "deviation": ""}
    assert claim_verdict([ok])[0] == "PASS"
    assert claim_verdict([ok, dev]) == ("DEVIATION", ["b"], [])
    assert claim_verdict([ok, dev, bad]) == ("FAIL", ["b"], ["c"])
    assert claim_verdict([])[0] == "FAIL"  # a claim that checks nothing cannot hold


def test_derived_seeds_are_independent_of_the_run_seed():
    for seed in (0, 1, 5, 123):
        cal = [derive_seed(seed, "calibration", i) for i in range(8)]
        assert seed not in cal and len(set(cal)) == 8
        assert derive_seed(seed, "identification") not in cal + [seed]
    assert derive_seed(1, "calibration", 0) == derive_seed(1, "calibration", 0)
    assert derive_seed(1, "calibration", 0) != derive_seed(2, "calibration", 0)


# ---------------------------------------------------------------- sabotage, fast studies


def test_m2_high_order_sabotage(tmp_path):
    sc = _reduced("m2-high-order")

    def slow_filter(st):  # wrong (very slow) detection eigenvalues
        st["fdi"]["eigenvalues"] = [-0.5, -0.6]

    _assert_sabotage(sc, {"no-faults": no_faults, "moved": move_fault,
                          "slow-filter": slow_filter}, tmp_path)


@pytest.mark.slow
def test_demo_sabotage(tmp_path):
    sc = _reduced("demo")

    def wrong_model(st):  # the filter designed on a 2-mode model of the 20-mode beam
        st["fdi"]["design_modes"] = 2

    _assert_sabotage(sc, {"no-faults": no_faults, "moved": move_fault,
                          "wrong-model": wrong_model}, tmp_path)


@pytest.mark.slow
def test_m2_truncated_sabotage(tmp_path):
    sc = _reduced("m2-truncated")

    def full_order(st):  # a filter that knows every mode: no unmodelled residual
        st["fdi"]["design_modes"] = 0

    _assert_sabotage(sc, {"no-faults": no_faults, "moved": move_fault,
                          "full-order": full_order}, tmp_path)


@pytest.mark.slow
def test_m1_parity_vs_bj_sabotage(tmp_path):
    sc = _reduced("m1-parity-vs-bj", ["bj-sequence", "parity-strain-sequence",
                                      "bj-mismatch-m1", "parity-mismatch-m1"])

    def wrong_plant(st):  # the filters' model has mode 2 at 2/3 of the plant's frequency
        st["plant"]["mismatch_mode"], st["plant"]["mismatch_factor"] = 2, 1.5

    _assert_sabotage(sc, {"no-faults": no_faults, "moved": move_fault,
                          "wrong-plant": wrong_plant}, tmp_path)


@pytest.mark.slow
def test_m5_parametric_sabotage(tmp_path):
    sc = _reduced("m5-parametric")

    def no_mass(st):
        st["parametric"]["mass_fraction"] = 1e-4

    def moved(st):  # off the node of mode 2
        st["parametric"]["position"] = 0.27

    def blind(st):  # an RLS threshold no change can cross
        st["parametric"]["threshold"] = 0.9

    _assert_sabotage(sc, {"no-faults": no_mass, "moved": moved, "blind": blind}, tmp_path,
                     baseline=False)


# ---------------------------------------------------------------- identified plants (slow)


@pytest.mark.slow
def test_m2_feedthrough_sabotage(tmp_path):
    sc = _reduced("m2-feedthrough")

    def no_feedthrough(st):  # the filter designed as if D = 0: wrong for this plant
        st["fdi"]["augment"] = "never"

    _assert_sabotage(sc, {"no-faults": no_faults, "moved": move_fault,
                          "no-feedthrough": no_feedthrough}, tmp_path, baseline=False)


@pytest.mark.slow
@pytest.mark.parametrize("name,keep", [("m3-discrete", ["lab"]), ("m4-h2-ftc", ["main"])])
def test_discrete_studies_sabotage(name, keep, tmp_path):
    sc = _reduced(name, keep)
    if name == "m4-h2-ftc":  # a shorter record (faults at 2 s and 3 s): same checks
        sc = _each(sc, lambda st: st["run"].update(quick_duration=4.0))

    def wrong_model(st):  # filter and controllers designed on a 6-state identified model
        st["identification"]["order"] = 6

    _assert_sabotage(sc, {"no-faults": no_faults, "moved": move_fault,
                          "wrong-model": wrong_model}, tmp_path, baseline=False)


@pytest.mark.slow
def test_sysid_sabotage(tmp_path):
    sc = _reduced("sysid")

    def tiny_order(st):  # a 4-state model cannot hold nine resonances
        st["identification"]["order"] = 4

    def noisy(st):  # sensor noise at 3x the signal
        st["identification"]["noise_fraction"] = 3.0

    _assert_sabotage(sc, {"wrong-order": tiny_order, "noisy": noisy}, tmp_path,
                     baseline=False)


# ---------------------------------------------------------------- reproducibility


def test_same_seed_same_bytes_other_seed_other_data(tmp_path):
    """Same scenario + seed: byte-identical summary.json and data files; wall times only
    in timing.json; another seed changes the data."""
    sc = _reduced("m2-high-order")
    a, b, c = (tmp_path / x for x in "abc")
    for out, seed in ((a, 5), (b, 5), (c, 6)):
        run_scenario(sc, out, seed=seed, quick=True, progress=False)
    for f in ("summary.json", "timeseries.npz", "timeseries.mat"):
        assert (a / f).read_bytes() == (b / f).read_bytes(), f
    assert (a / "timeseries.npz").read_bytes() != (c / "timeseries.npz").read_bytes()
    s = json.loads((a / "summary.json").read_text())
    assert "runtime_s" not in s and "runtime_s" in json.loads((a / "timing.json").read_text())
    assert s["seed"] == 5 and 5 not in s["seeds"]["calibration"]
    assert s["seeds"]["calibration"] == [derive_seed(5, "calibration", i) for i in range(3)]


@pytest.mark.slow
def test_sysid_seed_reseeds_the_identification(tmp_path):
    sc = _reduced("sysid")
    for seed in (0, 5):
        run_scenario(sc, tmp_path / str(seed), seed=seed, quick=True, progress=False)
    s0, s5 = (json.loads((tmp_path / str(k) / "summary.json").read_text()) for k in (0, 5))
    assert s0["seeds"]["identification"] != s5["seeds"]["identification"]
    assert ((tmp_path / "0" / "timeseries.npz").read_bytes()
            != (tmp_path / "5" / "timeseries.npz").read_bytes())
    assert s0["metrics"]["fit_d_to_y_pct"] != s5["metrics"]["fit_d_to_y_pct"]


# ---------------------------------------------------------------- the rule, seeds, identity


def test_one_threshold_rule_in_every_shipped_study():
    from ftavc.studies import list_studies

    for name, _ in list_studies():
        sc = get_scenario(name)
        if sc.kind == "sysid":
            continue
        raw = sc.raw
        assert "threshold" not in raw.get("supervisor", {}), name  # no hand threshold
        assert "calibrate" not in raw.get("supervisor", {}), name  # no hand margin
        for v in sc.variants:
            th = v["settings"]["thresholds"]
            assert th["rule"] == "false_alarm_rate", (name, v["name"])
            assert (th["false_alarm_per_hour"], th["calibration_runs"]) == (1.0, 8)


def test_a_hand_threshold_needs_the_fixed_rule():
    from ftavc.exceptions import ScenarioError
    from ftavc.studies import parse_scenario

    with pytest.raises(ScenarioError, match="rule = 'fixed'"):
        parse_scenario("[supervisor]\nthreshold = 0.3\n")
    sc = parse_scenario("[supervisor]\nthreshold = 0.3\n[thresholds]\nrule = 'fixed'\n")
    assert sc.settings["supervisor"]["threshold"] == 0.3


def test_seed_reseeds_identification_and_edited_copy_says_where_it_comes_from(tmp_path):
    from ftavc.studies import parse_scenario, scenario_text
    from ftavc.studies.build import identification_seed
    from ftavc.studies.runner import scenario_identity

    sc = get_scenario("m3-discrete")
    s0 = sc.primary["settings"]
    s5 = sc.with_seed(5).primary["settings"]
    assert identification_seed(s0) == derive_seed(0, "identification")
    assert identification_seed(s5) == derive_seed(5, "identification") != identification_seed(s0)
    text = scenario_text("m2-high-order").replace("n_modes = 20", "n_modes = 10")
    (tmp_path / "mine.toml").write_text(text)
    edited = parse_scenario(text, source=str(tmp_path / "mine.toml"))
    ident = scenario_identity(edited, {"design": {"plant": {"states": 20}}})
    assert ident["derived_from"] == "m2-high-order" and ident["study"] == "mine"
    assert ident["edited_keys"] == ["plant.n_modes"] and "mine.toml" in ident["title"]
    assert "derived_from" not in scenario_identity(get_scenario("m2-high-order"), {})
