"""Clock, fixed-rate scheduling and timing statistics of the hardware-in-the-loop ends.

Both ends read ``CLOCK_MONOTONIC`` (:func:`time.monotonic_ns`): one clock for every
process on the machine, so a timestamp written by one end is comparable with the
other's (one-way latencies are meaningful on loopback).

:func:`wait_until` is the busy-wait/sleep hybrid of a soft real-time loop: it sleeps
(in ``select`` on the socket, so an arriving packet wakes it) until ``spin_ns`` before
the deadline and busy-polls from there, because a sleep overshoots by the kernel's
timer slack (~50-100 us on a stock kernel) while the period here is 200 us. The busy
phase yields the core on every poll (``sched_yield``), so on a loaded machine it does
not starve the other end.
"""

from __future__ import annotations

import os
import select
import socket
import time
from collections.abc import Callable

import numpy as np

__all__ = ["DEFAULT_SPIN_NS", "now_ns", "stats_us", "wait_until"]

now_ns = time.monotonic_ns
DEFAULT_SPIN_NS = 60_000


def wait_until(deadline_ns: int, sock: socket.socket | None = None,
               on_ready: Callable[[], bool] | None = None,
               spin_ns: int = DEFAULT_SPIN_NS) -> bool:
    """Wait until ``deadline_ns``; with ``sock`` and ``on_ready``, call ``on_ready()``
    whenever the socket may have data and return ``True`` as soon as it does.

    Returns ``False`` when the deadline passed (without ``on_ready`` returning True).
    """
    while True:
        if on_ready is not None and on_ready():
            return True
        rem = deadline_ns - now_ns()
        if rem <= 0:
            return False
        if rem > spin_ns:
            wait = (rem - spin_ns) / 1e9
            if sock is not None:
                select.select([sock], [], [], wait)
            else:
                time.sleep(wait)
        else:
            os.sched_yield()  # busy-wait, but let a process waiting for this core run


def stats_us(values_ns: np.ndarray) -> dict:
    """``{"n", "median", "p99", "max", "mean"}`` of nanosecond values, in microseconds
    (``None`` entries for an empty record)."""
    v = np.asarray(values_ns, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"n": 0, "median": None, "p99": None, "max": None, "mean": None}
    return {"n": int(v.size), "median": float(np.median(v) / 1e3),
            "p99": float(np.percentile(v, 99) / 1e3), "max": float(v.max() / 1e3),
            "mean": float(v.mean() / 1e3)}
