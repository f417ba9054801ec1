"""A structure given by its modal data, and the converter from an FE modal export.

:class:`ModalStructure` holds natural frequencies, damping ratios, the modal input matrix
(modal force per volt of every disturbance and actuator, mass-normalised modes) and the
modal output matrix (sensor volts per unit modal displacement or velocity). Its
:meth:`~ModalStructure.statespace` is the decoupled modal model of eq. 3-2 / 3-3 in the
conventions of :class:`~ftavc.models.beam.PiezoBeam` (``x = [eta, eta_dot]``, inputs
``d``/``d1..``, ``u1..``, outputs ``y1..``). It is read from NPZ, MATLAB ``.mat``, JSON
or CSV (:func:`load_modal`; schema in ``docs/modal-structure.md``).

:func:`from_fe_export` builds one from any FE package's modal export: for each mode, the
normal slope (rotation) of the mass-normalised mode shape at points along every patch
boundary. The piezo model is ours (:mod:`ftavc.models.plate`): a patch is a line moment
along its boundary, so its modal force per volt and its charge per unit modal coordinate
are the same boundary integral

.. math::

    \\Theta_{pk} = e_p\\, z_{c,p} \\oint_{\\partial P} \\frac{\\partial \\phi_k}{\\partial n}\\, ds
                \\approx e_p z_{c,p} \\sum_i ds_i\\, (\\partial \\phi_k / \\partial n)_i

with ``e = |d31| E_p / (1 - nu_p)`` on a plate, ``|d31| E_p`` on a beam, ``z_c = (h +
t_p)/2``; ``B = Theta`` (modal), ``y = R_t Theta_s^T eta_dot`` (strain rate) or
``Theta_s^T eta / C_f`` (strain).
"""

from __future__ import annotations

import csv
import json
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import control
import numpy as np

from .._validation import check_positive
from ..exceptions import ModelError
from . import piezo
from .materials import PiezoMaterial

__all__ = ["FETransducer", "ModalStructure", "from_fe_export", "load_modal", "save_modal"]

OUTPUT_KINDS = ("velocity", "displacement")
_IN = re.compile(r"^(d\d*|u\d+)$")
_OUT = re.compile(r"^y\d+$")


@dataclass(frozen=True)
class ModalStructure:
    """A structure given by modal data (mass-normalised modes).

    Parameters
    ----------
    frequencies_hz : array (n,)
        Undamped natural frequencies, Hz (> 0).
    damping : float or array (n,)
        Modal damping ratios (>= 0).
    input_matrix : array (n, n_inputs)
        Modal force per volt ``phi_k^T Theta`` of each input (N / V per unit modal mass).
    output_matrix : array (n_outputs, n)
        Sensor volts per unit modal velocity (``output = "velocity"``) or displacement.
    output : {"velocity", "displacement"}
    input_names : sequence of str
        ``d`` / ``d1, d2..`` (disturbances) then ``u1..`` (actuators). Default: ``d, u1..``.
    output_names : sequence of str
        ``y1..`` (default).
    feedthrough : array (n_outputs, n_inputs), optional
    name : str
    """

    frequencies_hz: np.ndarray
    damping: Any
    input_matrix: np.ndarray
    output_matrix: np.ndarray
    output: str = "velocity"
    input_names: tuple[str, ...] | None = None
    output_names: tuple[str, ...] | None = None
    feedthrough: np.ndarray | None = None
    name: str = "modal_structure"
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        where = f"{self.source}: " if self.source else ""
        f = _array(self.frequencies_hz, "frequencies_hz", 1, where)
        n = f.size
        if n == 0:
            raise ModelError(f"{where}frequencies_hz is empty: give at least one mode")
        piezo.check_model_size(n, f"{where}ModalStructure")
        if np.any(f <= 0):
            k = int(np.argmax(f <= 0))
            raise ModelError(f"{where}frequencies_hz[{k}] = {f[k]}: must be > 0")
        z = np.atleast_1d(_array(self.damping, "damping", None, where)).ravel()
        if z.size == 1:
            z = np.full(n, z[0])
        if z.size != n:
            raise ModelError(f"{where}damping has {z.size} entries: give one or one per mode "
                             f"({n})")
        if np.any(z < 0):
            raise ModelError(f"{where}damping[{int(np.argmax(z < 0))}] is negative")
        B = _array(self.input_matrix, "input_matrix", 2, where, rows=n)
        C = _array(self.output_matrix, "output_matrix", 2, where, cols=n)
        if self.output not in OUTPUT_KINDS:
            raise ModelError(f"{where}output = {self.output!r}: must be one of {OUTPUT_KINDS}")
        inames = _names(self.input_names, B.shape[1], "input_names", where, _IN,
                        piezo.input_names(1, B.shape[1] - 1) if B.shape[1] > 1 else ["u1"])
        onames = _names(self.output_names, C.shape[0], "output_names", where, _OUT,
                        [f"y{i + 1}" for i in range(C.shape[0])])
        D = np.zeros((C.shape[0], B.shape[1])) if self.feedthrough is None else _array(
            self.feedthrough, "feedthrough", 2, where, rows=C.shape[0], cols=B.shape[1])
        piezo.check_io(B, C)
        for k, v in (("frequencies_hz", f), ("damping", z), ("input_matrix", B),
                     ("output_matrix", C), ("input_names", tuple(inames)),
                     ("output_names", tuple(onames)), ("feedthrough", D)):
            object.__setattr__(self, k, v)

    @property
    def n_modes(self) -> int:
        return int(self.frequencies_hz.size)

    @property
    def natural_frequencies_hz(self) -> np.ndarray:
        return self.frequencies_hz.copy()

    @property
    def damping_ratios(self) -> np.ndarray:
        return self.damping.copy()

    def statespace(self) -> control.StateSpace:
        """Modal model ``x = [eta, eta_dot]``, ``eta'' + 2 zeta w eta' + w^2 eta = B u``."""
        n = self.n_modes
        w = 2 * np.pi * self.frequencies_hz
        A = np.block([[np.zeros((n, n)), np.eye(n)],
                      [-np.diag(w**2), -np.diag(2 * self.damping * w)]])
        B = np.vstack([np.zeros_like(self.input_matrix), self.input_matrix])
        Z = np.zeros_like(self.output_matrix)
        if self.output == "velocity":
            C = np.hstack([Z, self.output_matrix])
        else:
            C = np.hstack([self.output_matrix, Z])
        states = [f"eta{i + 1}" for i in range(n)] + [f"deta{i + 1}" for i in range(n)]
        return control.ss(A, B, C, self.feedthrough, inputs=list(self.input_names),
                          outputs=list(self.output_names), states=states, name=self.name)

    modal_statespace = statespace

    def as_dict(self) -> dict[str, Any]:
        """The schema's keys (what :func:`save_modal` writes)."""
        return {"frequencies_hz": self.frequencies_hz, "damping": self.damping,
                "input_matrix": self.input_matrix, "output_matrix": self.output_matrix,
                "output": self.output, "input_names": list(self.input_names),
                "output_names": list(self.output_names), "feedthrough": self.feedthrough}


# ---------------------------------------------------------------------- validation helpers
def _array(v: Any, key: str, ndim: int | None, where: str, rows: int | None = None,
           cols: int | None = None) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"{where}{key} must be numeric, got {type(v).__name__}") from None
    if ndim == 1:
        a = a.ravel() if a.ndim == 2 and 1 in a.shape else a
        if a.ndim != 1:
            raise ModelError(f"{where}{key} must be a vector, got shape {a.shape}")
    if ndim == 2:
        if a.ndim == 1 and rows is not None and a.size == rows:
            a = a.reshape(-1, 1)
        elif a.ndim == 1 and cols is not None and a.size == cols:
            a = a.reshape(1, -1)
        if a.ndim != 2:
            raise ModelError(f"{where}{key} must be a matrix, got shape {a.shape}")
        want = (rows if rows is not None else "*", cols if cols is not None else "*")
        if (rows is not None and a.shape[0] != rows) or (cols is not None and a.shape[1] != cols):
            raise ModelError(f"{where}{key} has shape {a.shape}; expected {want} "
                             "(n_modes rows for input_matrix, n_modes columns for "
                             "output_matrix)")
    if a.size and not np.all(np.isfinite(a)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
        raise ModelError(f"{where}{key} has a non-finite entry at {bad}")
    return a


def _names(v: Any, count: int, key: str, where: str, pattern: re.Pattern,
           default: list[str]) -> list[str]:
    if v is None:
        return default
    if isinstance(v, str):
        v = [s.strip() for s in v.split(",") if s.strip()]
    names = [str(s).strip() for s in np.ravel(np.asarray(v, dtype=object))]
    if len(names) != count:
        raise ModelError(f"{where}{key} has {len(names)} names for {count} columns/rows")
    for s in names:
        if not pattern.match(s):
            raise ModelError(f"{where}{key}: {s!r} is not a valid label (inputs: d, d1.., "
                             "u1..; outputs: y1..)")
    if len(set(names)) != len(names):
        raise ModelError(f"{where}{key} has a repeated name: {names}")
    return names


# ---------------------------------------------------------------------- file formats
REQUIRED = ("frequencies_hz", "damping", "input_matrix", "output_matrix")
OPTIONAL = ("output", "input_names", "output_names", "feedthrough", "name")


def load_modal(path: str | Path) -> ModalStructure:
    """Read a :class:`ModalStructure` from ``.npz``, ``.mat``, ``.json`` or ``.csv``.

    Raises :class:`~ftavc.exceptions.ModelError` naming the file and the missing key,
    the wrong shape or the bad CSV row.
    """
    p = Path(path)
    if not p.is_file():
        raise ModelError(f"modal file {str(p)!r} does not exist")
    suffix = p.suffix.lower()
    if suffix == ".csv":
        return _load_csv(p)
    readers = {".npz": _read_npz, ".mat": _read_mat, ".json": _read_json}
    if suffix not in readers:
        raise ModelError(f"modal file {str(p)!r}: unknown format {suffix!r}; use .npz, .mat, "
                         ".json or .csv")
    try:
        data = readers[suffix](p)
    except ModelError:
        raise
    except Exception as exc:  # a corrupt file: name it
        raise ModelError(f"modal file {str(p)!r} cannot be read as {suffix}: {exc}") from None
    return _from_mapping(data, str(p))


def _from_mapping(data: Mapping[str, Any], where: str) -> ModalStructure:
    for k in REQUIRED:
        if k not in data:
            raise ModelError(f"{where}: missing key {k!r} (required: {', '.join(REQUIRED)})")
    unknown = [k for k in data if k not in REQUIRED + OPTIONAL]
    if unknown:
        raise ModelError(f"{where}: unknown key(s) {unknown}; allowed: "
                         f"{', '.join(REQUIRED + OPTIONAL)}")
    kw = {k: data[k] for k in REQUIRED + OPTIONAL if k in data and data[k] is not None}
    for k in ("output", "name"):
        if k in kw:
            kw[k] = _text(kw[k])
    return ModalStructure(**kw, source=where)


def _text(v: Any) -> str:
    a = np.asarray(v)
    return str(a.ravel()[0]).strip() if a.size else ""


def _read_npz(p: Path) -> dict:
    with np.load(p, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _read_mat(p: Path) -> dict:
    import scipy.io

    raw = scipy.io.loadmat(p, squeeze_me=True, chars_as_strings=True)
    out = {k: v for k, v in raw.items() if not k.startswith("__")}
    for k in ("input_names", "output_names"):
        if k in out:
            out[k] = [str(s).strip() for s in np.atleast_1d(out[k])]
    if "feedthrough" in out and np.size(out["feedthrough"]) == 0:
        out["feedthrough"] = None
    return out


def _read_json(p: Path) -> dict:
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ModelError(f"modal file {str(p)!r} is not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise ModelError(f"modal file {str(p)!r}: the JSON top level must be an object")
    return data


def _load_csv(p: Path) -> ModalStructure:
    """One row per mode: ``frequency_hz, damping, in:<label>..., out:<label>...``.

    An optional first line ``# output = velocity|displacement`` gives the output kind.
    """
    output = "velocity"
    lines = p.read_text(encoding="utf-8").splitlines()
    body = []
    for ln in lines:
        m = re.match(r"^\s*#\s*output\s*=\s*(\w+)", ln)
        if m:
            output = m.group(1)
        elif ln.strip() and not ln.lstrip().startswith("#"):
            body.append(ln)
    rows = list(csv.reader(body))
    if not rows:
        raise ModelError(f"{p}: empty CSV")
    head = [h.strip() for h in rows[0]]
    for k in ("frequency_hz", "damping"):
        if k not in head:
            raise ModelError(f"{p}: missing column {k!r} (columns: frequency_hz, damping, "
                             "in:<label>..., out:<label>...)")
    ins = [i for i, h in enumerate(head) if h.startswith("in:")]
    outs = [i for i, h in enumerate(head) if h.startswith("out:")]
    bad = [h for h in head if h not in ("frequency_hz", "damping") and not
           (h.startswith("in:") or h.startswith("out:"))]
    if bad:
        raise ModelError(f"{p}: unknown column(s) {bad}")
    vals = np.empty((len(rows) - 1, len(head)))
    for r, row in enumerate(rows[1:], start=2):
        if len(row) != len(head):
            raise ModelError(f"{p} row {r}: {len(row)} fields, the header has {len(head)}")
        for c, cell in enumerate(row):
            try:
                vals[r - 2, c] = float(cell)
            except ValueError:
                raise ModelError(f"{p} row {r}: column {head[c]!r} = {cell!r} is not a "
                                 "number") from None
    return ModalStructure(
        frequencies_hz=vals[:, head.index("frequency_hz")], damping=vals[:, head.index("damping")],
        input_matrix=vals[:, ins], output_matrix=vals[:, outs].T, output=output,
        input_names=[head[i][3:] for i in ins], output_names=[head[i][4:] for i in outs],
        source=str(p))


def save_modal(ms: ModalStructure, path: str | Path) -> Path:
    """Write ``ms`` in the format of ``path``'s suffix (``.npz``, ``.mat``, ``.json``,
    ``.csv``); the CSV form has no feed-through."""
    p = Path(path)
    d = ms.as_dict()
    suffix = p.suffix.lower()
    if suffix == ".npz":
        np.savez(p, **{k: np.asarray(v) for k, v in d.items()})
    elif suffix == ".mat":
        import scipy.io

        scipy.io.savemat(p, {k: (np.array(v, dtype=object) if k.endswith("names") else v)
                             for k, v in d.items()})
    elif suffix == ".json":
        p.write_text(json.dumps({k: np.asarray(v).tolist() if not isinstance(v, str) else v
                                 for k, v in d.items()}, indent=1), encoding="utf-8")
    elif suffix == ".csv":
        if np.any(ms.feedthrough):
            raise ModelError("the CSV modal format has no feed-through; use .npz/.mat/.json")
        head = ["frequency_hz", "damping"] + [f"in:{s}" for s in ms.input_names] + \
            [f"out:{s}" for s in ms.output_names]
        with p.open("w", newline="", encoding="utf-8") as fh:
            fh.write(f"# output = {ms.output}\n")
            w = csv.writer(fh)
            w.writerow(head)
            for k in range(ms.n_modes):
                w.writerow([repr(float(x)) for x in (ms.frequencies_hz[k], ms.damping[k],
                                                      *ms.input_matrix[k],
                                                      *ms.output_matrix[:, k])])
    else:
        raise ModelError(f"unknown modal format {suffix!r}; use .npz, .mat, .json or .csv")
    return p


# ---------------------------------------------------------------------- FE converter
@dataclass(frozen=True)
class FETransducer:
    """A PZT patch of an FE model, for :func:`from_fe_export`.

    Parameters
    ----------
    name : str
        The ``patch`` value of its rows in the edge table.
    role : {"pair", "actuator", "sensor", "disturbance"}
    substrate_thickness : float
        Thickness ``h`` of the structure under the patch (m); ``z_c = (h + t_p)/2``.
    material : PiezoMaterial
    poisson : float or None
        Ceramic Poisson ratio for a plate (isotropic plane stress, ``e = |d31| E_p /
        (1 - nu_p)``); ``None`` for a beam (uniaxial, ``e = |d31| E_p``).
    """

    name: str
    role: str = "pair"
    substrate_thickness: float = 0.002
    material: PiezoMaterial = field(default_factory=PiezoMaterial)
    poisson: float | None = 0.35

    def __post_init__(self) -> None:
        if self.role not in ("pair", "actuator", "sensor", "disturbance"):
            raise ModelError(f"transducer {self.name!r}: unknown role {self.role!r}")
        check_positive(self.substrate_thickness, f"transducer {self.name!r} substrate_thickness")

    @property
    def gain(self) -> float:
        """``|e| z_c``: modal moment per volt per unit boundary slope integral."""
        e = abs(self.material.d31) * self.material.modulus
        if self.poisson is not None:
            e = e / (1.0 - self.poisson)
        return e * (self.substrate_thickness + self.material.thickness) / 2


def _edge_table(sources: str | Path | Sequence[str | Path]) -> Iterator[dict[str, str]]:
    """Rows of the edge table(s), streamed (memory independent of the file size); a list
    of files is one file per mode (mode = position)."""
    files = [sources] if isinstance(sources, str | Path) else list(sources)
    for k, f in enumerate(files, start=1):
        p = Path(f)
        if not p.is_file():
            raise ModelError(f"FE export file {str(p)!r} does not exist")
        with p.open(newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(line for line in fh if not line.lstrip().startswith("#"))
            for r, row in enumerate(reader, start=2):
                row = {(a or "").strip(): (b or "").strip() for a, b in row.items()}
                if len(files) > 1 or "mode" not in row:
                    row.setdefault("mode", str(k))
                row["_where"] = f"{p} row {r}"
                yield row


def _num(row: dict[str, str], key: str) -> float:
    if key not in row or row[key] == "":
        raise ModelError(f"{row['_where']}: missing column {key!r}")
    try:
        v = float(row[key])
    except ValueError:
        raise ModelError(f"{row['_where']}: column {key!r} = {row[key]!r} is not a number")\
            from None
    if not np.isfinite(v):
        raise ModelError(f"{row['_where']}: column {key!r} is not finite")
    return v


def _normal_slope(row: dict[str, str]) -> float:
    """``d phi / dn`` from ``dwdn``, or ``dwdx, dwdy, nx, ny``, or ``w_in, w_out, delta``."""
    if row.get("dwdn", "") != "":
        return _num(row, "dwdn")
    if row.get("dwdx", "") != "" or row.get("dwdy", "") != "":
        return _num(row, "nx") * _num(row, "dwdx") + _num(row, "ny") * _num(row, "dwdy")
    if row.get("w_out", "") != "":
        delta = _num(row, "delta")
        if delta <= 0:
            raise ModelError(f"{row['_where']}: delta must be > 0")
        return (_num(row, "w_out") - _num(row, "w_in")) / delta
    raise ModelError(f"{row['_where']}: no slope data: give dwdn, or dwdx/dwdy with nx/ny, or "
                     "w_in/w_out/delta")


def from_fe_export(
    edges: str | Path | Sequence[str | Path], frequencies_hz: Sequence[float],
    damping: float | Sequence[float], transducers: Sequence[FETransducer], *,
    modal_mass: Sequence[float] | None = None, sensing: str = "strain_rate",
    transimpedance: float = 1e6, charge_gain: float = 1e7, name: str = "fe_structure",
) -> ModalStructure:
    """:class:`ModalStructure` from FE mode-shape slopes at the patch edges.

    Parameters
    ----------
    edges : path or list of paths
        CSV edge table (schema in ``docs/modal-structure.md``): rows ``mode, patch, ds``
        and the slope as ``dwdn``, or ``dwdx, dwdy, nx, ny``, or ``w_in, w_out, delta``;
        ``ds`` is the boundary length the point stands for (quadrature weight, m), the
        normal points out of the patch. A list of files is one file per mode (then the
        ``mode`` column is optional).
    frequencies_hz, damping : per mode (damping may be one number)
    transducers : the patches; their order numbers the inputs and outputs as in
        :class:`~ftavc.models.beam.PiezoBeam`.
    modal_mass : per mode, optional
        If the exported shapes are not mass-normalised, their modal masses
        ``phi^T M phi`` (the shapes are divided by ``sqrt``).
    sensing, transimpedance, charge_gain : as for the beam.
    """
    f = np.atleast_1d(np.asarray(frequencies_hz, float))
    n = f.size
    names = [t.name for t in transducers]
    if len(set(names)) != len(names):
        raise ModelError(f"transducer names must be unique, got {names}")
    if sensing not in piezo.SENSING:
        raise ModelError(f"sensing must be one of {piezo.SENSING}, got {sensing!r}")
    integral = np.zeros((n, len(transducers)))
    seen = np.zeros((n, len(transducers)), bool)
    for row in _edge_table(edges):
        k = int(_num(row, "mode"))
        if not 1 <= k <= n:
            raise ModelError(f"{row['_where']}: mode {k} outside 1..{n} (frequencies_hz "
                             f"has {n} entries)")
        pname = row.get("patch", "")
        if pname not in names:
            raise ModelError(f"{row['_where']}: patch {pname!r} is not a transducer "
                             f"({', '.join(names)})")
        j = names.index(pname)
        integral[k - 1, j] += _num(row, "ds") * _normal_slope(row)
        seen[k - 1, j] = True
    if not seen.all():
        k, j = (int(i) for i in np.argwhere(~seen)[0])
        raise ModelError(f"FE export has no edge points of patch {names[j]!r} for mode {k + 1}")
    if modal_mass is not None:
        mm = np.atleast_1d(np.asarray(modal_mass, float))
        if mm.size != n or np.any(mm <= 0):
            raise ModelError(f"modal_mass must be {n} positive numbers")
        integral = integral / np.sqrt(mm)[:, None]
    theta = integral * np.array([t.gain for t in transducers])[None, :]
    dist = [j for j, t in enumerate(transducers) if t.role == "disturbance"]
    drive = [j for j, t in enumerate(transducers) if t.role in ("pair", "actuator")]
    sens = [j for j, t in enumerate(transducers) if t.role in ("pair", "sensor")]
    B = theta[:, dist + drive]
    S = theta[:, sens].T
    gain = transimpedance if sensing == "strain_rate" else charge_gain
    return ModalStructure(
        frequencies_hz=f, damping=damping, input_matrix=B, output_matrix=gain * S,
        output="velocity" if sensing == "strain_rate" else "displacement",
        input_names=piezo.input_names(len(dist), len(drive)), name=name)
