"""Keep freed memory in the process heap (glibc ``mallopt``), so that repeated runs reuse
pages instead of page-faulting fresh ones.

A run returns its records as new NumPy arrays (megabytes for a 10-s, 5 kHz run). glibc
serves such large blocks with ``mmap`` and gives them back to the OS on ``free``, so the
next run's arrays are fresh pages: measured on the 80-state plate loop, ~3,300 minor page
faults per run and 0.55 us/step against 0.39 us/step without them (`benchmarks/sim_speed.py
--keep-memory`). Raising ``M_MMAP_THRESHOLD`` to its maximum (32 MiB on 64-bit glibc) and
``M_TRIM_THRESHOLD`` keeps those blocks in the heap once freed.

This is a process-wide allocator setting, so the library never applies it on import:
call :func:`keep_freed_memory` in a process you own (the campaign's workers do).
"""

from __future__ import annotations

import ctypes

__all__ = ["keep_freed_memory"]

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
_MMAP_MAX = 32 * 1024 * 1024  # glibc's DEFAULT_MMAP_THRESHOLD_MAX on 64-bit


def keep_freed_memory(trim_threshold: int = 1 << 30) -> bool:
    """Ask glibc to serve blocks up to 32 MiB from the heap and to keep up to
    ``trim_threshold`` bytes of freed memory; ``False`` where that is not possible
    (another C library, or ``mallopt`` refused)."""
    try:
        mallopt = ctypes.CDLL("libc.so.6").mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    ok = mallopt(_M_MMAP_THRESHOLD, _MMAP_MAX) == 1
    return bool(mallopt(_M_TRIM_THRESHOLD, int(min(trim_threshold, 2**31 - 1))) == 1 and ok)
