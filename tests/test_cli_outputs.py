"""Issue 13 items 4-5: the top-level error handler and atomic, unmixed outputs."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from ftavc import __version__
from ftavc.cli import main
from ftavc.exceptions import OutputError
from ftavc.studies.outputs import (
    MARKER,
    StagedOutput,
    atomic_file,
    check_output_dir,
    is_ftavc_result,
)


def _tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


# ----------------------------------------------------------------------- handler
def _command(monkeypatch, exc: BaseException):
    """Make ``ftavc model`` raise ``exc`` from its run function."""
    from ftavc.cli import model

    def boom(args):
        raise exc

    monkeypatch.setattr(model, "run", boom)


def test_keyboard_interrupt_is_exit_130_with_a_message(monkeypatch, capsys):
    _command(monkeypatch, KeyboardInterrupt())
    assert main(["model"]) == 130
    err = capsys.readouterr().err
    assert "interrupted" in err and "Traceback" not in err


def test_unexpected_error_is_one_line_with_version_and_debug_hint(monkeypatch, capsys):
    _command(monkeypatch, ZeroDivisionError("division by zero\nsecond line"))
    assert main(["model"]) == 1
    err = capsys.readouterr().err
    assert "ZeroDivisionError: division by zero" in err and "second line" not in err
    assert __version__ in err and "--debug" in err and "Traceback" not in err


def test_debug_shows_the_traceback(monkeypatch, capsys):
    _command(monkeypatch, ZeroDivisionError("boom"))
    assert main(["--debug", "model"]) == 1
    assert "Traceback" in capsys.readouterr().err
    assert main(["model", "--debug"]) == 1
    assert "Traceback" in capsys.readouterr().err


def test_os_error_prints_path_and_reason(monkeypatch, capsys):
    _command(monkeypatch, PermissionError(13, "Permission denied", "/some/where.npz"))
    assert main(["model"]) == 2
    err = capsys.readouterr().err
    assert "/some/where.npz" in err and "Permission denied" in err and "Traceback" not in err


def test_broken_pipe_is_quiet(monkeypatch, capsys):
    _command(monkeypatch, BrokenPipeError(32, "Broken pipe"))
    assert main(["model"]) == 141
    assert capsys.readouterr().err == ""


# ----------------------------------------------------------------------- staging
def test_staged_output_publishes_with_marker(tmp_path):
    out = tmp_path / "a" / "b"
    staged = StagedOutput(out, command="test")
    assert not out.exists()  # validation creates nothing
    with staged:
        assert staged.path.parent == out.parent and staged.path.name.startswith(".b.")
        (staged.path / "x.txt").write_text("1")
    assert is_ftavc_result(out) and (out / "x.txt").read_text() == "1"
    marker = json.loads((out / MARKER).read_text())
    assert marker["command"] == "test" and marker["ftavc_version"] == __version__
    assert marker["files"] == ["x.txt"]
    assert staged.final_path(staged.path / "x.txt") == out / "x.txt"
    assert _tree(tmp_path) == {"a", "a/b", "a/b/x.txt", f"a/b/{MARKER}"}


@pytest.mark.parametrize("exc", [KeyboardInterrupt, RuntimeError])
def test_interrupted_staging_leaves_nothing(tmp_path, exc):
    out = tmp_path / "new" / "res"
    with pytest.raises(exc), StagedOutput(out, command="test") as staged:
        (staged.path / "half.npz").write_bytes(b"x")
        raise exc()
    assert _tree(tmp_path) == set()  # not even the parent it created


def test_interrupt_keeps_the_earlier_result_intact(tmp_path):
    out = tmp_path / "res"
    with StagedOutput(out, command="first") as s:
        (s.path / "summary.json").write_text("old")
    with pytest.raises(KeyboardInterrupt), StagedOutput(out, command="second") as s:
        (s.path / "summary.json").write_text("new")
        raise KeyboardInterrupt
    assert (out / "summary.json").read_text() == "old"
    assert _tree(tmp_path) == {"res", "res/summary.json", f"res/{MARKER}"}


def test_earlier_result_is_replaced_whole_not_mixed(tmp_path):
    out = tmp_path / "res"
    with StagedOutput(out, command="first") as s:
        (s.path / "timeseries_old_variant.npz").write_text("old")
    with StagedOutput(out, command="second") as s:
        (s.path / "summary.json").write_text("new")
    assert _tree(out) == {"summary.json", MARKER}
    assert json.loads((out / MARKER).read_text())["command"] == "second"
    assert _tree(tmp_path) == {"res", "res/summary.json", f"res/{MARKER}"}


def test_foreign_directory_refused_unless_force(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    with pytest.raises(OutputError, match="not an ftavc result.*--force"):
        StagedOutput(out, command="t")
    assert (out / "thesis.tex").exists()
    with StagedOutput(out, command="t", force=True) as s:
        (s.path / "a").write_text("1")
    assert _tree(out) == {"a", MARKER}


def test_empty_directory_and_existing_file(tmp_path):
    (tmp_path / "empty").mkdir()
    with StagedOutput(tmp_path / "empty", command="t") as s:
        (s.path / "a").write_text("1")
    assert is_ftavc_result(tmp_path / "empty")
    (tmp_path / "f.txt").write_text("x")
    with pytest.raises(OutputError, match="existing file"):
        check_output_dir(tmp_path / "f.txt")
    with pytest.raises(OutputError, match="not a directory"):
        check_output_dir(tmp_path / "f.txt" / "sub")


def test_current_directory_is_never_replaced(tmp_path, monkeypatch):
    (tmp_path / "keep").write_text("x")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(OutputError, match="current directory"):
        check_output_dir(".", force=True)


def test_atomic_file_never_overwrites_without_force(tmp_path):
    p = tmp_path / "d.csv"
    with atomic_file(p) as tmp:
        assert tmp.suffix == ".csv" and tmp.parent == tmp_path
        tmp.write_text("first")
    with pytest.raises(OutputError, match="file exists.*--force"):
        with atomic_file(p) as tmp:
            pass
    with atomic_file(p, force=True) as tmp:
        tmp.write_text("second")
    assert p.read_text() == "second"
    with pytest.raises(KeyboardInterrupt), atomic_file(p, force=True) as tmp:
        tmp.write_text("partial")
        raise KeyboardInterrupt
    assert p.read_text() == "second" and _tree(tmp_path) == {"d.csv"}
    mask = os.umask(0)
    os.umask(mask)
    assert os.stat(p).st_mode & 0o777 == 0o666 & ~mask  # not mkstemp's private 0600


def test_model_out_is_staged_and_names_its_files(tmp_path, capsys):
    out = tmp_path / "m"
    assert main(["model", "--modes", "3", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"wrote {out / 'frf_disturbance.png'}" in printed
    assert is_ftavc_result(out) and _tree(tmp_path) == {"m", *(f"m/{n}" for n in _tree(out))}
    assert main(["model", "--modes", "3", "--out", str(out), "--quiet"]) == 0
    assert "wrote" not in capsys.readouterr().out


def test_result_with_added_user_files_is_not_replaced_silently(tmp_path):
    out = tmp_path / "res"
    with StagedOutput(out, command="identify") as s:
        (s.path / "model.npz").write_text("m")
    (out / "my-lab-data.npz").write_text("precious")  # the user put a file there
    with pytest.raises(OutputError, match="files ftavc did not write .*my-lab-data.npz"):
        StagedOutput(out, command="identify")
    with StagedOutput(out, command="identify", force=True) as s:
        (s.path / "model.npz").write_text("m2")
    assert _tree(out) == {"model.npz", MARKER}


def test_parent_of_the_current_directory_is_never_replaced(tmp_path, monkeypatch):
    res = tmp_path / "res"
    with StagedOutput(res, command="t") as s:
        (s.path / "sub").mkdir()
        (s.path / "sub" / "a").write_text("1")
    monkeypatch.chdir(res / "sub")
    with pytest.raises(OutputError, match="current directory or one of its parents"):
        check_output_dir(res)


# ----------------------------------------------------------------------- progress
def test_progress_is_plain_lines_in_a_log_and_tqdm_on_a_terminal():
    import io

    from ftavc._progress import PlainProgress, progress_bar

    log = io.StringIO()
    bar = progress_bar(total=4, desc="study", stream=log)
    assert isinstance(bar, PlainProgress)
    bar.interval = 0.0
    for _ in range(4):
        bar.update()
    bar.set_postfix_str("simulation")
    bar.close()
    lines = log.getvalue().splitlines()
    assert "\r" not in log.getvalue() and lines[-1] == "study: 4/4 (100 %) simulation"
    silent = io.StringIO()
    with progress_bar(total=2, desc="x", enabled=False, stream=silent) as b:
        b.update(2)
    assert silent.getvalue() == ""

    class Tty(io.StringIO):
        def isatty(self):
            return True

    tty = Tty()
    bar = progress_bar(total=2, desc="x", stream=tty)
    assert not isinstance(bar, PlainProgress)
    bar.update(2)
    bar.close()
    assert "\r" in tty.getvalue()
