"""Issue 12 item 5: ``ftavc --help`` imports nothing heavy; every option has help text."""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

import pytest

from ftavc.cli import build_parser

HEAVY = ("control", "scipy", "matplotlib", "numba", "dask", "slycot")

_PROBE = """
import sys
from ftavc.cli import build_parser
p = build_parser()
p.format_help()
for sub in p._subparsers._group_actions[0].choices.values():
    sub.format_help()
print(",".join(sorted(m for m in {heavy!r} if m in sys.modules)))
"""


def test_parser_imports_no_heavy_module():
    """Build the parser and every sub-command's help in a fresh interpreter."""
    out = subprocess.run([sys.executable, "-c", _PROBE.format(heavy=HEAVY)],
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"heavy modules imported by the parser: {out.stdout}"


def test_help_and_version_are_fast():
    """Loose bound (the target is ~0.3 s; a loaded 2-core machine must not flake)."""
    for args in (["--help"], ["--version"]):
        t0 = time.perf_counter()
        res = subprocess.run([sys.executable, "-m", "ftavc", *args], capture_output=True,
                             text=True)
        dt = time.perf_counter() - t0
        assert res.returncode == 0, res.stderr
        assert dt < 1.5, f"ftavc {args[0]} took {dt:.2f} s"
    assert "ftavc 0." in res.stdout


def test_preset_choices_match_the_models():
    from ftavc.cli import model
    from ftavc.models import PRESETS

    assert tuple(sorted(PRESETS)) == model.PRESET_NAMES
    try:
        from ftavc.models import PLATE_PRESETS
    except ImportError:  # pragma: no cover - plates not in this installation
        return
    assert tuple(sorted(PLATE_PRESETS)) == model.PLATE_NAMES


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    return dict(parser._subparsers._group_actions[0].choices)


def test_every_option_has_help_text():
    missing = []
    for name, sub in _subparsers(build_parser()).items():
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            if not action.help or action.help == argparse.SUPPRESS:
                missing.append(f"{name} {'/'.join(action.option_strings) or action.dest}")
    assert not missing, f"options without help text: {missing}"


@pytest.mark.parametrize("name", sorted(_subparsers(build_parser())))
def test_help_renders_without_literal_percent_escapes(name):
    text = _subparsers(build_parser())[name].format_help()
    assert "%%" not in text and "%(" not in text, text


def test_debug_flag_before_and_after_the_command():
    p = build_parser()
    assert p.parse_args(["--debug", "model"]).debug is True
    assert p.parse_args(["model", "--debug"]).debug is True
    assert p.parse_args(["model"]).debug is False


_NOT_YET_WRAPPED: set[str] = set()


@pytest.mark.parametrize("name", [
    pytest.param(n, marks=pytest.mark.xfail(reason="cli/export.py, cli/hil.py: use "
                                            "ftavc.cli._common.HelpFormatter", strict=False))
    if n in _NOT_YET_WRAPPED else n for n in sorted(_subparsers(build_parser()))])
def test_help_description_is_wrapped_and_examples_kept(name, monkeypatch):
    """No help line runs past the terminal width (80 columns) except a verbatim command
    example; example lines keep their indentation and line breaks."""
    monkeypatch.setenv("COLUMNS", "80")
    sub = _subparsers(build_parser())[name]
    text = sub.format_help()
    long = [ln for ln in text.splitlines() if len(ln) > 80 and not ln.startswith("  ftavc ")]
    assert not long, f"ftavc {name} --help: unwrapped lines {long}"
    for ln in (sub.epilog or "").splitlines():
        if ln.startswith("  ftavc "):
            assert f"\n{ln}\n" in f"\n{text}\n", f"example reflowed: {ln!r}"


@pytest.mark.parametrize("address", ["tcp://10.0.0.5:8786", "localhost:8786", "tls://h:1",
                                     "tcp://[::1]:8786", "inproc://10.0.0.5/1234/1"])
def test_scheduler_addresses_dask_accepts_pass(address):
    from ftavc.cli.campaign import check_scheduler

    assert check_scheduler(address) == address


@pytest.mark.parametrize("address", ["notanaddress", "tcp://h", "tcp://h:0", "h:99999",
                                     "http://h:80", "h:80/x", ""])
def test_malformed_scheduler_addresses_are_refused(address):
    from ftavc.cli.campaign import check_scheduler
    from ftavc.exceptions import InputError

    with pytest.raises(InputError, match="not a scheduler address"):
        check_scheduler(address)
