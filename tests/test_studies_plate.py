"""Issue 18 item 3: scenarios on the plate and on modal-data files; ``ftavc model --plate``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ftavc.exceptions import ScenarioError
from ftavc.models import ModalStructure, frequency_response, plate_preset, preset, save_modal
from ftavc.studies import build, parse_scenario, scenario_text
from ftavc.studies.runner import run_scenario

SMALL = """
[study]
name = "t-structure"
[plant]
source = "{source}"
n_modes = 6
{extra}
[controller]
control_weight = 0.01
x0 = "disturbance"
[thresholds]
rule = "fixed"
[supervisor]
threshold = 0.3
[faults]
events = [{{ actuator = 1, onset = 0.1 }}, {{ actuator = 2, onset = 0.2 }}]
[run]
duration = 0.3
[claim]
checks = [{{ metric = "main.mode_sequence", op = "==", value = ["none", "u1", "u1+u2"] }}]
"""


def _text(source: str, extra: str = "") -> str:
    return SMALL.format(source=source, extra=extra)


def test_plate_ftc_is_shipped_and_valid():
    sc = parse_scenario(scenario_text("plate-ftc"), "plate-ftc.toml")
    s = sc.settings
    assert s["plant"]["source"] == "plate" and s["plant"]["n_modes"] >= 100
    assert s["fdi"]["method"] == "beard_jones" and s["fdi"]["design_modes"] == 0
    assert s["controller"]["type"] == "sof" and len(s["faults"]["events"]) == 2
    sys, info = build.simulated_plant(s, None)
    assert sys.nstates >= 200 and info["modes"] == s["plant"]["n_modes"]
    assert sys.input_labels == ["d", "u1", "u2", "u3", "u4"]


def test_plate_scenario_builds_the_plate_of_the_section():
    extra = "[plate]\npairs_x = [0.1, 0.4]\npairs_y = [0.1, 0.3]\ndisturbance = [0.25, 0.2]"
    s = parse_scenario(_text("plate", extra)).settings
    sys, _ = build.simulated_plant(s, None)
    assert sys.input_labels == ["d", "u1", "u2"] and sys.nstates == 12
    ref = plate_preset("plate4", n_modes=6)
    assert sys.ninputs != ref.statespace().ninputs


@pytest.mark.parametrize("extra, words", [
    ("[plate]\npairs_x = [0.1, 0.4]\npairs_y = [0.1]", ["pairs_x has 2", "pairs_y 1"]),
    ("[plate]\npairs_x = [0.1, 0.49]\npairs_y = [0.1, 0.2]", ["[plate]", "outside the plate"]),
    ("[plate]\npairs_x = [0.1, 0.11]\npairs_y = [0.1, 0.1]", ["[plate]", "overlap"]),
    ("[plate]\nsize = [0.5]", ["size", "two numbers"]),
    ("[plate]\npreset = 'plate9'", ["preset", "'plate4'"]),
])
def test_plate_scenario_errors(extra, words):
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(_text("plate", extra), "my.toml")
    for w in words:
        assert w in str(exc.value), (w, str(exc.value))


def _beam_modal_file(path: Path) -> Path:
    ms = preset("m1", n_modes=6).modal_statespace()
    n = 6
    B = np.asarray(ms.B)[n:]
    C = np.asarray(ms.C)[:, n:]
    w = np.sqrt(-np.diag(np.asarray(ms.A)[n:, :n]))
    return save_modal(ModalStructure(w / (2 * np.pi), 0.05, B, C,
                                     input_names=list(ms.input_labels)), path)


def test_modal_file_relative_to_scenario_and_errors(tmp_path):
    _beam_modal_file(tmp_path / "beam6.npz")
    scen = tmp_path / "s.toml"
    scen.write_text(_text("modal-file", 'file = "beam6.npz"'))
    from ftavc.studies import load_scenario

    s = load_scenario(scen).settings
    assert Path(s["plant"]["file"]) == tmp_path / "beam6.npz"
    sys, _ = build.simulated_plant(s, None)
    f = np.array([5.0, 60.0, 400.0])
    ref = preset("m1", n_modes=6).statespace()
    H, R = frequency_response(sys, f), frequency_response(ref, f)
    assert np.max(np.abs(H - R)) <= 1e-10 * np.max(np.abs(R))
    with pytest.raises(ScenarioError, match="needs file"):
        parse_scenario(_text("modal-file"), str(scen))
    with pytest.raises(ScenarioError, match="does not exist"):
        parse_scenario(_text("modal-file", 'file = "nope.npz"'), str(scen))
    bad = _text("modal-file", 'file = "beam6.npz"').replace(
        "actuator = 2", "actuator = 4")
    with pytest.raises(ScenarioError, match="1..3"):
        parse_scenario(bad, str(scen))


def test_modal_file_study_matches_beam_study(tmp_path):
    """The beam's own modal data in a file give the same study as ``source = "beam"``."""
    _beam_modal_file(tmp_path / "beam6.json")
    scen = tmp_path / "s.toml"
    scen.write_text(_text("modal-file", 'file = "beam6.json"'))
    a = run_scenario(scen, tmp_path / "a", progress=False)
    b = run_scenario(parse_scenario(_text("beam"), "b.toml"), tmp_path / "b", progress=False)
    sa = json.loads((tmp_path / "a" / "summary.json").read_text())
    sb = json.loads((tmp_path / "b" / "summary.json").read_text())
    ma, mb = sa["runs"]["main"]["metrics"], sb["runs"]["main"]["metrics"]
    assert ma["mode_sequence"] == mb["mode_sequence"] == ["none", "u1", "u1+u2"]
    assert abs(ma["max_detection_delay"] - mb["max_detection_delay"]) <= 2.5e-4
    ra, rb = sa["metrics"]["frf_rms_d_y1"], sb["metrics"]["frf_rms_d_y1"]
    for k in rb:
        assert abs(ra[k] - rb[k]) <= 1e-6 * rb[k], k
    assert a.passed and b.passed


@pytest.mark.slow
def test_plate_ftc_claim_holds(tmp_path):
    res = run_scenario(parse_scenario(scenario_text("plate-ftc"), "plate-ftc.toml"),
                       tmp_path / "p", progress=False)
    s = json.loads((tmp_path / "p" / "summary.json").read_text())
    assert s["claim"]["verdict"] == "PASS", [c for c in s["claim"]["checks"]
                                             if not c["passed"]]
    assert res.passed
    # sabotage: the band-limited and sampled variants' checks read their own runs and can
    # fail
    from ftavc.studies.claims import check_claims

    sc = parse_scenario(scenario_text("plate-ftc"), "plate-ftc.toml")
    for variant in ("band-limited", "sampled"):
        checks = [c for c in sc.settings["claim"]["checks"]
                  if c["metric"].startswith(variant + ".")]
        assert len(checks) == 4
        runs = json.loads(json.dumps(s["runs"]))
        assert all(c["passed"] for c in check_claims(checks, runs, {}, "main"))
        bad = runs[variant]["metrics"]
        bad.update(mode_sequence=["none", "u1"], controllers_stable_on_plant=False,
                   bounded=False, false_alarms=1)
        assert not any(c["passed"] for c in check_claims(checks, runs, {}, "main"))
    assert s["runs"]["sampled"]["metrics"]["max_detection_delay"] <= 0.05


def test_cli_model_plate(tmp_path, capsys):
    from ftavc.cli import main

    assert main(["model", "--plate", "--modes", "8", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["preset"] == "plate4" and len(data["natural_frequencies_hz"]) == 8
    assert data["modes_mn"][0] == [1, 1]
    assert main(["model", "--plate", "--modes", "8", "--out", str(tmp_path)]) == 0
    assert "wrote" in capsys.readouterr().out
    for name in ("frf_disturbance.png", "plate_mode1.png", "plate_mode6.png"):
        assert (tmp_path / name).stat().st_size > 5000, name
