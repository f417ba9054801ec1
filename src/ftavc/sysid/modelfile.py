"""Identified models on disk: ``save_model`` / ``load_model`` (NPZ, .mat) and the scenario snippet.

File contents (both formats): ``A, B, C, D`` (float), ``dt`` (s; 0 for a continuous
model), ``input_labels``, ``output_labels`` and a JSON ``header`` (labels, ``dt``,
``info``, ``schema = "ftavc-model/1"``). :func:`load_model` returns the labelled
``control.StateSpace`` and checks shapes, finiteness and labels, raising
:class:`ftavc.exceptions.DatasetError` (a :class:`ModelError`) naming the problem.
:func:`scenario_snippet` is the TOML a study needs to use the model
(``[plant] source = "model-file"``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import control
import numpy as np
import scipy.io

from ..exceptions import DatasetError
from ..lti import is_discrete
from ..lti.interconnect import label_indices
from .readers import _read_npz

__all__ = ["load_model", "n_actuators", "save_model", "scenario_snippet", "study_model"]

SCHEMA = "ftavc-model/1"


def save_model(sys: control.StateSpace, path: str | Path, info: dict[str, Any] | None = None
               ) -> list[Path]:
    """Write ``sys`` as ``<path>.npz`` and ``<path>.mat`` (A, B, C, D, dt, labels)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    dt = float(sys.dt) if is_discrete(sys) else 0.0
    head = json.dumps({"schema": SCHEMA, "input_labels": list(sys.input_labels),
                       "output_labels": list(sys.output_labels), "dt": dt,
                       "name": str(sys.name), "info": info or {}}, default=str)
    p1 = path.with_suffix(".npz")
    np.savez(p1, A=A, B=B, C=C, D=D, dt=dt, header=head)
    p2 = path.with_suffix(".mat")
    scipy.io.savemat(p2, {"A": A, "B": B, "C": C, "D": D, "dt": dt,
                          "input_labels": np.array(list(sys.input_labels), dtype=object),
                          "output_labels": np.array(list(sys.output_labels), dtype=object),
                          "header": head})
    return [p1, p2]


def _read(path: Path) -> dict[str, Any]:
    src = path.name
    suffix = path.suffix.lower()
    if suffix == ".npz":
        return _read_npz(path, src)
    if suffix == ".mat":
        try:
            return scipy.io.loadmat(path)
        except (scipy.io.matlab.MatReadError, ValueError, TypeError, OSError,
                NotImplementedError, EOFError, IndexError) as exc:
            raise DatasetError(f"{src}: not a readable MATLAB .mat file ({exc})") from None
    raise DatasetError(f"model file must end in .npz or .mat, got {src!r}")


def _labels(raw: dict[str, Any], head: dict[str, Any], key: str, n: int, prefix: str,
            src: str) -> list[str]:
    if head.get(key) is not None:
        labels = [str(s) for s in head[key]]
    elif key in raw:
        arr = np.atleast_1d(np.asarray(raw[key], dtype=object)).ravel()
        labels = [str(np.asarray(a).ravel()[0]) if np.asarray(a).size else "" for a in arr]
    else:
        labels = [f"{prefix}{i + 1}" for i in range(n)]
    labels = [s.strip() for s in labels]
    if len(labels) != n or len(set(labels)) != n or not all(labels):
        raise DatasetError(f"{src}: {key} {labels} do not name the {n} channels uniquely")
    return labels


def load_model(path: str | Path) -> control.StateSpace:
    """Read a model written by :func:`save_model` (or any NPZ / .mat with A, B, C, D, dt).

    Returns the labelled ``control.StateSpace`` (discrete when ``dt > 0``; labels
    default to ``u1..`` / ``y1..`` when the file has none).
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"model file {str(path)!r} does not exist")
    src = path.name
    raw = _read(path)
    missing = [k for k in ("A", "B", "C", "D") if k not in raw]
    if missing:
        raise DatasetError(f"{src}: missing matrix/matrices {missing}")
    head: dict[str, Any] = {}
    if "header" in raw:
        try:
            head = json.loads(str(np.asarray(raw["header"]).ravel()[0]))
        except (json.JSONDecodeError, IndexError) as exc:
            raise DatasetError(f"{src}: the header is not valid JSON ({exc})") from None
    try:
        A, B, C, D = (np.atleast_2d(np.asarray(raw[k], dtype=float)) for k in "ABCD")
        dt = float(np.asarray(raw.get("dt", head.get("dt", 0.0)), dtype=float).ravel()[0])
    except (TypeError, ValueError, IndexError) as exc:
        raise DatasetError(f"{src}: A, B, C, D and dt must be numbers ({exc})") from None
    n = A.shape[0]
    if A.shape != (n, n) or B.shape[0] != n or C.shape[1] != n or D.shape != (C.shape[0],
                                                                            B.shape[1]):
        raise DatasetError(f"{src}: inconsistent shapes A {A.shape}, B {B.shape}, C {C.shape},"
                           f" D {D.shape}")
    for k, M in zip("ABCD", (A, B, C, D)):
        if not np.all(np.isfinite(M)):
            raise DatasetError(f"{src}: {k} has NaN/Inf entries")
    if not np.isfinite(dt) or dt < 0:
        raise DatasetError(f"{src}: dt must be >= 0 (0 = continuous), got {dt}")
    ins = _labels(raw, head, "input_labels", B.shape[1], "u", src)
    outs = _labels(raw, head, "output_labels", C.shape[0], "y", src)
    return control.ss(A, B, C, D, dt if dt > 0 else 0, inputs=ins, outputs=outs,
                      name=str(head.get("name") or path.stem))


def scenario_snippet(model_path: str | Path, sys: control.StateSpace,
                     dataset: str | Path | None = None) -> str:
    """TOML lines that make a study simulate and design on the model in ``model_path``."""
    rate = 1.0 / float(sys.dt) if is_discrete(sys) else None
    lines = [
        "# Use the identified model in a study (ftavc run <scenario.toml>):",
        f"# {sys.nstates} states, inputs {', '.join(sys.input_labels)}; outputs "
        f"{', '.join(sys.output_labels)}" + (f"; {rate:g} Hz" if rate else ""),
        "[plant]",
        'source = "model-file"',
        f"file = {json.dumps(str(model_path))}",
    ]
    if rate:
        lines += ["", "[controller]", f"sample_rate_hz = {rate:g}"]
    if dataset is not None:
        lines += ["", "# or identify inside the study from the recording itself:",
                  "# [plant]", '# source = "identified"', "# [identification]",
                  f"# dataset = {json.dumps(str(dataset))}"]
    return "\n".join(lines) + "\n"


def study_model(path: str | Path) -> control.StateSpace:
    """A model file checked for use as a study plant (``[plant] source = "model-file"``).

    Needs a discrete model (``dt > 0``: the studies' sampled loop runs at its rate), a
    disturbance input ``d``, actuator inputs ``u1..`` and sensor outputs ``y1..``.
    """
    sys = load_model(path)
    src = Path(path).name
    ins, outs = list(sys.input_labels), list(sys.output_labels)
    if not is_discrete(sys):
        raise DatasetError(f"{src}: the model is continuous (dt = 0); a study plant from a "
                           "file must be a discrete identified model")
    if "d" not in ins:
        raise DatasetError(f"{src}: no disturbance input 'd' (inputs {ins}): the studies drive "
                           "the plant through it")
    acts = [s for s in ins if s.startswith("u") and s[1:].isdigit()]
    if not acts or not label_indices(outs, "y"):
        raise DatasetError(f"{src}: need actuator inputs u1.. and sensor outputs y1.. "
                           f"(inputs {ins}, outputs {outs})")
    return sys


def n_actuators(sys: control.StateSpace) -> int:
    """Number of actuator inputs ``u1..`` of a study model."""
    return sum(s.startswith("u") and s[1:].isdigit() for s in sys.input_labels)
