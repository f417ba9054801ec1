"""Detection performance over many runs, and ROC curves, at the residual level.

Generic over any residual source: a run is ``(t, residuals, fault_active)`` with
``residuals`` of shape ``(N, k)`` (one column per monitored fault, as the ``f1..fk``
outputs of every ``monitor`` in :mod:`ftavc.fdi`) and ``fault_active`` a boolean
``(N, k)`` array (:mod:`ftavc.evaluation.runs`).

* :func:`detection_performance` - probability of detection, correct-isolation rate,
  detection-delay distribution (median, 95th percentile), false alarms per hour (with
  confidence bounds), cross-alarms.
* :func:`roc_curve` / :func:`plot_roc` - detection probability against false alarms per
  hour as the thresholds are scaled.
* :func:`threshold_sweep` - both, for one run and many threshold scales at once: the
  held alarm signal, its running maxima from each fault onset and its up-crossing pairs
  are computed once, then every scale is a ``searchsorted`` (no re-run per scale).

Definitions (those of :mod:`ftavc.simulation.detection` on ``|r_j| > c_j``)
---------------------------------------------------------------------------
alarm ``j``
    ``|r_j| > c_j`` held for ``min_duration`` seconds (``0``: a single sample).
false alarm
    the onset of an alarm at a sample where *no* fault is active and at least ``guard``
    seconds after the last fault ended (and after ``settle`` seconds of the run); an
    onset on an inactive fault's residual while another fault is active is a *cross
    alarm*.
detection of a fault event ``j``
    the first sample in ``[onset, end)`` (or ``onset + max_delay``) with alarm ``j`` on;
    the delay is measured from the fault onset.
correct isolation of an event ``j``
    detected, and no alarm of a residual whose fault is inactive between the onset and
    ``isolation_window`` seconds after the detection.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..exceptions import ModelError
from ..simulation.detection import _any_column, fault_free_mask, fault_intervals
from .calibration import ThresholdCalibration
from .runs import HOUR, Run, runs_of
from .stats import poisson_upper, wilson_interval

__all__ = ["DetectionPerformance", "ROCCurve", "SweepCounts", "detection_performance",
           "plot_roc", "roc_curve", "roc_from_counts", "threshold_sweep"]


@dataclass
class DetectionPerformance:
    """Detection statistics over many runs (see the module definitions)."""

    fault_names: list[str]
    thresholds: np.ndarray
    n_runs: int
    n_events: np.ndarray
    n_detected: np.ndarray
    n_isolated: np.ndarray
    delays: list[np.ndarray]
    false_alarms: np.ndarray
    fault_free_hours: float
    cross_alarms: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def probability_of_detection(self) -> np.ndarray:
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.n_detected / self.n_events

    @property
    def pd_overall(self) -> float:
        n = int(self.n_events.sum())
        return float(self.n_detected.sum() / n) if n else float("nan")

    @property
    def pd_ci(self) -> list[tuple[float, float]]:
        return [wilson_interval(int(d), int(n)) for d, n in zip(self.n_detected, self.n_events)]

    @property
    def isolation_rate(self) -> np.ndarray:
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.n_isolated / self.n_events

    @property
    def isolation_overall(self) -> float:
        n = int(self.n_events.sum())
        return float(self.n_isolated.sum() / n) if n else float("nan")

    @property
    def median_delay(self) -> np.ndarray:
        return np.array([np.median(d) if d.size else np.nan for d in self.delays])

    @property
    def p95_delay(self) -> np.ndarray:
        return np.array([np.percentile(d, 95) if d.size else np.nan for d in self.delays])

    @property
    def false_alarms_per_hour(self) -> float:
        if self.fault_free_hours <= 0:
            return float("nan")
        return float(self.false_alarms.sum() / self.fault_free_hours)

    @property
    def false_alarm_upper_95_per_hour(self) -> float:
        if self.fault_free_hours <= 0:
            return float("nan")
        return poisson_upper(int(self.false_alarms.sum())) / self.fault_free_hours

    def summary(self) -> dict[str, Any]:
        return {
            "runs": self.n_runs,
            "faults": self.fault_names,
            "thresholds": self.thresholds.tolist(),
            "events": self.n_events.tolist(),
            "pd": self.probability_of_detection.tolist(),
            "pd_ci95": self.pd_ci,
            "isolation": self.isolation_rate.tolist(),
            "median_delay_s": self.median_delay.tolist(),
            "p95_delay_s": self.p95_delay.tolist(),
            "false_alarms": int(self.false_alarms.sum()),
            "fault_free_hours": self.fault_free_hours,
            "false_alarms_per_hour": self.false_alarms_per_hour,
            "false_alarms_per_hour_upper95": self.false_alarm_upper_95_per_hour,
            "cross_alarms": self.cross_alarms.tolist(),
        }


@dataclass
class SweepCounts:
    """Residual-level counts of one or more runs for ``S`` threshold scales.

    ``n_events (k,)``; ``n_detected, n_isolated, false_alarms, cross_alarms (k, S)``;
    ``delays[j]`` ``(n_events_j, S)`` (NaN: missed); ``free_samples`` fault-free samples.
    """

    n_events: np.ndarray
    n_detected: np.ndarray
    n_isolated: np.ndarray
    false_alarms: np.ndarray
    cross_alarms: np.ndarray
    delays: list[np.ndarray]
    free_samples: int
    dt: float

    def __add__(self, other: SweepCounts) -> SweepCounts:
        return SweepCounts(
            self.n_events + other.n_events, self.n_detected + other.n_detected,
            self.n_isolated + other.n_isolated, self.false_alarms + other.false_alarms,
            self.cross_alarms + other.cross_alarms,
            [np.vstack([a, b]) for a, b in zip(self.delays, other.delays)],
            self.free_samples + other.free_samples, self.dt)


def _held(r: np.ndarray, n_hold: int) -> np.ndarray:
    """``h (k, N)`` with ``h_i > c`` iff ``|r| > c`` held over samples
    ``i - n_hold + 1 .. i``: the trailing running minimum of ``|r|`` (``-inf`` for the
    first ``n_hold - 1`` samples), by the numba kernel
    :func:`~ftavc.evaluation._kernels.held_levels` (bit-identical to
    :func:`_held_reference`: a minimum does not round; tested)."""
    from ._kernels import held_levels

    return held_levels(r, n_hold)


def _held_reference(r: np.ndarray, n_hold: int) -> np.ndarray:
    """Pure numpy/scipy reference of :func:`_held` (``scipy.ndimage.minimum_filter1d``)."""
    a = np.ascontiguousarray(np.abs(np.asarray(r, float)).T)
    if n_hold <= 1:
        return a
    from scipy.ndimage import minimum_filter1d

    # trailing window [i - n_hold + 1, i]: a centred filter shifted by its origin
    h = minimum_filter1d(a, n_hold, axis=1, mode="nearest", origin=(n_hold - 1) // 2)
    h[:, : n_hold - 1] = -np.inf
    return h


def _up_steps_reference(h: np.ndarray, mask: np.ndarray,
                        floor: float) -> tuple[np.ndarray, np.ndarray]:
    """Pure numpy reference of :func:`~ftavc.evaluation._kernels.up_steps`."""
    prev = np.empty_like(h)
    prev[0] = -np.inf
    prev[1:] = h[:-1]
    keep = mask & (h > prev) & (h > floor)
    return prev[keep], h[keep]


def _onset_counts(h: np.ndarray, mask: np.ndarray, levels: np.ndarray) -> np.ndarray:
    """Onsets of ``h > L`` at the samples of ``mask``, for every level ``L`` (exact).

    An onset at sample ``i`` for level ``L`` is ``prev_i <= L < h_i`` (``prev_0 = -inf``),
    so ``count(L) = #{prev_i <= L} - #{h_i <= L}`` over the up-steps ``h_i > prev_i``;
    up-steps ending at or below the lowest level never count and are dropped first.
    """
    from ._kernels import up_steps

    prev_up, h_up = up_steps(h, mask, levels.min())  # numba; = _up_steps_reference
    order = np.argsort(levels, kind="stable")
    ls = levels[order]
    n = ls.size
    lo = np.bincount(np.searchsorted(ls, prev_up, "left"), minlength=n + 1)[:n].cumsum()
    hi = np.bincount(np.searchsorted(ls, h_up, "left"), minlength=n + 1)[:n].cumsum()
    out = np.empty(n, int)
    out[order] = lo - hi
    return out


def threshold_sweep(run: Any, thresholds: Any, scales: Sequence[float] | np.ndarray = (1.0,),
                    *, min_duration: float = 0.0, max_delay: float | None = None,
                    isolation_window: float = 0.0, guard: float = 0.0,
                    settle: float = 0.0, cross_alarms: bool = True) -> SweepCounts:
    """Residual-level detection counts of one run at thresholds ``scales[s] * thresholds``.

    Same definitions and same float comparisons as :func:`detection_performance` (which
    is this function summed over runs, at scale 1), for all scales at once.
    ``cross_alarms=False`` skips the cross-alarm counts (left at zero).
    """
    from .runs import as_run

    run = run if isinstance(run, Run) else as_run(run)
    dt = run.dt
    r, fact = run.residuals, run.fault_active
    N, k = r.shape
    base = np.broadcast_to(np.asarray(thresholds, float), (k,)).astype(float)
    sc = np.atleast_1d(np.asarray(scales, float))
    L = sc[None, :] * base[:, None]  # (k, S): the same products as base * s
    h = _held(r, max(1, int(round(min_duration / dt))))  # (k, N)
    factT = fact.T  # a view: the rows are only read
    free = fault_free_mask(fact, dt, guard, settle)
    fa = np.zeros((k, sc.size), int)
    cross = np.zeros((k, sc.size), int)
    any_f = _any_column(fact) if cross_alarms else None
    for j in range(k):
        fa[j] = _onset_counts(h[j], free, L[j])
        if cross_alarms:
            cross[j] = _onset_counts(h[j], ~factT[j] & any_f, L[j])
    n_iso_w = int(round(isolation_window / dt))
    n_events = np.zeros(k, int)
    n_det = np.zeros((k, sc.size), int)
    n_iso = np.zeros((k, sc.size), int)
    delays: list[list[np.ndarray]] = [[] for _ in range(k)]
    for j, s0, e0 in fault_intervals(fact):
        n_events[j] += 1
        e1 = e0 if max_delay is None else min(e0, s0 + int(round(max_delay / dt)) + 1)
        hit = _first_exceedance(h[j, s0:e1], L[j])
        det = hit < e1 - s0
        stop = np.minimum(N, s0 + hit + n_iso_w + 1)  # the isolation window [s0, stop)
        clean = np.zeros(sc.size, bool)  # only detected scales can be isolated
        if det.any():
            clean[det] = ~np.any(_prefix_max_at(h, factT, s0, stop[det]) > L[:, det], axis=0)
        n_det[j] += det
        n_iso[j] += det & clean
        delays[j].append(np.where(det, hit * dt, np.nan)[None, :])
    return SweepCounts(n_events, n_det, n_iso, fa, cross,
                       [np.vstack(d) if d else np.zeros((0, sc.size)) for d in delays],
                       int(free.sum()), dt)


def _first_exceedance(x: np.ndarray, levels: np.ndarray) -> np.ndarray:
    """For every level, the first index with ``x > level`` (``x.size`` if none).

    The running maximum ``M`` of ``x`` is sorted, so the answer is ``searchsorted(M, L,
    'right')``; ``M`` is only needed up to the first exceedance of the highest level that
    ``x`` exceeds at all (found by one comparison pass), not over the whole interval."""
    out = np.full(levels.shape, x.size, dtype=np.intp)
    if x.size == 0:
        return out
    hit = levels < x.max()
    if hit.any():
        top = float(levels[hit].max())
        n = int(np.argmax(x > top)) + 1
        out[hit] = np.searchsorted(np.maximum.accumulate(x[:n]), levels[hit], "right")
    return out


def _prefix_max_at(h: np.ndarray, active: np.ndarray, s0: int,
                   stops: np.ndarray) -> np.ndarray:
    """``max(h[:, s0:stop])`` over the samples where the residual's own fault is
    *inactive* (an alarm there spoils the isolation), for every ``stop`` (``(k, S)``), in
    one pass over ``h[:, s0:max(stops)]``."""
    u, inv = np.unique(stops, return_inverse=True)
    x = np.where(active[:, s0:u[-1]], -np.inf, h[:, s0:u[-1]])
    seg = np.maximum.reduceat(x, np.r_[0, u[:-1] - s0], axis=1)
    return np.maximum.accumulate(seg, axis=1)[:, inv]


def _thresholds_of(thresholds: Any, k: int) -> tuple[np.ndarray, list[str]]:
    if isinstance(thresholds, ThresholdCalibration):
        return np.asarray(thresholds.thresholds, float), list(thresholds.fault_names)
    c = np.broadcast_to(np.asarray(thresholds, float), (k,)).astype(float)
    return c, [f"f{j + 1}" for j in range(k)]


def _sweep_all(rl: list[Run], c: np.ndarray, sc: np.ndarray, kw: dict) -> SweepCounts:
    total = None
    for run in rl:
        part = threshold_sweep(run, c, sc, **kw)
        total = part if total is None else total + part
    return total  # type: ignore[return-value]


def detection_performance(
    runs: Any,
    thresholds: Any,
    *,
    seeds: Iterable[int] | int | None = None,
    min_duration: float = 0.0,
    max_delay: float | None = None,
    isolation_window: float = 0.0,
    guard: float = 0.0,
    settle: float = 0.0,
    fault_names: Sequence[str] | None = None,
) -> DetectionPerformance:
    """Detection/isolation statistics of thresholded residuals over many runs.

    Parameters
    ----------
    runs : iterable of runs, or ``simulate(seed)`` callable (with ``seeds``)
        Each run ``(t, residuals (N, k), fault_active (N, k))``.
    thresholds : array ``(k,)`` or :class:`ThresholdCalibration`
    min_duration : float
        Debounce: ``|r| > c`` must hold this long (s) to raise an alarm.
    max_delay : float, optional
        A detection later than this after the onset counts as missed.
    isolation_window : float
        Seconds after the detection during which a wrong alarm spoils the isolation.
    guard : float
        Seconds after a fault ends during which alarms are not counted as false.
    settle : float
        Seconds at the start of each run excluded from the false-alarm count.
    """
    rl = runs_of(runs, seeds)
    k = rl[0].residuals.shape[1]
    c, names = _thresholds_of(thresholds, k)
    if fault_names is not None:
        names = list(fault_names)
    if c.shape != (k,) or np.any(~np.isfinite(c)) or np.any(c <= 0):
        raise ModelError(f"thresholds must be {k} positive numbers, got {c}")
    kw = {"min_duration": min_duration, "max_delay": max_delay,
          "isolation_window": isolation_window, "guard": guard, "settle": settle}
    tot = _sweep_all(rl, c, np.ones(1), kw)
    return DetectionPerformance(
        fault_names=names, thresholds=c.copy(), n_runs=len(rl), n_events=tot.n_events,
        n_detected=tot.n_detected[:, 0], n_isolated=tot.n_isolated[:, 0],
        delays=[d[~np.isnan(d[:, 0]), 0] for d in tot.delays],
        false_alarms=tot.false_alarms[:, 0], fault_free_hours=tot.free_samples * rl[0].dt / HOUR,
        cross_alarms=tot.cross_alarms[:, 0], info=kw,
    )


# --------------------------------------------------------------------------- ROC
@dataclass
class ROCCurve:
    """Detection probability against false alarms per hour over scaled thresholds."""

    scales: np.ndarray
    thresholds: np.ndarray
    probability_of_detection: np.ndarray
    false_alarms_per_hour: np.ndarray
    false_alarm_upper_95: np.ndarray
    isolation_rate: np.ndarray
    median_delay: np.ndarray
    fault_free_hours: float

    def as_dict(self) -> dict[str, list[Any]]:
        return {
            "scale": self.scales.tolist(),
            "thresholds": self.thresholds.tolist(),
            "pd": self.probability_of_detection.tolist(),
            "fa_per_hour": self.false_alarms_per_hour.tolist(),
            "fa_upper95": self.false_alarm_upper_95.tolist(),
            "isolation": self.isolation_rate.tolist(),
            "median_delay": self.median_delay.tolist(),
        }


def roc_curve(
    runs: Any,
    thresholds: Any,
    scales: Sequence[float] | np.ndarray | None = None,
    *,
    nominal_runs: Any = None,
    seeds: Iterable[int] | int | None = None,
    **kwargs: Any,
) -> ROCCurve:
    """ROC data: scale every threshold by ``s`` and measure ``P_d`` and false alarms/h.

    ``runs`` carry the fault events (and their fault-free parts count for false
    alarms); ``nominal_runs`` (optional) add fault-free data for the false-alarm rate.
    ``kwargs`` go to :func:`detection_performance`. All scales are evaluated in one pass
    per run (:func:`threshold_sweep`).
    """
    rl = runs_of(runs, seeds)
    nl = runs_of(nominal_runs, None) if nominal_runs is not None else []
    k = rl[0].residuals.shape[1]
    base, _ = _thresholds_of(thresholds, k)
    sc = np.geomspace(0.25, 4.0, 25) if scales is None else np.asarray(scales, float)
    if sc.ndim != 1 or np.any(sc <= 0):
        raise ModelError("scales must be a 1-D array of positive numbers")
    return roc_from_counts(_sweep_all(rl + nl, base, sc, kwargs), base, sc)


def roc_from_counts(tot: SweepCounts, base: np.ndarray, sc: np.ndarray) -> ROCCurve:
    """:class:`ROCCurve` (all faults pooled) from summed :class:`SweepCounts`."""
    n_ev = int(tot.n_events.sum())
    hours = tot.free_samples * tot.dt / HOUR
    with np.errstate(invalid="ignore", divide="ignore"):
        pd = tot.n_detected.sum(axis=0) / n_ev if n_ev else np.full(sc.size, np.nan)
        iso = tot.n_isolated.sum(axis=0) / n_ev if n_ev else np.full(sc.size, np.nan)
    nfa = tot.false_alarms.sum(axis=0)
    far = nfa / hours if hours > 0 else np.full(sc.size, np.nan)
    up = (np.array([poisson_upper(int(n)) for n in nfa]) / hours if hours > 0
          else np.full(sc.size, np.nan))
    d = np.vstack(tot.delays) if tot.delays else np.zeros((0, sc.size))
    med = np.array([np.median(col[~np.isnan(col)]) if np.any(~np.isnan(col)) else np.nan
                    for col in d.T]) if d.size else np.full(sc.size, np.nan)
    return ROCCurve(sc, np.outer(sc, base), np.asarray(pd, float), np.asarray(far, float),
                    np.asarray(up, float), np.asarray(iso, float), med, hours)


def plot_roc(roc: ROCCurve | Sequence[ROCCurve], path: str | None = None,
             labels: Sequence[str] | None = None, formats: Sequence[str] = ("png",)):
    """Figure of ``P_d`` vs false alarms per hour (log axis); saved when ``path`` is given.

    Zero false-alarm points are drawn at the 95% upper bound (open markers): with no
    false alarm observed only that bound is known.
    """
    from ..plotting import figure, save

    curves = [roc] if isinstance(roc, ROCCurve) else list(roc)
    fig, ax = figure(1, 1, figsize=(5, 3.6))
    for i, cv in enumerate(curves):
        lab = labels[i] if labels is not None else None
        fa = cv.false_alarms_per_hour
        zero = fa <= 0
        x = np.where(zero, cv.false_alarm_upper_95, fa)
        line, = ax.plot(x, cv.probability_of_detection, "-", label=lab)
        ax.plot(x[~zero], cv.probability_of_detection[~zero], "o", color=line.get_color(), ms=3)
        ax.plot(x[zero], cv.probability_of_detection[zero], "o", mfc="none",
                color=line.get_color(), ms=4)
    ax.set_xscale("log")
    ax.set_xlabel("false alarms per hour (open: 95% upper bound, none observed)")
    ax.set_ylabel("probability of detection")
    ax.set_ylim(-0.02, 1.02)
    if labels is not None:
        ax.legend()
    if path is not None:
        save(fig, path, formats)
        return None
    return fig
