"""``ftavc study``, ``ftavc run`` and ``ftavc demo`` command lines."""

from __future__ import annotations

import json
import tomllib

import pytest

from ftavc.cli import main

STUDIES = ("m1-parity-vs-bj", "m2-high-order", "m2-truncated", "m2-feedthrough", "sysid",
           "m3-discrete", "m4-h2-ftc", "m5-parametric")


@pytest.mark.parametrize("cmd", [["study"], ["run"], ["demo"]])
def test_help_everywhere(cmd, capsys):
    with pytest.raises(SystemExit) as exc:
        main(cmd + ["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "--out" in out and ("--seed" in out)
    if cmd != ["demo"]:
        assert "--quick" in out


def test_top_level_help_lists_commands(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    for c in ("study", "run", "demo"):
        assert c in out


def test_study_list(capsys):
    assert main(["study", "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    names = {ln.split()[0]: ln for ln in lines if ln.strip()}
    for s in STUDIES:
        assert s in names
        assert len(names[s].split(None, 1)[1]) > 20  # a one-line description


def test_study_print_gives_a_valid_scenario(capsys):
    assert main(["study", "m2-high-order", "--print"]) == 0
    text = capsys.readouterr().out
    data = tomllib.loads(text)
    assert data["study"]["name"] == "m2-high-order" and data["plant"]["n_modes"] == 20


def test_unknown_study_and_bad_scenario(tmp_path, capsys):
    assert main(["study", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown study 'nope'" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("[plant]\nn_modes = 20\nsensing = 'voltage'\n")
    assert main(["run", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "[plant] sensing" in err and "'strain_rate'" in err
    assert main(["run", str(tmp_path / "missing.toml")]) == 2
    assert "cannot read scenario" in capsys.readouterr().err


@pytest.mark.slow
def test_run_an_edited_copy(tmp_path, capsys):
    """A user copies a shipped study, changes two lines and runs it."""
    assert main(["study", "m2-high-order", "--print"]) == 0
    text = capsys.readouterr().out
    text = text.replace("n_modes = 20", "n_modes = 8")
    text = text.replace("{ actuator = 2, onset = 0.4, magnitude = 1.0 }",
                        "{ actuator = 2, onset = 0.45, magnitude = 1.0 }")
    p = tmp_path / "mine.toml"
    p.write_text(text)
    out = tmp_path / "out"
    code = main(["run", str(p), "--out", str(out), "--seed", "3", "--no-progress"])
    s = json.loads((out / "summary.json").read_text())
    failed = [c for c in s["claim"]["checks"] if not c["passed"]]
    verdict = ("FAIL" if any(not c["deviation"] for c in failed) else
               "DEVIATION" if failed else "PASS")  # recomputed from the checks
    assert s["claim"]["verdict"] == verdict
    assert code == {"PASS": 0, "DEVIATION": 3, "FAIL": 1}[verdict]
    # an edited copy reports its own file and plant, and where it comes from
    assert s["derived_from"] == "m2-high-order" and s["study"] == "mine"
    assert "mine.toml" in s["title"] and "plant.n_modes" in s["edited_keys"]
    assert s["plant"]["states"] == 16
    assert s["seed"] == 3
    assert [e["onset"] for e in s["events"]] == [0.2, 0.45]
    assert s["runs"]["main"]["design"]["plant"]["states"] == 16
    for f in ("report.html", "timeseries.npz", "timeseries.png", "frf_modes.png",
              "scenario.toml"):
        assert (out / f).exists(), f
    assert "n_modes = 8" in (out / "scenario.toml").read_text()
