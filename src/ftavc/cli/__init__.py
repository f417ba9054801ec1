"""Command line: ``ftavc <command> ...``, and its one top-level error handler.

Each sub-command lives in its own module of this package and defines
``register(subparsers)``, which adds its parser and sets ``func`` (called with the
parsed arguments, returning an exit code). Modules are discovered automatically.
Sub-command modules import only the standard library at module level (heavy
packages -- python-control, scipy, matplotlib, numba, dask -- are imported inside
their ``run`` function), so that ``ftavc --help`` and ``ftavc --version`` are fast.

Exit codes (every command):

===  ==========================================================================
0    success (studies: the claim holds, PASS)
1    a study's claim fails (FAIL), or an unexpected internal error
2    invalid input: a project error (:class:`ftavc.exceptions.FtavcError`) or an
     operating-system error (file not found, not writable, disk full, ...)
3    a study's claim fails only in declared deviations (DEVIATION)
130  interrupted (Ctrl-C); nothing that looks complete is left behind
141  standard output closed early (``ftavc study --list | head -1``)
===  ==========================================================================
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import pkgutil
import sys
import traceback
from collections.abc import Sequence

from .. import __version__
from ..exceptions import FtavcError

__all__ = ["build_parser", "main", "EXIT_INVALID", "EXIT_INTERNAL", "EXIT_INTERRUPTED"]

EXIT_INTERNAL = 1
EXIT_INVALID = 2
EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a shell reports for a closed pipe

_DEBUG_HELP = "show the full Python traceback of an error (for bug reports)"


def build_parser() -> argparse.ArgumentParser:
    """The ``ftavc`` parser with every discovered sub-command."""
    parser = argparse.ArgumentParser(
        prog="ftavc",
        description="Fault-tolerant active vibration control: models, fault detection "
        "(Beard-Jones, parity, RLS), controller libraries, hybrid supervisor, studies.",
        epilog="exit codes: 0 success/PASS, 1 FAIL or internal error, 2 invalid input, "
        "3 DEVIATION, 130 interrupted",
    )
    parser.add_argument("--version", action="version", version=f"ftavc {__version__}")
    parser.add_argument("--debug", action="store_true", help=_DEBUG_HELP)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"{__name__}.{info.name}")
        if hasattr(mod, "register"):
            mod.register(sub)
    for p in sub.choices.values():  # --debug is accepted after the command name too
        if not any("--debug" in a.option_strings for a in p._actions):
            p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                           help=_DEBUG_HELP)
    return parser


def _prefix(args: argparse.Namespace | None) -> str:
    cmd = getattr(args, "command", None)
    return f"ftavc {cmd}" if cmd else "ftavc"


def _os_error_text(exc: OSError, args: argparse.Namespace | None = None) -> str:
    reason = exc.strerror or str(exc) or type(exc).__name__
    paths = [p for p in (exc.filename, getattr(exc, "filename2", None)) if p]
    if paths:
        return f"{' -> '.join(str(p) for p in paths)}: {reason}"
    out = getattr(args, "out", None)
    if out is not None:  # e.g. ENOSPC from a write: name what was being written
        return f"{reason} (while writing --out {out})"
    return reason


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``ftavc`` with ``argv`` (default ``sys.argv[1:]``); returns the exit code.

    The single place where exceptions become messages: a project error prints its
    message (exit 2); an ``OSError`` prints the path and the reason (exit 2); Ctrl-C
    prints ``interrupted`` (exit 130); anything else prints a one-line summary, the
    ftavc version and a hint to re-run with ``--debug`` (exit 1). With ``--debug`` the
    traceback is printed as well.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    args = None
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        debug = bool(getattr(args, "debug", False)) or debug
        if not getattr(args, "func", None):
            parser.print_help()
            return 0
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        sys.stderr.write("\n")
        print(f"{_prefix(args)}: interrupted; no output was completed", file=sys.stderr)
        if debug:
            traceback.print_exc()
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # e.g. ``ftavc study --list | head -1``: stop quietly
        with contextlib.suppress(OSError, ValueError):
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except FtavcError as exc:
        if debug:
            traceback.print_exc()
        print(f"{_prefix(args)}: error: {exc}", file=sys.stderr)
        return EXIT_INVALID
    except OSError as exc:
        if debug:
            traceback.print_exc()
        print(f"{_prefix(args)}: error: {_os_error_text(exc, args)}", file=sys.stderr)
        return EXIT_INVALID
    except SystemExit:
        raise
    except BaseException as exc:  # noqa: BLE001 - the one top-level handler
        if debug:
            traceback.print_exc()
        line = str(exc).strip().splitlines()
        text = f"{type(exc).__name__}: {line[0]}" if line else type(exc).__name__
        print(f"{_prefix(args)}: internal error: {text}\n"
              f"ftavc {__version__}; re-run with --debug for the traceback",
              file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
