"""The one JSON encoding (ftavc._json.jsonable): strict JSON, documented special values."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ftavc._json import jsonable
from ftavc.modes import FaultMode


def test_encoding_of_special_values():
    obj = {1: np.float64(np.inf), "nan": float("nan"), "neg": -math.inf,
           "z": np.complex128(1 - 2j), "arr": np.array([[1, 2], [3, 4]], dtype=np.int32),
           "carr": np.array([0.5j]), "b": np.bool_(True), "mode": FaultMode((0, 1)),
           "path": Path("a/b"), "set": {3}, "none": None}
    out = jsonable(obj)
    assert out == {"1": None, "nan": None, "neg": None, "z": {"re": 1.0, "im": -2.0},
                   "arr": [[1, 2], [3, 4]], "carr": [{"re": 0.0, "im": 0.5}], "b": True,
                   "mode": "u1+u2", "path": str(Path("a/b")), "set": [3], "none": None}
    assert type(out["arr"][0][0]) is int and type(out["b"]) is bool
    # strict JSON: no NaN / Infinity tokens can appear
    text = json.dumps(out, allow_nan=False)
    assert "NaN" not in text and "Infinity" not in text


def test_one_converter_everywhere():
    """Sabotage guard: the modules that write summaries use this very function."""
    from ftavc.analysis import records
    from ftavc.controllers import library
    from ftavc.fdi import bj_records
    from ftavc.studies import outputs

    assert outputs.jsonable is jsonable
    assert records.jsonable is jsonable
    assert library._jsonable is jsonable
    assert bj_records._json_safe is jsonable
