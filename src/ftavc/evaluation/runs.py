"""Runs for detection statistics: ``(t, residuals (N, k), fault_active (N, k))``.

A *simulate* callable ``simulate(seed) -> (t, residuals, fault_active)`` plugs in the
simulator or the studies; :func:`monte_carlo` runs it over seeds.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import ModelError

__all__ = ["HOUR", "Run", "as_run", "monte_carlo", "runs_of"]

HOUR = 3600.0


@dataclass
class Run:
    """One simulated or recorded run: ``t (N,)``, ``residuals (N, k)``, ``fault_active (N, k)``."""

    t: np.ndarray
    residuals: np.ndarray
    fault_active: np.ndarray
    seed: int | None = None

    @property
    def dt(self) -> float:
        """Sample time (s)."""
        return float(self.t[1] - self.t[0])


def as_run(obj: Any, k: int | None = None, seed: int | None = None) -> Run:
    """A checked :class:`Run` from a run, a ``(t, r, fault_active)`` tuple or an object."""
    if isinstance(obj, Run):
        run = obj
    elif isinstance(obj, tuple | list) and len(obj) == 3:
        t, r, fa = obj
        run = Run(np.asarray(t, float), np.asarray(r, float), np.asarray(fa), seed)
    elif all(hasattr(obj, a) for a in ("t", "residuals", "fault_active")):
        run = Run(np.asarray(obj.t, float), np.asarray(obj.residuals, float),
                  np.asarray(obj.fault_active), seed)
    else:
        raise ModelError("a run must be (t, residuals, fault_active) or have those attributes")
    t = np.asarray(run.t, float).ravel()
    r = np.asarray(run.residuals, float)
    r = r.reshape(-1, 1) if r.ndim == 1 else r
    fa = np.asarray(run.fault_active)
    fa = fa.reshape(-1, 1) if fa.ndim == 1 else fa
    if t.size < 2:
        raise ModelError("a run needs at least two samples")
    if r.shape[0] != t.size or fa.shape != r.shape:
        raise ModelError(
            f"run shapes disagree: t {t.shape}, residuals {r.shape}, fault_active {fa.shape}"
        )
    if k is not None and r.shape[1] != k:
        raise ModelError(f"run has {r.shape[1]} residuals, expected {k}")
    if not np.all(np.isfinite(r)):
        raise ModelError("residuals contain NaN or inf")
    h = np.diff(t)
    if np.any(h <= 0) or not np.allclose(h, h[0], rtol=1e-6):
        raise ModelError("t must be increasing and uniformly spaced")
    return Run(t, r, fa.astype(bool), run.seed if run.seed is not None else seed)


def monte_carlo(
    simulate: Callable[[int], Any], seeds: Iterable[int] | int
) -> list[Run]:
    """Run ``simulate(seed) -> (t, residuals, fault_active)`` for each seed.

    ``seeds`` may be an int ``n`` (seeds ``0..n-1``).
    """
    seq = range(seeds) if isinstance(seeds, int | np.integer) else seeds
    return [as_run(simulate(int(s)), seed=int(s)) for s in seq]


def runs_of(runs: Any, seeds: Iterable[int] | int | None) -> list[Run]:
    """Checked runs from a list, or from a ``simulate(seed)`` callable and ``seeds``."""
    if callable(runs):
        if seeds is None:
            raise ModelError("seeds is required when runs is a simulate(seed) callable")
        return monte_carlo(runs, seeds)
    out = [as_run(r) for r in runs]
    if not out:
        raise ModelError("no runs given")
    k = out[0].residuals.shape[1]
    for r in out:
        if r.residuals.shape[1] != k:
            raise ModelError("all runs must have the same number of residuals")
    return out
