"""What every study run writes (``timeseries.npz``, ``summary.json``, figures) and how.

Every ftavc command that writes a directory (``model``, ``identify``, ``study``,
``run``, ``demo``) writes it through :class:`StagedOutput`: the files go into a
temporary sibling directory, a completion marker (:data:`MARKER`, holding the command
and the ftavc version) is written last, and the directory is renamed into place. An
interrupted or failed command therefore leaves nothing that looks complete; an earlier
ftavc result at ``--out`` is replaced whole (never mixed with the new files); any other
non-empty directory is refused unless ``force``. Single data files are written by
:func:`atomic_file` (temporary file + ``os.replace``) and are never overwritten
without ``force``.

``timeseries.npz`` layout (one file per run; the primary run's is ``timeseries.npz``,
the others ``timeseries_<variant>.npz``):

==================  ==============  =====================================================
key                 shape           meaning
==================  ==============  =====================================================
``t``               (n,)            time (s)
``mode``            (n,) int        fault-mode code (bit k set = fault with bit k flagged)
``mode_codes``      (m,) int        the codes the run can take ...
``mode_names``      (m,) str        ... and their names (``none``, ``u1``, ``u1+u2``, ...)
``residual``        (n, k)          continuous residual per monitored fault
``threshold``       (k,)            detection thresholds
``discrete``        (n, k) bool     discrete residual vector (eq. 2-16 / 3-21)
``fault_active``    (n, k) bool     injected faults, one column per monitored fault
``fault_names``     (k,) str        fault names (``u1``, ``u2``, ``mass``)
``fault_bits``      (k,) int        the mode bit each fault column corresponds to
``y``               (n, ny)         sensor signals (V)
``u_cmd``           (n, nu)         actuator commands (V) when available
``u_applied``       (n, nu)         what reached the structure (V) when available
==================  ==============  =====================================================
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from .._json import jsonable
from ..exceptions import OutputError

__all__ = ["REQUIRED_ARRAYS", "save_timeseries", "load_timeseries", "jsonable", "write_json",
           "run_figure", "MARKER", "StagedOutput", "atomic_file", "check_output_dir",
           "check_output_file", "is_ftavc_result"]

REQUIRED_ARRAYS = ("t", "mode", "mode_codes", "mode_names", "residual", "threshold",
                   "fault_active", "fault_names", "fault_bits")


def save_timeseries(path: str | Path, arrays: Mapping[str, Any]) -> Path:
    missing = [k for k in REQUIRED_ARRAYS if k not in arrays]
    if missing:
        raise ValueError(f"time series lacks {missing}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    out = {}
    for k, v in arrays.items():
        a = np.asarray(v)
        if a.dtype.kind in "OU":
            a = np.asarray([str(x) for x in np.ravel(a)], dtype=str).reshape(a.shape)
        out[k] = a
    _savez_reproducible(path, out)
    return path


def _savez_reproducible(path: Path, arrays: Mapping[str, np.ndarray]) -> None:
    """``np.savez_compressed`` with fixed zip timestamps: same arrays, same bytes."""
    import io
    import zipfile

    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for k, a in arrays.items():
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asanyarray(a), allow_pickle=False)
            info = zipfile.ZipInfo(f"{k}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, buf.getvalue())


def save_timeseries_mat(path: str | Path, arrays: Mapping[str, Any]) -> Path:
    """The same arrays as a MATLAB ``.mat`` file (``scipy.io.savemat``, v5 format).

    Names are kept (``t``, ``mode``, ``residual``, ``fault_active``, ...); string arrays
    become MATLAB char matrices; booleans are stored as uint8.
    """
    import scipy.io

    path = Path(path)
    out = {}
    for k, v in arrays.items():
        a = np.asarray(v)
        if a.dtype.kind in "OU":
            a = np.asarray([str(x) for x in np.ravel(a)], dtype=str)
        elif a.dtype.kind == "b":
            a = a.astype(np.uint8)
        out[k] = a
    scipy.io.savemat(path, out, do_compression=True, oned_as="column")
    # the v5 header's 116 text bytes hold the creation time: fix them (reproducible bytes)
    with open(path, "r+b") as fh:
        fh.write(b"MATLAB 5.0 MAT-file, written by ftavc".ljust(116, b" "))
    return path


def load_timeseries(path: str | Path) -> dict[str, np.ndarray]:
    with np.load(Path(path), allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def write_json(path: str | Path, obj: Any) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(jsonable(obj), indent=2, allow_nan=False) + "\n",
                    encoding="utf-8")
    return path


def run_figure(arrays: Mapping[str, Any], title: str, path: str | Path,
               sensor: int = 0) -> list[Path]:
    """The four-panel time history of a run (moved to :func:`ftavc.studies.figures.run_figure`;
    imported lazily so matplotlib loads only when a figure is drawn)."""
    from .figures import run_figure as _run_figure

    return _run_figure(arrays, title, path, sensor)


# --------------------------------------------------------------------------------------
# Safe outputs: validation before work, staged directories, atomic data files
# --------------------------------------------------------------------------------------

MARKER = ".ftavc-complete.json"
"""Completion marker written last into every ftavc result directory."""

_TMP_TAG = ".ftavc-tmp-"
_OLD_TAG = ".ftavc-old-"


def is_ftavc_result(path: str | Path) -> bool:
    """True if ``path`` is a directory holding a completed ftavc result (its marker)."""
    return (Path(path) / MARKER).is_file()


def _foreign_files(out: Path) -> list[str]:
    """Files in an ftavc result directory that its marker does not list (added later)."""
    try:
        listed = set(json.loads((out / MARKER).read_text(encoding="utf-8")).get("files", []))
    except (OSError, ValueError, AttributeError):
        return []
    present = {str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()}
    return sorted(present - listed - {MARKER})


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _probe_writable(directory: Path, target: Path, option: str) -> None:
    """Create and remove a temporary directory in ``directory`` (the real test)."""
    if not directory.is_dir():
        raise OutputError(f"{option} {target}: {directory} is a file, not a directory")
    try:
        probe = tempfile.mkdtemp(prefix=".ftavc-probe-", dir=directory)
    except OSError as exc:
        raise OutputError(f"{option} {target}: cannot write in {directory}: "
                          f"{exc.strerror or exc}") from None
    os.rmdir(probe)


def _protected(path: Path) -> str | None:
    """Why replacing ``path`` whole would be destructive (home, cwd or its ancestors)."""
    try:
        real = path.resolve()
        cwd = Path.cwd().resolve()
    except OSError:
        return None
    if real == Path(real.anchor) or real == Path.home().resolve():
        return "it is the home or root directory"
    if real == cwd or real in cwd.parents:
        return "it is the current directory or one of its parents"
    return None


def check_output_dir(out: str | Path, force: bool = False, option: str = "--out") -> Path:
    """Validate a result directory before any expensive work; returns it as a Path.

    Refuses (:class:`~ftavc.exceptions.OutputError`, naming the path and the reason) an
    existing file, a location that cannot be written, and an existing non-empty
    directory that is not an earlier ftavc result (unless ``force``). An empty
    directory or an earlier ftavc result is accepted: it will be replaced whole.
    """
    out = Path(out)
    if out.exists() or out.is_symlink():
        if not out.is_dir():
            raise OutputError(f"{option} {out}: is an existing file; give a directory")
        if any(out.iterdir()):
            why = _protected(out)
            if why:
                raise OutputError(f"{option} {out}: refusing to replace it ({why}); give a "
                                  "new directory")
            if not is_ftavc_result(out) and not force:
                raise OutputError(
                    f"{option} {out}: is a non-empty directory that is not an ftavc result "
                    f"(no {MARKER}); give a new or empty directory, or pass --force to "
                    "replace it whole")
            extra = _foreign_files(out) if is_ftavc_result(out) else []
            if extra and not force:
                shown = ", ".join(extra[:3]) + (" ..." if len(extra) > 3 else "")
                raise OutputError(
                    f"{option} {out}: is an earlier ftavc result, but holds files ftavc did "
                    f"not write ({shown}); move them, or pass --force to replace the "
                    "directory whole")
        _probe_writable(_nearest_existing(out.parent.absolute()), out, option)
        return out
    _probe_writable(_nearest_existing(out.absolute()), out, option)
    return out


def check_output_file(path: str | Path, force: bool = False, option: str = "--out",
                      suffixes: Sequence[str] | None = None,
                      make_parents: bool = False) -> Path:
    """Validate a data-file destination before any expensive work; returns it.

    Refuses a wrong suffix (when ``suffixes`` is given), an existing directory, an
    existing file (unless ``force``), a location that cannot be written and (unless
    ``make_parents``) a parent directory that does not exist: a typo in a file's
    directory must not silently create directories (output *directories*, the ``--out
    DIR`` of study / run / demo / campaign / identify, are created with their parents).
    """
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{option} {path}: is an existing directory; give a file name")
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise OutputError(f"{option} {path}: unsupported file type {path.suffix or '(none)'!r}"
                          f"; use one of {', '.join(suffixes)}")
    if path.exists() and not force:
        raise OutputError(f"{option} {path}: file exists; pass --force to overwrite it")
    parent = path.absolute().parent
    _probe_writable(_nearest_existing(parent), path, option)
    if not make_parents and not parent.is_dir():
        raise OutputError(f"{option} {path}: the directory {parent} does not exist; create "
                          "it first (mkdir -p) or give a file in an existing directory")
    return path


def _make_parents(directory: Path) -> list[Path]:
    """``mkdir -p directory``; returns the directories created (deepest last)."""
    created = []
    p = directory
    while not p.exists():
        created.append(p)
        p = p.parent
    directory.mkdir(parents=True, exist_ok=True)
    return created[::-1]


def _remove_empty(created: list[Path]) -> None:
    for p in reversed(created):
        with contextlib.suppress(OSError):
            p.rmdir()


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o777 & ~mask


@contextlib.contextmanager
def atomic_file(path: str | Path, force: bool = False,
                option: str = "--out") -> Iterator[Path]:
    """Write one file atomically: yields a temporary sibling path (same suffix).

    On normal exit the temporary file replaces ``path`` (``os.replace``); on any
    exception, including ``KeyboardInterrupt``, it is removed and ``path`` is untouched.
    """
    path = check_output_file(path, force=force, option=option)
    created = _make_parents(path.absolute().parent)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}{_TMP_TAG}", suffix=path.suffix,
                               dir=path.absolute().parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        if path.exists() and not force:  # appeared while we worked
            raise OutputError(f"{option} {path}: file exists; pass --force to overwrite it")
        os.chmod(tmp_path, _umask_mode() & 0o666)
        os.replace(tmp_path, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        _remove_empty(created)
        raise


class StagedOutput:
    """A result directory written in a temporary sibling and published when complete.

    ::

        staged = StagedOutput(out, command="study m2-high-order")  # validates now
        with staged:
            write_everything_into(staged.path)
        files = [staged.final_path(p) for p in written]

    Construction validates ``out`` (:func:`check_output_dir`). Entering creates the
    hidden sibling ``.<name>.ftavc-tmp-XXXX`` (:attr:`path`); a normal exit writes
    :data:`MARKER` (command, ftavc version, file list) last and renames the sibling to
    ``out``, replacing an earlier result whole. Any exception (also Ctrl-C) removes the
    sibling, so nothing that looks complete is left behind and ``out`` is untouched.
    """

    def __init__(self, out: str | Path, command: str, force: bool = False,
                 option: str = "--out"):
        self.final = check_output_dir(out, force=force, option=option)
        self.command = command
        self.force = force
        self.option = option
        self.path: Path | None = None
        self._created: list[Path] = []

    def final_path(self, p: str | Path) -> Path:
        """Where a file written under :attr:`path` ends up after publishing."""
        p = Path(p)
        if self.path is None:
            return p
        try:
            return self.final / p.relative_to(self.path)
        except ValueError:
            return p

    def __enter__(self) -> StagedOutput:
        parent = self.final.absolute().parent
        self._created = _make_parents(parent)
        self.path = Path(tempfile.mkdtemp(prefix=f".{self.final.name}{_TMP_TAG}", dir=parent))
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        assert self.path is not None
        if exc_type is not None:
            shutil.rmtree(self.path, ignore_errors=True)
            _remove_empty(self._created)
            return
        try:
            self._publish()
        except BaseException:
            shutil.rmtree(self.path, ignore_errors=True)
            raise

    def _publish(self) -> None:
        stage, final = self.path, self.final
        files = sorted(str(p.relative_to(stage)) for p in stage.rglob("*") if p.is_file())
        (stage / MARKER).write_text(json.dumps(
            {"command": self.command, "ftavc_version": __version__, "files": files},
            indent=2) + "\n", encoding="utf-8")
        os.chmod(stage, _umask_mode())
        old = None
        if final.exists() or final.is_symlink():
            check_output_dir(final, force=self.force, option=self.option)  # changed meanwhile?
            if final.is_dir() and not any(final.iterdir()):
                final.rmdir()
            else:
                old = Path(tempfile.mkdtemp(prefix=f".{final.name}{_OLD_TAG}",
                                            dir=final.absolute().parent))
                os.rmdir(old)
                os.rename(final, old)
        os.rename(stage, final)
        if old is not None:
            if old.is_symlink():  # --out was a link: drop the link, never its target
                old.unlink()
            else:
                shutil.rmtree(old, ignore_errors=True)
