"""Identification datasets: schema, NPZ / CSV / MATLAB .mat writers and readers.

Schema (the same in every format)
---------------------------------
A dataset holds one or more **experiments** (records) sampled at one rate. Every
experiment records *all* inputs and *all* outputs; usually one input is excited and
the others are held at zero ("which input was excited" is stored per experiment).

=================  =========================  ==============================================
field              type / shape               meaning
=================  =========================  ==============================================
``rate_hz``        float                      sample rate (Hz); ``dt = 1 / rate_hz``
``input_labels``   list of str (nu)           e.g. ``d, u1..u6`` (the project's labels)
``output_labels``  list of str (ny)           e.g. ``y1..y6``
``u``              float (N_total, nu)        input samples (V), experiments concatenated
``y``              float (N_total, ny)        output samples (V), experiments concatenated
``experiment``     int (N_total,)             experiment index 0..n_exp-1 of every sample
``excited``        list of str (n_exp)        label of the excited input ("" or "all")
``units``          dict label -> str          defaults to ``"V"`` for every signal
``band_hz``        (f_lo, f_hi)               excitation band (for the reduction weight)
``meta``           dict (JSON-serialisable)   free: seed, noise level, plant description...
=================  =========================  ==============================================

* **NPZ**: arrays ``u``, ``y``, ``experiment``, ``rate_hz``, ``band_hz`` and a JSON string
  ``header`` with ``input_labels``, ``output_labels``, ``excited``, ``units``, ``meta``.
* **CSV**: comment lines ``# key: <JSON>`` (``rate_hz``, ``samples`` - the row count,
  so that a truncated file is an error -, ``band_hz``, ``excited``, ``units``,
  ``meta``), then a header row ``experiment,<inputs...>,<outputs...>`` and one row per
  sample. Sample times are implied by the rate (``t = k / rate_hz`` within each
  experiment).
* **MATLAB .mat** (``scipy.io.savemat``): variables ``u``, ``y``, ``experiment``,
  ``rate_hz``, ``band_hz``, cell arrays ``input_labels``, ``output_labels``, ``excited``
  and a JSON string ``header`` (units, meta).

This module holds the schema and the writers. The readers
(:mod:`ftavc.sysid.readers`) also take plain laboratory files (just ``u``, ``y`` and a
rate ``rate_hz`` / ``fs`` / ``dt``; HDF5 with ``h5py``), check the schema and raise
:class:`ftavc.exceptions.DatasetError` (a ``ModelError``) naming the problem: missing
channels or fields, NaN/Inf samples, mismatched lengths, records too
short for the requested orders. Persistence of excitation is checked by the ARX fit
itself (rank and condition of the stacked regressor, :func:`ftavc.sysid.fit_arx`).
"""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy.io

from ..exceptions import ModelError

__all__ = ["Dataset", "Experiment", "load_dataset", "save_dataset"]

FORMATS = (".npz", ".csv", ".mat")


@dataclass(frozen=True)
class Experiment:
    """One record: inputs ``u`` (N, nu), outputs ``y`` (N, ny), and the excited input."""

    u: np.ndarray
    y: np.ndarray
    excited: str = ""

    @property
    def n_samples(self) -> int:
        return int(self.u.shape[0])


@dataclass(frozen=True)
class Dataset:
    """A set of experiments at one sample rate (see the module docstring for the schema)."""

    experiments: tuple[Experiment, ...]
    rate_hz: float
    input_labels: tuple[str, ...]
    output_labels: tuple[str, ...]
    band_hz: tuple[float, float] | None = None
    units: dict[str, str] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "experiments", tuple(self.experiments))
        object.__setattr__(self, "input_labels", tuple(str(s) for s in self.input_labels))
        object.__setattr__(self, "output_labels", tuple(str(s) for s in self.output_labels))
        validate(self)

    # -------------------------------------------------------------- accessors
    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def n_inputs(self) -> int:
        return len(self.input_labels)

    @property
    def n_outputs(self) -> int:
        return len(self.output_labels)

    @property
    def n_samples(self) -> int:
        return sum(e.n_samples for e in self.experiments)

    def split(self, fraction: float = 0.7) -> tuple[Dataset, Dataset]:
        """Estimation / validation split: first ``fraction`` of every experiment, and the rest."""
        if not 0 < fraction < 1:
            raise ModelError(f"fraction must be between 0 and 1, got {fraction}")
        est, val = [], []
        for e in self.experiments:
            k = int(round(fraction * e.n_samples))
            est.append(Experiment(e.u[:k], e.y[:k], e.excited))
            val.append(Experiment(e.u[k:], e.y[k:], e.excited))
        kw = dict(rate_hz=self.rate_hz, input_labels=self.input_labels,
                  output_labels=self.output_labels, band_hz=self.band_hz, units=self.units,
                  meta=self.meta)
        return Dataset(tuple(est), **kw), Dataset(tuple(val), **kw)

    def select(self, inputs: Sequence[str] | None = None,
               outputs: Sequence[str] | None = None) -> Dataset:
        """Sub-dataset with the named channels (experiments exciting a dropped input go)."""
        ii = self._indices(self.input_labels, inputs, "input")
        oo = self._indices(self.output_labels, outputs, "output")
        keep_in = [self.input_labels[i] for i in ii]
        exps = tuple(
            Experiment(e.u[:, ii], e.y[:, oo], e.excited) for e in self.experiments
            if e.excited in keep_in or e.excited in ("", "all")
        )
        if not exps:
            raise ModelError("select: no experiment excites any of the kept inputs")
        return Dataset(exps, self.rate_hz, tuple(keep_in),
                       tuple(self.output_labels[i] for i in oo), self.band_hz, self.units,
                       self.meta)

    @staticmethod
    def _indices(labels: Sequence[str], names: Sequence[str] | None, what: str) -> list[int]:
        if names is None:
            return list(range(len(labels)))
        missing = [n for n in names if n not in labels]
        if missing:
            raise ModelError(f"dataset has no {what} channel {missing} (has {list(labels)})")
        return [list(labels).index(n) for n in names]

    def summary(self) -> str:
        lines = [f"dataset: {len(self.experiments)} experiments, {self.n_samples} samples at "
                 f"{self.rate_hz:g} Hz; inputs {','.join(self.input_labels)}; outputs "
                 f"{','.join(self.output_labels)}"]
        for i, e in enumerate(self.experiments):
            dur = e.n_samples / self.rate_hz
            lines.append(f"  experiment {i}: {e.n_samples} samples ({dur:g} s), "
                         f"excited {e.excited or '-'}")
        return "\n".join(lines)

    def save(self, path: str | Path) -> Path:
        return save_dataset(self, path)


def validate(ds: Dataset, required_inputs: Sequence[str] | None = None,
             required_outputs: Sequence[str] | None = None, min_samples: int = 1) -> None:
    """Raise :class:`ModelError` unless ``ds`` follows the schema (see module docstring)."""
    if not np.isfinite(ds.rate_hz) or ds.rate_hz <= 0:
        raise ModelError(f"rate_hz must be a positive number, got {ds.rate_hz!r}")
    if not ds.experiments:
        raise ModelError("dataset has no experiments")
    for what, labels in (("input", ds.input_labels), ("output", ds.output_labels)):
        if not labels:
            raise ModelError(f"dataset has no {what} channels")
        if len(set(labels)) != len(labels):
            raise ModelError(f"dataset {what} labels are not unique: {list(labels)}")
    for what, req, labels in (("input", required_inputs, ds.input_labels),
                              ("output", required_outputs, ds.output_labels)):
        if req:
            missing = [r for r in req if r not in labels]
            if missing:
                raise ModelError(f"dataset is missing {what} channel(s) {missing}; it has "
                                 f"{list(labels)}")
    nu, ny = len(ds.input_labels), len(ds.output_labels)
    for i, e in enumerate(ds.experiments):
        u, y = np.asarray(e.u), np.asarray(e.y)
        if u.ndim != 2 or u.shape[1] != nu:
            raise ModelError(f"experiment {i}: u must have shape (N, {nu}), got {u.shape}")
        if y.ndim != 2 or y.shape[1] != ny:
            raise ModelError(f"experiment {i}: y must have shape (N, {ny}), got {y.shape}")
        if u.shape[0] != y.shape[0]:
            raise ModelError(f"experiment {i}: u has {u.shape[0]} samples but y has {y.shape[0]}")
        for name, arr, labels in (("u", u, ds.input_labels), ("y", y, ds.output_labels)):
            bad = ~np.isfinite(arr)
            if bad.any():
                k, c = np.argwhere(bad)[0]
                raise ModelError(f"experiment {i}: {name} channel {labels[c]!r} has a NaN/Inf "
                                 f"sample at index {k} ({int(bad.sum())} non-finite samples)")
        if u.shape[0] < min_samples:
            raise ModelError(f"experiment {i} has {u.shape[0]} samples; at least {min_samples} "
                             "are needed for the requested orders")
        if e.excited not in ("", "all") and e.excited not in ds.input_labels:
            raise ModelError(f"experiment {i}: excited input {e.excited!r} is not one of "
                             f"{list(ds.input_labels)}")
    if ds.band_hz is not None:
        lo, hi = ds.band_hz
        if not (0 <= lo < hi <= ds.rate_hz / 2 + 1e-9):
            raise ModelError(f"band_hz must satisfy 0 <= lo < hi <= Nyquist ({ds.rate_hz / 2:g} "
                             f"Hz), got {ds.band_hz}")


# ---------------------------------------------------------------------- writers
def _flat(ds: Dataset) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    u = np.vstack([e.u for e in ds.experiments])
    y = np.vstack([e.y for e in ds.experiments])
    idx = np.concatenate([np.full(e.n_samples, i, dtype=np.int64)
                          for i, e in enumerate(ds.experiments)])
    return u, y, idx


def _header(ds: Dataset) -> dict[str, Any]:
    units = {lab: ds.units.get(lab, "V") for lab in ds.input_labels + ds.output_labels}
    return {
        "schema": "ftavc-sysid-dataset/1",
        "rate_hz": float(ds.rate_hz),
        "band_hz": None if ds.band_hz is None else [float(v) for v in ds.band_hz],
        "input_labels": list(ds.input_labels),
        "output_labels": list(ds.output_labels),
        "excited": [e.excited for e in ds.experiments],
        "units": units,
        "meta": ds.meta,
    }


def save_dataset(ds: Dataset, path: str | Path) -> Path:
    """Write ``ds`` as NPZ, CSV or .mat, chosen by the suffix of ``path``."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise ModelError(f"dataset file must end in one of {FORMATS}, got {path.name!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    u, y, idx = _flat(ds)
    head = _header(ds)
    band = np.array(head["band_hz"] if head["band_hz"] is not None else [np.nan, np.nan])
    if suffix == ".npz":
        np.savez_compressed(path, u=u, y=y, experiment=idx, rate_hz=np.float64(ds.rate_hz),
                            band_hz=band, header=json.dumps(head))
    elif suffix == ".mat":
        scipy.io.savemat(path, {
            "u": u, "y": y, "experiment": idx.reshape(-1, 1).astype(float),
            "rate_hz": float(ds.rate_hz), "band_hz": band,
            "input_labels": np.array(list(ds.input_labels), dtype=object),
            "output_labels": np.array(list(ds.output_labels), dtype=object),
            "excited": np.array([e.excited for e in ds.experiments], dtype=object),
            "header": json.dumps(head),
        }, do_compression=True)
    else:
        with open(path, "w", newline="") as fh:
            for key in ("schema", "rate_hz", "band_hz", "excited", "units", "meta"):
                fh.write(f"# {key}: {json.dumps(head[key])}\n")
            fh.write(f"# samples: {u.shape[0]}\n")
            w = csv.writer(fh)
            w.writerow(["experiment", *ds.input_labels, *ds.output_labels])
            data = np.column_stack([idx, u, y])
            fmt = ["%d"] + ["%.17g"] * (u.shape[1] + y.shape[1])
            np.savetxt(fh, data, delimiter=",", fmt=fmt)
    return path


# ---------------------------------------------------------------------- readers
def load_dataset(path: str | Path, inputs: Sequence[str] | None = None,
                 outputs: Sequence[str] | None = None) -> Dataset:
    """Read a dataset file: see :func:`ftavc.sysid.readers.load_dataset`."""
    from .readers import load_dataset as _load

    return _load(path, inputs, outputs)
