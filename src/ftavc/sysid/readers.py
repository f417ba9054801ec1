"""Reading identification datasets: ftavc's own files and plain laboratory recordings.

Accepted (by suffix):

* **NPZ** (``.npz``) and **MATLAB** (``.mat``, v4-v7 via ``scipy.io``; v7.3 is HDF5 and
  read with ``h5py`` when installed) and **HDF5** (``.h5``, ``.hdf5``; datasets at the
  root, scalars as datasets or attributes): arrays ``u`` (N, nu) and ``y`` (N, ny) and
  the rate as ``rate_hz``, ``fs`` (Hz) or ``dt`` (s). Optional: ``input_labels`` /
  ``output_labels`` (default ``u1..``, ``y1..``), ``experiment`` (per-sample
  experiment index), ``excited`` (per experiment; default inferred: the one non-zero
  input, or ``"all"``), ``band_hz`` (excitation band), a JSON ``header`` (ftavc's
  own files: labels, excited, units, meta; its rate is used when no rate array is).
* **CSV** (columns separated by ``,``, ``;``, tabs or whitespace: the separator of the
  column-name row; decimal point ``.``): optional comment lines ``# key: <JSON>``
  (``rate_hz`` / ``fs`` / ``dt``,
  ``samples``, ``band_hz``, ``excited``, ``inputs``, ``outputs``, ``units``, ``meta``),
  a header row of column names and one row per sample. Columns: ``experiment``
  (optional), inputs (``d*``/``u*`` or those named by ``# inputs``), outputs (``y*``
  or ``# outputs``), optionally ``t``/``time`` (s; gives the rate when no header does).
  ftavc writes ``# samples: N``: a file with fewer rows (an interrupted write) is an
  error, not a shorter experiment.

Every problem raises :class:`ftavc.exceptions.DatasetError` (a ``ModelError``) naming
the file and the problem: empty, truncated or not-a-zip NPZ, text named ``.mat``, a
rate that is not a positive number, missing arrays, shape mismatches, NaN/Inf samples.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import scipy.io

from ..exceptions import DatasetError, ModelError
from .dataset import FORMATS, Dataset, Experiment, validate

__all__ = ["load_dataset"]

READABLE = FORMATS + (".h5", ".hdf5")
RATE_KEYS = ("rate_hz", "fs", "dt")


def _number(v: Any, key: str, src: str) -> float:
    try:
        arr = np.asarray(v, dtype=float).ravel()
    except (TypeError, ValueError):
        raise DatasetError(f"{src}: {key} must be a number, got {v!r}") from None
    if arr.size != 1:
        raise DatasetError(f"{src}: {key} must be a single number, got {arr.size} values")
    x = float(arr[0])
    if not np.isfinite(x) or x <= 0:
        raise DatasetError(f"{src}: {key} must be a positive number, got {x!r}")
    return x


def _rate(fields: dict[str, Any], header: dict[str, Any], src: str) -> float:
    for where in (fields, header):
        for key in RATE_KEYS:
            if where.get(key) is not None:
                x = _number(where[key], key, src)
                return 1.0 / x if key == "dt" else x
    raise DatasetError(f"{src}: no sample rate: give rate_hz or fs (Hz) or dt (s)")


def _strings(v: Any) -> list[str]:
    if isinstance(v, str):
        return [v]
    arr = np.atleast_1d(np.asarray(v, dtype=object)).ravel()
    out = []
    for item in arr:
        if isinstance(item, bytes):
            item = item.decode()
        a = np.asarray(item).ravel()
        out.append(str(a[0]).strip() if a.size else "")
    return out


def _header_json(v: Any, src: str) -> dict[str, Any]:
    try:
        text = v.decode() if isinstance(v, bytes) else str(np.asarray(v).ravel()[0])
        head = json.loads(text)
    except (json.JSONDecodeError, IndexError, UnicodeDecodeError) as exc:
        raise DatasetError(f"{src}: the header is not valid JSON ({exc})") from None
    if not isinstance(head, dict):
        raise DatasetError(f"{src}: the header must be a JSON object")
    return head


def _infer_excited(u: np.ndarray, idx: np.ndarray, ids: list, labels: list[str]) -> list[str]:
    out = []
    for i in ids:
        on = np.flatnonzero(np.any(u[idx == i] != 0, axis=0))
        out.append(labels[on[0]] if on.size == 1 else "all")
    return out


def _assemble(fields: dict[str, Any], src: str) -> Dataset:
    """Dataset from flat fields (``u``, ``y``, rate, optional labels/index/header)."""
    header = _header_json(fields["header"], src) if fields.get("header") is not None else {}
    missing = [k for k in ("u", "y") if fields.get(k) is None]
    if missing:
        raise DatasetError(f"{src}: missing array(s) {missing} (has {sorted(fields)})")
    try:
        u = np.asarray(fields["u"], dtype=float)
        y = np.asarray(fields["y"], dtype=float)
    except (TypeError, ValueError) as exc:
        raise DatasetError(f"{src}: u and y must be numeric arrays ({exc})") from None
    u = u.reshape(-1, 1) if u.ndim == 1 else u
    y = y.reshape(-1, 1) if y.ndim == 1 else y
    if u.ndim != 2 or y.ndim != 2:
        raise DatasetError(f"{src}: u and y must be 2-D (samples x channels), got {u.shape}, "
                           f"{y.shape}")
    if u.shape[0] != y.shape[0]:
        raise DatasetError(f"{src}: u has {u.shape[0]} rows but y has {y.shape[0]}")
    if u.shape[0] == 0:
        raise DatasetError(f"{src}: the record is empty (0 samples)")
    rate = _rate(fields, header, src)
    ins = _labels(fields.get("input_labels"), header.get("input_labels"), u.shape[1], "u",
                  "input", src)
    outs = _labels(fields.get("output_labels"), header.get("output_labels"), y.shape[1], "y",
                   "output", src)
    idx = fields.get("experiment")
    idx = np.zeros(u.shape[0], dtype=int) if idx is None else np.asarray(idx).ravel()
    if idx.shape[0] != u.shape[0]:
        raise DatasetError(f"{src}: experiment index has {idx.shape[0]} rows, signals "
                           f"{u.shape[0]}")
    if not np.issubdtype(idx.dtype, np.number) or not np.all(np.isfinite(idx)):
        raise DatasetError(f"{src}: the experiment index must be finite integers")
    idx = idx.astype(int)
    ids = list(dict.fromkeys(idx.tolist()))
    excited = fields.get("excited")
    excited = _strings(excited) if excited is not None else header.get("excited")
    if not excited:
        excited = _infer_excited(u, idx, ids, ins)
    if len(excited) != len(ids):
        raise DatasetError(f"{src}: {len(ids)} experiments but {len(excited)} 'excited' "
                           "entries")
    band = fields.get("band_hz")
    band = header.get("band_hz") if band is None else band
    if band is not None:
        try:
            band = tuple(float(v) for v in np.ravel(np.asarray(band, dtype=float)))
        except (TypeError, ValueError):
            raise DatasetError(f"{src}: band_hz must be two numbers, got {band!r}") from None
        if len(band) != 2:
            raise DatasetError(f"{src}: band_hz must have two entries, got {band}")
        if not np.all(np.isfinite(band)):
            band = None
    exps = tuple(Experiment(u[idx == i], y[idx == i], str(excited[k]).strip())
                 for k, i in enumerate(ids))
    try:
        return Dataset(exps, rate, tuple(ins), tuple(outs), band,
                       dict(header.get("units") or {}), dict(header.get("meta") or {}))
    except DatasetError:
        raise
    except ModelError as exc:
        raise DatasetError(f"{src}: {exc}") from None


def _labels(field, head, n: int, prefix: str, what: str, src: str) -> list[str]:
    raw = field if field is not None else head
    labels = _strings(raw) if raw is not None else [f"{prefix}{i + 1}" for i in range(n)]
    if len(labels) != n:
        raise DatasetError(f"{src}: {n} {what} columns but {len(labels)} {what} labels "
                           f"{labels}")
    return labels


# ----------------------------------------------------------------------- formats
def _read_npz(path: Path, src: str) -> dict[str, Any]:
    if path.stat().st_size == 0:
        raise DatasetError(f"{src}: the file is empty")
    if not zipfile.is_zipfile(path):
        raise DatasetError(f"{src}: not a zip archive (an NPZ is a zip of .npy arrays): the "
                           "file is truncated or not an NPZ")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
        raise DatasetError(f"{src}: not a readable NPZ file (truncated, or not a zip "
                           f"archive: {exc})") from None


def _read_mat(path: Path, src: str) -> dict[str, Any]:
    if path.stat().st_size == 0:
        raise DatasetError(f"{src}: the file is empty")
    with open(path, "rb") as fh:
        magic = fh.read(128)
    if b"MATLAB 7.3" in magic or magic.startswith(b"\x89HDF"):
        return _read_hdf5(path, src)
    try:
        m = scipy.io.loadmat(path)
    except NotImplementedError:  # v7.3: HDF5 inside
        return _read_hdf5(path, src)
    except (scipy.io.matlab.MatReadError, ValueError, TypeError, OSError, IndexError,
            EOFError) as exc:
        raise DatasetError(f"{src}: not a readable MATLAB .mat file ({exc})") from None
    return {k: v for k, v in m.items() if not k.startswith("__")}


def _read_hdf5(path: Path, src: str) -> dict[str, Any]:
    try:
        import h5py
    except ImportError:
        raise DatasetError(f"{src}: HDF5 files (and MATLAB v7.3 .mat) need the optional "
                           "package h5py (pip install h5py)") from None
    out: dict[str, Any] = {}
    try:
        with h5py.File(path, "r") as f:
            for k, v in f.attrs.items():
                out[k] = v
            for k in f:
                if isinstance(f[k], h5py.Dataset):
                    out[k] = f[k][()]
    except OSError as exc:
        raise DatasetError(f"{src}: not a readable HDF5 file ({exc})") from None
    mat73 = path.suffix.lower() == ".mat"
    for k in ("u", "y"):
        if mat73 and k in out and np.ndim(out[k]) == 2:
            out[k] = np.asarray(out[k]).T  # MATLAB is column-major
    for k in ("input_labels", "output_labels", "excited"):
        if k in out and np.asarray(out[k]).dtype == object and mat73:
            del out[k]  # cell arrays are object references in v7.3: use the defaults
    for k, v in list(out.items()):
        if isinstance(v, bytes):
            out[k] = v.decode()
    return out


def _csv_header(fh, src: str) -> tuple[dict[str, Any], list[str], str | None]:
    header: dict[str, Any] = {}
    line = fh.readline()
    while line.startswith("#"):
        key, sep, val = line[1:].partition(":")
        if sep:
            try:
                header[key.strip()] = json.loads(val)
            except json.JSONDecodeError as exc:
                raise DatasetError(f"{src}: bad header line {line.strip()!r} ({exc})") from None
        line = fh.readline()
    if not line.strip():
        raise DatasetError(f"{src}: no column-name row (the file is empty or only comments)")
    delim = _delimiter(line)
    cols = [c.strip() for c in line.strip().split(delim)]
    return header, cols, delim


def _delimiter(line: str) -> str | None:
    """The column separator of the column-name row: ``,``, ``;``, tab or whitespace (None)."""
    counts = {d: line.count(d) for d in (",", ";", "\t")}
    best = max(counts, key=lambda d: counts[d])
    return best if counts[best] else None


def _read_csv(path: Path, src: str) -> dict[str, Any]:
    delim: str | None = ","
    with open(path, errors="strict") as fh:
        try:
            header, cols, delim = _csv_header(fh, src)
            data = np.loadtxt(fh, delimiter=delim, ndmin=2)
        except UnicodeDecodeError:
            raise DatasetError(f"{src}: not a text (CSV) file") from None
        except DatasetError:
            raise
        except ValueError as exc:
            name = {",": "comma", ";": "semicolon", "\t": "tab", None: "whitespace"}[delim]
            hint = ("; decimal commas are not read: write numbers with a '.'"
                    if delim != "," and "," in str(exc) else "; a truncated last row?")
            raise DatasetError(f"{src}: cannot parse the samples as {name}-separated "
                               f"columns (the separator of the column-name row) ({exc})"
                               f"{hint}") from None
    if "samples" in header:
        want = int(_number(header["samples"], "samples", src))
        if data.shape[0] != want:
            raise DatasetError(f"{src}: truncated: the header says {want} samples, the file "
                               f"has {data.shape[0]} rows (an interrupted write?)")
    if data.shape[0] == 0:
        raise DatasetError(f"{src}: no sample rows")
    if data.shape[1] != len(cols):
        raise DatasetError(f"{src}: {len(cols)} column names but {data.shape[1]} columns")
    named_in, named_out = header.get("inputs"), header.get("outputs")
    ins = list(named_in) if named_in else [c for c in cols if c and c[0] in "ud"]
    outs = list(named_out) if named_out else [c for c in cols if c.startswith("y")]
    extra = [c for c in ("experiment", "t", "time") if c in cols]
    unknown = [c for c in cols if c not in ins + outs + extra]
    if unknown:
        raise DatasetError(f"{src}: unknown column(s) {unknown}; expected experiment, t/time, "
                           "inputs d*/u*, outputs y* (or name them with '# inputs: [...]', "
                           "'# outputs: [...]')")
    absent = [c for c in ins + outs if c not in cols]
    if absent:
        raise DatasetError(f"{src}: column(s) {absent} named in the header are missing")
    fields: dict[str, Any] = {k: header.get(k) for k in RATE_KEYS + ("band_hz", "excited")}
    tcol = next((c for c in ("t", "time") if c in cols), None)
    if all(fields[k] is None for k in RATE_KEYS) and tcol is not None:
        t = data[:, cols.index(tcol)]
        dts = np.diff(t)
        if dts.size == 0 or not np.all(dts > 0) or np.ptp(dts) > 1e-6 * np.mean(dts):
            raise DatasetError(f"{src}: the {tcol!r} column is not uniformly increasing: "
                               "give '# rate_hz: <Hz>'")
        fields["dt"] = float(np.mean(dts))
    if all(fields[k] is None for k in RATE_KEYS):
        raise DatasetError(f"{src}: no sample rate: add a comment line '# rate_hz: <Hz>' "
                           "(or '# dt: <s>') above the column names, or a 't'/'time' "
                           "column (s)")
    fields.update(u=data[:, [cols.index(c) for c in ins]],
                  y=data[:, [cols.index(c) for c in outs]],
                  input_labels=ins, output_labels=outs,
                  experiment=data[:, cols.index("experiment")] if "experiment" in cols
                  else None,
                  header=json.dumps({k: header[k] for k in ("units", "meta") if k in header}))
    if not ins or not outs:
        raise DatasetError(f"{src}: need at least one input (d*/u*) and one output (y*) "
                           f"column, got {cols}")
    return fields


def load_dataset(path: str | Path, inputs: Sequence[str] | None = None,
                 outputs: Sequence[str] | None = None) -> Dataset:
    """Read a dataset (NPZ, CSV, .mat or HDF5 by suffix) and check it against the schema.

    Parameters
    ----------
    path : path-like
    inputs, outputs : sequence of str, optional
        Channels that must be present (a missing one raises ``DatasetError``).
    """
    path = Path(path)
    if not path.exists():
        raise DatasetError(f"dataset file {str(path)!r} does not exist")
    if not path.is_file():
        raise DatasetError(f"dataset path {str(path)!r} is not a file")
    suffix = path.suffix.lower()
    src = path.name
    readers = {".npz": _read_npz, ".mat": _read_mat, ".csv": _read_csv, ".h5": _read_hdf5,
               ".hdf5": _read_hdf5}
    if suffix not in readers:
        raise DatasetError(f"dataset file must end in one of {READABLE}, got {src!r}")
    ds = _assemble(readers[suffix](path, src), src)
    try:
        validate(ds, inputs, outputs)
    except DatasetError:
        raise
    except ModelError as exc:
        raise DatasetError(f"{src}: {exc}") from None
    return ds
