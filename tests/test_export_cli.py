"""Issue 20: ``ftavc export`` on the command line (files, self-test, bad input)."""

from __future__ import annotations

import json
import shutil
import subprocess

import pytest

from ftavc.cli import main

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None or shutil.which("make") is None,
                               reason="needs gcc and make")


@needs_gcc
def test_export_demo_builds_and_its_selftest_passes(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["export", "demo", "--quick", "--out", str(out), "--check"]) == 0
    text = capsys.readouterr().out
    assert "KiB (no heap)" in text and "mode sequence equal" in text
    for f in ("ftavc_loop.h", "ftavc_loop.c", "ftavc_data.c", "selftest.c", "Makefile",
              "CMakeLists.txt", "vectors.txt", "ftavc_export.json"):
        assert (out / f).is_file(), f
    meta = json.loads((out / "ftavc_export.json").read_text())
    assert meta["record"]["switches"] >= 1 and meta["dims"]["nx"] == 40
    assert "malloc" not in (out / "ftavc_loop.c").read_text()
    res = subprocess.run(["make", "-s", "check"], cwd=out, capture_output=True, text=True)
    assert res.returncode == 0 and "PASS" in res.stdout, res.stdout + res.stderr
    # the self-test can fail: a corrupted record is caught
    lines = (out / "vectors.txt").read_text().splitlines()
    vals = lines[500].split()
    vals[3 + 1 + 0] = repr(float(vals[4]) + 0.01)  # first command of sample 499
    lines[500] = " ".join(vals)
    (out / "bad.txt").write_text("\n".join(lines) + "\n")
    res = subprocess.run(["./ftavc_selftest", "bad.txt"], cwd=out, capture_output=True,
                         text=True)
    assert res.returncode == 1 and "FAIL" in res.stdout


@needs_gcc
def test_export_mixed_precision_selftest(tmp_path, capsys):
    """--float mixed: float tables (monitor-state columns excepted), double state."""
    out = tmp_path / "mixed"
    assert main(["export", "demo", "--quick", "--out", str(out), "--float", "mixed",
                 "--check"]) == 0
    assert "mode sequence equal" in capsys.readouterr().out
    assert json.loads((out / "ftavc_export.json").read_text())["precision"] == "mixed"
    head = (out / "ftavc_loop.h").read_text()
    assert "typedef double ftavc_real;" in head and "typedef float ftavc_table;" in head


@needs_gcc
def test_cmake_build_and_ctest(tmp_path):
    if shutil.which("cmake") is None:
        pytest.skip("needs cmake")
    out = tmp_path / "demo"
    assert main(["export", "demo", "--quick", "--out", str(out), "--float", "single",
                 "--quiet"]) == 0
    b = tmp_path / "build"
    for cmd in (["cmake", "-S", str(out), "-B", str(b)], ["cmake", "--build", str(b)],
                ["ctest", "--test-dir", str(b), "--output-on-failure"]):
        res = subprocess.run(cmd, capture_output=True, text=True)
        assert res.returncode == 0, res.stdout + res.stderr


def test_unknown_scenario_is_exit_2(tmp_path, capsys):
    assert main(["export", "no-such-study", "--out", str(tmp_path / "x")]) == 2
    assert "unknown study" in capsys.readouterr().err


def test_existing_directory_needs_force(tmp_path, capsys):
    d = tmp_path / "busy"
    d.mkdir()
    (d / "notes.txt").write_text("mine")
    assert main(["export", "demo", "--out", str(d)]) == 2
    assert "--force" in capsys.readouterr().err
    assert (d / "notes.txt").read_text() == "mine"


def test_unwritable_out_is_exit_2(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["export", "demo", "--out", str(f / "sub")]) == 2
    assert capsys.readouterr().err.strip()


def test_non_ftc_study_is_exit_2(tmp_path, capsys):
    assert main(["export", "sysid", "--out", str(tmp_path / "s")]) == 2
    assert "no fault-tolerant loop" in capsys.readouterr().err
