"""Helpers shared by the sub-commands: output options, argument checks, reporting.

Standard library only at module level (``ftavc --help`` must stay fast). The output
mechanics themselves (validation of ``--out``, staged directories, atomic files) are in
:mod:`ftavc.studies.outputs`; the functions here wrap them with the CLI's wording.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Iterable
from pathlib import Path

from ..exceptions import InputError

__all__ = [
    "InputError",
    "HelpFormatter",
    "check_seed",
    "add_output_flags",
    "check_int_range",
    "check_number",
    "progress_enabled",
    "report_written",
    "tty_progress",
    "staged_output",
    "atomic_file",
    "check_output_dir",
    "check_output_file",
]


class HelpFormatter(argparse.HelpFormatter):
    """Wraps the description and epilog to the terminal like the default formatter, but
    keeps indented lines (command examples) and line breaks as written."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        import textwrap

        lines = []
        for line in text.splitlines():
            if not line.strip() or line[0].isspace():
                lines.append(indent + line)
            else:
                lines.append(textwrap.fill(line, width, initial_indent=indent,
                                           subsequent_indent=indent))
        return "\n".join(lines)


def check_seed(seed: int | None, option: str = "--seed") -> int | None:
    """Raise :class:`InputError` unless ``seed`` is None or an integer in [0, 2**63)."""
    if seed is not None and not 0 <= seed < 2**63:
        raise InputError(f"{option} = {seed}: must be an integer >= 0 (and < 2**63)")
    return seed


def add_output_flags(p: argparse.ArgumentParser, what: str = "the output directory") -> None:
    """``--force``, ``--quiet`` and ``--no-progress`` (every writing command has them)."""
    p.add_argument("--force", action="store_true",
                   help=f"replace {what} even if it exists and is not an earlier ftavc "
                   "result (an earlier ftavc result is always replaced whole)")
    p.add_argument("--quiet", action="store_true",
                   help="do not list the files written")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bars (they are shown only on a terminal anyway; in a "
                   "log, plain progress lines are printed)")


def check_number(value: float, option: str, *, low: float | None = None,
                 high: float | None = None, low_open: bool = False) -> float:
    """Raise :class:`InputError` unless ``value`` is finite and within the range."""
    if not math.isfinite(value):
        raise InputError(f"{option} = {value}: must be a finite number")
    if low is not None and (value < low or (low_open and value == low)):
        raise InputError(f"{option} = {value:g}: must be {'>' if low_open else '>='} {low:g}")
    if high is not None and value > high:
        raise InputError(f"{option} = {value:g}: must be <= {high:g}")
    return value


def check_int_range(value: int, option: str, low: int, high: int, why: str = "") -> int:
    """Raise :class:`InputError` unless ``low <= value <= high``."""
    if not low <= value <= high:
        extra = f" ({why})" if why else ""
        raise InputError(f"{option} = {value}: must be between {low} and {high}{extra}")
    return value


def progress_enabled(args: argparse.Namespace) -> bool:
    """False with ``--no-progress``; the bars themselves decide terminal vs. log lines."""
    return not getattr(args, "no_progress", False)


def tty_progress(args: argparse.Namespace) -> bool:
    """Progress for code that draws ``tqdm`` bars itself: only when stderr is a terminal."""
    return progress_enabled(args) and sys.stderr.isatty()


def report_written(paths: Iterable[str | Path], quiet: bool = False) -> None:
    """Print ``wrote PATH`` for every file written (nothing with ``--quiet``)."""
    if quiet:
        return
    for p in paths:
        print(f"wrote {p}")
    sys.stdout.flush()


def check_output_dir(out: str | Path, force: bool = False) -> Path:
    """See :func:`ftavc.studies.outputs.check_output_dir`."""
    from ..studies.outputs import check_output_dir as _check

    return _check(out, force=force)


def check_output_file(path: str | Path, force: bool = False,
                      suffixes: Iterable[str] | None = None) -> Path:
    """See :func:`ftavc.studies.outputs.check_output_file`."""
    from ..studies.outputs import check_output_file as _check

    return _check(path, force=force, suffixes=None if suffixes is None else tuple(suffixes))


def staged_output(out: str | Path, command: str, force: bool = False):
    """A validated :class:`ftavc.studies.outputs.StagedOutput` (enter it to write)."""
    from ..studies.outputs import StagedOutput

    return StagedOutput(out, command=command, force=force)


def atomic_file(path: str | Path, force: bool = False):
    """See :func:`ftavc.studies.outputs.atomic_file` (a context manager)."""
    from ..studies.outputs import atomic_file as _atomic

    return _atomic(path, force=force)
