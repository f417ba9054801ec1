"""Run BLAS single-threaded inside the engine.

The block engine issues many small GEMMs (tens to hundreds of rows). On a shared,
loaded machine a multi-threaded OpenBLAS spends far more time synchronising its
threads than computing (measured here: 20-50 ms instead of 0.5 ms per product), so
the engine switches OpenBLAS to one thread for the duration of a run and restores the
previous setting afterwards. Single-threaded BLAS also makes results independent of
the thread count. If no OpenBLAS is found this is a no-op.
"""

from __future__ import annotations

import ctypes
import glob
import os
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

_SET = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
        "openblas_set_num_threads64_", "openblas_set_num_threads")
_GET = ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads",
        "openblas_get_num_threads64_", "openblas_get_num_threads")
_LIBS: list | None = None


def _find() -> list:
    paths: set[str] = set()
    try:
        with open("/proc/self/maps") as fh:
            for line in fh:
                part = line.split()
                if part and "openblas" in part[-1].lower() and ".so" in part[-1]:
                    paths.add(part[-1])
    except OSError:
        pass
    base = os.path.dirname(os.path.dirname(np.__file__))
    paths.update(glob.glob(os.path.join(base, "numpy.libs", "*openblas*")))
    out = []
    for p in sorted(paths):
        try:
            lib = ctypes.CDLL(p)
        except OSError:
            continue
        s = next((getattr(lib, n) for n in _SET if hasattr(lib, n)), None)
        g = next((getattr(lib, n) for n in _GET if hasattr(lib, n)), None)
        if s is not None and g is not None:
            g.restype = ctypes.c_int
            out.append((s, g))
    return out


@contextmanager
def single_thread_blas() -> Iterator[None]:
    """Context manager: OpenBLAS on one thread, previous thread count restored."""
    global _LIBS
    if _LIBS is None:
        _LIBS = _find()
    old = []
    for s, g in _LIBS:
        try:
            old.append(int(g()))
            s(1)
        except Exception:  # pragma: no cover - exotic BLAS builds
            old.append(None)
    try:
        yield
    finally:
        for (s, _), n in zip(_LIBS, old):
            if n is not None:
                s(n)
