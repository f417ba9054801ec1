"""The one conversion of ftavc results to plain JSON types (foundation layer).

Every ``summary()``, ``summary.json`` and report record goes through :func:`jsonable`,
so a number is written the same way wherever it comes from. The encoding:

* mappings -> ``dict`` with ``str`` keys; lists, tuples, sets and arrays -> ``list``
  (arrays element by element, nested for 2-D);
* ``bool`` / ``numpy.bool_`` -> ``bool``; integers -> ``int``; finite floats -> ``float``;
* **non-finite floats (NaN, +inf, -inf) -> ``None``** (``null``: strict JSON, which
  ``json.dumps(..., allow_nan=False)`` accepts; a field that can be infinite, e.g. a
  dwell-time bound, says in its docstring what ``None`` means);
* complex numbers -> ``{"re": float, "im": float}`` (each part encoded as above);
* ``None`` and ``str`` unchanged; anything else (``Path``, ``FaultMode``, ...) -> ``str``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["jsonable"]


def jsonable(obj: Any) -> Any:
    """``obj`` as plain JSON types, with the encoding of the module docstring.

    Examples
    --------
    >>> import numpy as np
    >>> jsonable({"a": np.array([1.0, np.inf]), 2: 1 + 2j, "n": np.int64(3)})
    {'a': [1.0, None], '2': {'re': 1.0, 'im': 2.0}, 'n': 3}
    """
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | set):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, complex | np.complexfloating):
        return {"re": jsonable(obj.real), "im": jsonable(obj.imag)}
    if obj is None or isinstance(obj, str):
        return obj
    return str(obj)
