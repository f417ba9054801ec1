"""Studies ``bank-not-mutually-detectable`` and ``bj-detection-order`` (issue 17 items 1-2).

Fast: the studies' residual generators built from the shipped scenario settings, their
design facts checked against the claims' numbers (no simulation). Slow: each study run
``--quick`` as shipped (PASS) and sabotaged (FAIL): faults removed, a fault moved to the
other actuator, and a study-specific break (the bank not blind to the unmeasured
disturbance; the detection filter made very slow).
"""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from ftavc.studies import build, get_scenario, run_scenario
from ftavc.studies.runner import Context


def _variant(name: str, variant: str) -> dict:
    sc = get_scenario(name)
    return next(v for v in sc.variants if v["name"] == variant)["settings"]


def _fdi(name: str, variant: str, tmp_path: Path):
    s = _variant(name, variant)
    ctx = Context(tmp_path, progress=False)
    model = build.design_models(s, ctx, "fdi")
    return build.residual_generator(s, ctx, model, {})


def test_bank_study_design_facts(tmp_path):
    mon, info = _fdi("bank-not-mutually-detectable", "bank", tmp_path)
    assert info["single_filter_possible"] is False
    assert info["single_filter_condition"] == "unstable_fixed_eigenvalues"
    assert info["single_filter_unstable_fixed"] == 12
    assert info["bank_scheme"] == "dedicated" and info["incidence"] == [[1, 0], [0, 1]]
    assert info["max_decoupled_gain"] < 1e-8 and info["invariance_residual_max"] < 1e-9
    assert info["detection_orders_max"] == 2
    # the monitor does not read the unmeasured disturbance
    assert "d" not in mon.monitor.input_labels and mon.fault_names == ["u1", "u2"]


def test_order_study_design_facts(tmp_path):
    _, info = _fdi("bj-detection-order", "strain", tmp_path)
    assert info["detection_orders"] == [2, 2]
    assert info["invariance_full_detection_space"] < 1e-10
    assert info["detection_eigenvalue_error"] < 1e-8
    _, info = _fdi("bj-detection-order", "antialiased", tmp_path)
    assert info["detection_orders"] == [5, 5]
    assert info["invariance_full_detection_space"] < 1e-10
    assert info["chain_condition_max"] < 1e4 and info["eigenvalue_bookkeeping"] == "52/52"


def test_strain_sensing_beard_jones_no_longer_needs_a_flag():
    """[fdi] higher_order defaults to true: a strain-sensing BJ scenario designs (it
    aborted with exit 2 before)."""
    from ftavc.studies.schema import parse_scenario

    sc = parse_scenario("[plant]\nsensing = 'strain'\n[fdi]\nmethod = 'beard_jones'\n")
    assert sc.settings["fdi"]["higher_order"] is True


# ---------------------------------------------------------------- sabotage (slow)


def _reduced(name: str, calibration_runs: int = 3):
    sc = copy.deepcopy(get_scenario(name))
    for st in [sc.settings] + [v["settings"] for v in sc.variants]:
        st["thresholds"]["calibration_runs"] = calibration_runs
    return sc


def _each(sc, fn: Callable[[dict], None]):
    return sc.edited(fn)


def _verdict(sc, out: Path) -> str:
    res = run_scenario(sc, out, quick=True, progress=False)
    s = json.loads((out / "summary.json").read_text())
    assert s["claim"]["verdict"] == res.verdict
    return res.verdict


def no_faults(st: dict) -> None:
    st["faults"]["events"] = []


def move_fault(st: dict) -> None:
    ev = st["faults"]["events"]
    ev[0]["actuator"] = 2 if ev[0]["actuator"] == 1 else 1


def _assert_sabotage(sc, sabotages: dict, tmp_path: Path) -> None:
    assert _verdict(sc, tmp_path / "shipped") == "PASS"
    for label, fn in sabotages.items():
        assert _verdict(_each(sc, fn), tmp_path / label) == "FAIL", label


@pytest.mark.slow
def test_bank_study_sabotage(tmp_path):
    def not_blind(st):  # the bank no longer decouples the unmeasured disturbance
        st["fdi"]["unknown_disturbance"] = "ignore"

    _assert_sabotage(_reduced("bank-not-mutually-detectable"),
                     {"no-faults": no_faults, "moved": move_fault, "not-blind": not_blind},
                     tmp_path)


@pytest.mark.slow
def test_order_study_sabotage(tmp_path):
    def slow_filter(st):  # detection eigenvalues at 0.05 Hz: no switch within 50 ms
        st["fdi"]["detection_hz"] = 0.05

    _assert_sabotage(_reduced("bj-detection-order"),
                     {"no-faults": no_faults, "moved": move_fault, "slow-filter": slow_filter},
                     tmp_path)
    s = json.loads((tmp_path / "shipped" / "summary.json").read_text())
    r = s["runs"]["antialiased"]["design"]["fdi"]
    assert r["detection_orders"] == [5, 5] and np.isfinite(r["invariance_residual"])
