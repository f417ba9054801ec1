"""Thresholds from a false-alarm target, calibrated on fault-free runs.

:func:`calibrate_thresholds` -- per-residual thresholds from fault-free runs for a
false-alarm rate per hour (or a false-alarm probability over a horizon). The per-window
maxima of ``|r_j|`` are fitted with a generalised extreme-value (GEV) distribution by
L-moments (Hosking, 1985: fast and reliable for tens of maxima); the threshold is the
GEV quantile for the per-window exceedance probability that the target implies. The
empirical quantile of the maxima is reported as a check when the data resolve it, the
observed alarm rate at the threshold with a Poisson upper confidence bound, and a
bootstrap interval over runs of the threshold itself.

The calibration needs of a run only its block maxima and its alarm onsets at a few
levels in the tail: :class:`ResidualSummary` holds exactly that (a few hundred numbers
instead of the residual record), so a campaign's workers summarise their fault-free
runs and only the summaries travel (:mod:`ftavc.evaluation.campaign`). A false alarm is
an alarm onset (:mod:`ftavc.simulation.detection`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._validation import check_positive
from ..exceptions import ModelError
from .runs import HOUR, Run, as_run, runs_of
from .stats import gev_fit_lmoments, gev_isf, poisson_upper

__all__ = ["ResidualSummary", "ThresholdCalibration", "calibrate_thresholds"]


@dataclass
class ResidualSummary:
    """What threshold calibration needs of one fault-free run.

    ``maxima (n_blocks, k)``: maxima of ``|r|`` over consecutive blocks of ``window``
    seconds; ``lo[j], hi[j]``: for every sample ``i`` with ``|r_i| > |r_{i-1}|`` and
    ``|r_i| > floor[j]`` the pair ``(|r_{i-1}|, |r_i|)`` (``|r_{-1}| = -inf``), so that
    the number of alarm onsets at any level ``c >= floor[j]`` is
    ``#{i : lo_i <= c < hi_i}`` -- exact, as on the full record.
    """

    maxima: np.ndarray
    lo: list[np.ndarray]
    hi: list[np.ndarray]
    floor: np.ndarray
    n_samples: int
    dt: float
    window: float

    @classmethod
    def from_residuals(cls, r: np.ndarray, dt: float, window: float,
                       floor: str | float | np.ndarray = "min_block") -> ResidualSummary:
        """Summarise a fault-free residual record ``r (N, k)`` (start-up already removed).

        ``floor``: ``"min_block"`` (the smallest block maximum of the run, per column: the
        counts are exact at every level a calibration uses unless this run alone is far
        noisier than the others), a number, an array, or ``-inf`` (exact everywhere).
        """
        a = np.abs(np.asarray(r, float))
        a = a[:, None] if a.ndim == 1 else a
        w = int(round(window / dt))
        if w < 1:
            raise ModelError(f"window {window} s is shorter than one sample ({dt} s)")
        nb = a.shape[0] // w
        k = a.shape[1]
        mx = a[: nb * w].reshape(nb, w, k).max(axis=1)
        if isinstance(floor, str):
            fl = mx.min(axis=0) if nb else np.full(k, -np.inf)
        else:
            fl = np.broadcast_to(np.asarray(floor, float), (k,)).astype(float)
        prev = np.vstack([np.full((1, k), -np.inf), a[:-1]])
        lo, hi = [], []
        for j in range(k):
            keep = (a[:, j] > prev[:, j]) & (a[:, j] > fl[j])
            lo.append(prev[keep, j].copy())
            hi.append(a[keep, j].copy())
        return cls(mx, lo, hi, fl, int(a.shape[0]), float(dt), float(window))

    def onset_count(self, level: float, j: int) -> int:
        """Alarm onsets of ``|r_j| > level`` (exact when ``level >= floor[j]``)."""
        return int(np.count_nonzero((self.lo[j] <= level) & (level < self.hi[j])))


@dataclass
class ThresholdCalibration:
    """Thresholds chosen from fault-free runs (see :func:`calibrate_thresholds`)."""

    thresholds: np.ndarray
    fault_names: list[str]
    method: str
    target_rate_per_hour: float
    window: float
    window_probability: float
    n_runs: int
    n_windows: int
    hours: float
    gev: list[tuple[float, float, float]]
    empirical_quantile: np.ndarray
    resolved: bool
    observed_alarms: np.ndarray
    observed_rate_per_hour: np.ndarray
    rate_upper_95_per_hour: np.ndarray
    threshold_ci: np.ndarray
    statement: str = ""
    info: dict[str, Any] = field(default_factory=dict)

    def __str__(self) -> str:
        return self.statement


def calibrate_thresholds(
    nominal_residuals: Any,
    dt: float | None = None,
    *,
    false_alarm_rate_per_hour: float | None = None,
    false_alarm_probability: float | None = None,
    horizon: float | None = None,
    window: float = 1.0,
    method: str = "gev",
    split: str = "equal",
    settle: float = 0.0,
    n_bootstrap: int = 200,
    seed: int = 0,
    fault_names: Sequence[str] | None = None,
    seeds: Iterable[int] | int | None = None,
    pot_quantile: float = 0.999,
) -> ThresholdCalibration:
    """Per-residual thresholds meeting a false-alarm target, from fault-free runs.

    Parameters
    ----------
    nominal_residuals : array ``(n_runs, N, k)``, list of ``(N_i, k)`` arrays, runs, or a
        ``simulate(seed)`` callable (then ``seeds``)
        Residuals of fault-free runs (only the residuals are used), or a list of
        :class:`ResidualSummary` (block maxima and up-crossings, e.g. computed by the
        workers of a campaign; methods "gev" and "empirical" only).
    dt : float
        Sample time (taken from the runs when they carry ``t``).
    false_alarm_rate_per_hour : float
        Target for all residuals together (alarm onsets per hour of fault-free operation).
    false_alarm_probability : float
        Alternatively: probability of at least one false alarm within ``horizon`` seconds
        (default: the length of one nominal run).
    window : float
        Block length (s) of the block maxima. It should be long against the residual's
        correlation time, so that one block holds at most one alarm cluster.
    method : {"gev", "empirical", "pot"}
        ``"gev"``: GEV quantile (L-moments) of the block maxima; ``"empirical"``: their
        empirical quantile (raises when the data do not resolve the target); ``"pot"``:
        peaks over threshold -- the episodes of ``|r_j| > u0`` (``u0`` the
        ``pot_quantile`` of ``|r_j|``) are the alarm onsets at ``u0``; their peak excesses
        are fitted with a generalised Pareto law (L-moments) and the level whose onset
        rate ``lambda_u0 P(peak > c)`` meets the target is returned (the GEV threshold
        stays in ``info["gev_thresholds"]`` as a cross-check).
    split : {"equal"}
        The target is shared equally by the ``k`` residuals (Bonferroni).
    settle : float
        Seconds discarded at the start of each run (filter start-up).
    n_bootstrap : int
        Bootstrap resamples over runs for the threshold interval (0: none).

    Returns
    -------
    ThresholdCalibration
        ``thresholds``, the empirical checks and a ``statement`` of the confidence.

    Examples
    --------
    >>> import numpy as np
    >>> runs = [np.random.default_rng(s).standard_normal((60_000, 1)) for s in range(10)]
    >>> cal = calibrate_thresholds(runs, 1e-3, false_alarm_rate_per_hour=36.0, n_bootstrap=0)
    >>> bool(4.0 < cal.thresholds[0] < 5.0), cal.resolved
    (True, False)
    """
    if (false_alarm_rate_per_hour is None) == (false_alarm_probability is None):
        raise ModelError("give exactly one of false_alarm_rate_per_hour, false_alarm_probability")
    if method not in ("gev", "empirical", "pot"):
        raise ModelError(f"method must be 'gev', 'empirical' or 'pot', got {method!r}")
    if split != "equal":
        raise ModelError(f"split must be 'equal', got {split!r}")
    check_positive(window, "window")
    summ, arrays, dt = _nominal_summaries(nominal_residuals, dt, seeds, window, settle,
                                          method)
    k = summ[0].maxima.shape[1]
    names = list(fault_names) if fault_names is not None else [f"f{j + 1}" for j in range(k)]
    if len(names) != k:
        raise ModelError(f"fault_names must have {k} entries")
    n_blocks = sum(s.maxima.shape[0] for s in summ)
    if n_blocks < 5:
        raise ModelError(
            f"only {n_blocks} windows of {window} s in the nominal data: need >= 5 "
            "(use longer/more runs or a shorter window)"
        )
    run_len = float(np.mean([s.n_samples for s in summ])) * dt
    p_w, target_rate = _window_probability(false_alarm_rate_per_hour, false_alarm_probability,
                                           horizon, run_len, k, window)
    maxima = [s.maxima for s in summ if s.maxima.shape[0] > 0]
    allmax = np.vstack(maxima)
    n_win = allmax.shape[0]
    resolved = n_win * p_w >= 10.0
    emp = np.full(k, np.nan)
    if resolved:
        emp = np.quantile(allmax, 1 - p_w, axis=0)
    if method == "empirical" and not resolved:
        raise ModelError(
            f"the empirical quantile needs n_windows * p >= 10; have {n_win} windows, "
            f"p = {p_w:.3g} per window: use method='gev' or more data"
        )
    thr, gev, cluster, p_j, exact = _block_thresholds(summ, allmax, p_w, emp, method)
    pot_info: dict[str, Any] = {}
    hours_run = [s.n_samples * dt / HOUR for s in summ]
    if method == "pot":
        pot_info = _pot_thresholds(arrays, hours_run, target_rate / k, pot_quantile, thr)
        thr = np.array([p["level"] for p in pot_info["pot"]])
    ci = _bootstrap(method, n_bootstrap, seed, maxima, arrays, hours_run, p_j, pot_info,
                    target_rate / k, k)
    # observed alarms at the thresholds in the nominal data
    hours = sum(s.n_samples for s in summ) * dt / HOUR
    obs = np.array([sum(s.onset_count(thr[j], j) for s in summ) for j in range(k)], int)
    exact = exact and all(bool(np.all(thr >= s.floor)) for s in summ)
    obs_rate = obs / hours
    upper = np.array([poisson_upper(int(o)) for o in obs]) / hours
    stmt = _calibration_statement(names, thr, target_rate, k, p_w, n_win, window, hours,
                                  resolved, emp, obs, upper, ci, len(summ), gev, cluster)
    if method == "pot":
        stmt += _pot_statement(names, pot_info)
    return ThresholdCalibration(
        thresholds=thr, fault_names=names, method=method, target_rate_per_hour=target_rate,
        window=float(window), window_probability=float(p_w), n_runs=len(summ),
        n_windows=int(n_win), hours=float(hours), gev=gev, empirical_quantile=emp,
        resolved=bool(resolved), observed_alarms=obs, observed_rate_per_hour=obs_rate,
        rate_upper_95_per_hour=upper, threshold_ci=ci, statement=stmt,
        info={"dt": dt, "settle": settle, "split": split, "cluster_size": cluster, **pot_info,
              "window_probability_per_residual": p_j, "onset_counts_exact": bool(exact)},
    )


def _window_probability(rate_h, prob, horizon, run_len, k, window) -> tuple[float, float]:
    """Per-residual per-window exceedance probability and the total target rate per hour."""
    if rate_h is not None:
        check_positive(rate_h, "false_alarm_rate_per_hour")
        rate = float(rate_h)
        return -math.expm1(-rate / k * window / HOUR), rate
    P = float(prob)
    if not 0 < P < 1:
        raise ModelError(f"false_alarm_probability must be in (0, 1), got {P}")
    H = run_len if horizon is None else float(horizon)
    check_positive(H, "horizon")
    per_res = -math.expm1(math.log1p(-P) / k)
    p_w = -math.expm1(math.log1p(-per_res) * window / H)
    return p_w, -math.log1p(-P) / H * HOUR


def _block_thresholds(summ, allmax, p_w, emp, method):
    """GEV (or empirical) levels of the block maxima, corrected for alarm clusters."""
    k = allmax.shape[1]
    gev = []
    thr = np.empty(k)
    cluster = np.ones(k)
    p_j = np.full(k, p_w)
    exact = True
    for j in range(k):
        par = gev_fit_lmoments(allmax[:, j])
        gev.append(par)
        c0 = float(gev_isf(p_w, *par)) if method != "empirical" else float(emp[j])
        # alarms are onsets, and one exceeded window may hold several (a cluster): measure
        # the onsets per exceeded window at the highest level with >= 10 exceeded windows
        # (or at c0 if lower) and lower the per-window probability accordingly.
        top = np.sort(allmax[:, j])
        level = min(c0, float(top[-min(10, top.size)]) - 1e-12 * abs(top[-1]))
        exact = exact and all(level >= s.floor[j] for s in summ)
        n_ex = int(np.sum(allmax[:, j] > level))
        n_on = sum(s.onset_count(level, j) for s in summ)
        cluster[j] = max(1.0, n_on / n_ex) if n_ex else 1.0
        p_j[j] = p_w / cluster[j]
        if method != "empirical":
            thr[j] = float(gev_isf(p_j[j], *par))
        else:
            thr[j] = float(np.quantile(allmax[:, j], 1 - p_j[j]))
    return thr, gev, cluster, p_j, exact


def _pot_thresholds(arrays, hours_run, lam_j, pot_quantile, thr_gev) -> dict[str, Any]:
    pot_par = []
    for j in range(thr_gev.size):
        u0 = float(np.quantile(np.concatenate([np.abs(a[:, j]) for a in arrays]),
                               pot_quantile))
        peaks = [_episode_peaks(np.abs(a[:, j]), u0) for a in arrays]
        level, par = _pot_level(peaks, hours_run, u0, lam_j)
        pot_par.append({**par, "level": level})
    return {"pot": pot_par, "gev_thresholds": thr_gev.copy()}


def _pot_statement(names, pot_info) -> str:
    stmt = "\nMethod: peaks over threshold (thresholds above are the POT levels; GEV " \
        "values in info['gev_thresholds']):"
    for j, nm in enumerate(names):
        par = pot_info["pot"][j]
        stmt += (f"\n{nm}: u0 = {par['u0']:.4g}, {par['episodes']} excursions "
                 f"({par['rate_u0_per_hour']:.3g}/h), GPD c = {par['shape_c']:.3f}, "
                 f"scale {par['scale']:.4g}; GEV level {pot_info['gev_thresholds'][j]:.4g}")
    return stmt


def _bootstrap(method, n_bootstrap, seed, maxima, arrays, hours_run, p_j, pot_info,
               lam_j, k) -> np.ndarray:
    """95 % bootstrap interval over runs of each threshold (NaN when not computed)."""
    ci = np.full((k, 2), np.nan)
    if n_bootstrap <= 0 or len(maxima) < 3:
        return ci
    rng = np.random.default_rng(seed)
    if method == "pot":
        boot = np.full((n_bootstrap, k), np.nan)
        for j in range(k):
            u0 = pot_info["pot"][j]["u0"]
            peaks = [_episode_peaks(np.abs(a[:, j]), u0) for a in arrays]
            for b in range(n_bootstrap):
                pick = rng.integers(0, len(arrays), len(arrays))
                try:
                    boot[b, j] = _pot_level([peaks[i] for i in pick],
                                            [hours_run[i] for i in pick], u0, lam_j)[0]
                except ModelError:
                    pass
        return np.nanpercentile(boot, [2.5, 97.5], axis=0).T
    if method == "gev":
        boot = np.empty((n_bootstrap, k))
        for b in range(n_bootstrap):
            pick = rng.integers(0, len(maxima), len(maxima))
            mx = np.vstack([maxima[i] for i in pick])
            for j in range(k):
                try:
                    boot[b, j] = gev_isf(p_j[j], *gev_fit_lmoments(mx[:, j]))
                except ModelError:
                    boot[b, j] = np.nan
        return np.nanpercentile(boot, [2.5, 97.5], axis=0).T
    return ci


def _nominal_summaries(data: Any, dt: float | None, seeds, window: float, settle: float,
                       method: str) -> tuple[list[ResidualSummary], list[np.ndarray], float]:
    """Summaries (and, for arrays, the settled records) of the fault-free runs."""
    items = data if isinstance(data, list | tuple) else None
    if items and isinstance(items[0], ResidualSummary):
        if method == "pot":
            raise ModelError("method='pot' needs the residual records, not summaries")
        for s in items:
            if abs(s.window - window) > 1e-9 * window:
                raise ModelError(f"summaries were made with window {s.window} s, not {window}")
        return list(items), [], float(items[0].dt)
    arrays, dt = _nominal_arrays(data, dt, seeds)
    check_positive(dt, "dt")
    n_settle = int(round(settle / dt))
    arrays = [a[n_settle:] for a in arrays]
    summ = [ResidualSummary.from_residuals(a, dt, window, floor=-np.inf) for a in arrays]
    return summ, arrays, dt


def _nominal_arrays(data: Any, dt: float | None, seeds) -> tuple[list[np.ndarray], float]:
    if callable(data):
        runs = runs_of(data, seeds)
        return [r.residuals for r in runs], runs[0].dt
    if isinstance(data, np.ndarray):
        arr = np.asarray(data, float)
        if arr.ndim == 1:
            arr = arr[None, :, None]
        elif arr.ndim == 2:
            arr = arr[None]
        if arr.ndim != 3:
            raise ModelError(f"nominal_residuals must be (n_runs, N, k), got shape {arr.shape}")
        arrays = list(arr)
    else:
        items = list(data)
        if not items:
            raise ModelError("nominal_residuals is empty")
        if isinstance(items[0], Run) or (isinstance(items[0], tuple) and len(items[0]) == 3):
            runs = [as_run(x) for x in items]
            return [r.residuals for r in runs], runs[0].dt
        arrays = []
        for x in items:
            a = np.asarray(x, float)
            arrays.append(a.reshape(-1, 1) if a.ndim == 1 else a)
    if dt is None:
        raise ModelError("dt is required with plain residual arrays")
    k = arrays[0].shape[1]
    for a in arrays:
        if a.ndim != 2 or a.shape[1] != k:
            raise ModelError("every nominal run must be (N, k) with the same k")
        if not np.all(np.isfinite(a)):
            raise ModelError("nominal residuals contain NaN or inf")
    return arrays, float(dt)


def _episode_peaks(x: np.ndarray, u0: float) -> np.ndarray:
    """Peak of each contiguous excursion of ``x`` above ``u0``."""
    idx = np.flatnonzero(x > u0)
    if idx.size == 0:
        return np.zeros(0)
    starts = np.flatnonzero(np.diff(np.r_[-2, idx]) > 1)
    return np.maximum.reduceat(x[idx], starts)


def _pot_level(peaks: Sequence[np.ndarray], hours: Sequence[float], u0: float,
               rate: float) -> tuple[float, dict[str, float]]:
    """Level with episode-onset rate ``rate`` per hour from a GPD fit of the peak excesses."""
    y = np.concatenate(list(peaks)) - u0 if peaks else np.zeros(0)
    H = float(np.sum(hours))
    if y.size < 10 or np.ptp(y) == 0:
        raise ModelError(f"peaks over threshold needs >= 10 excursions above {u0:.4g}, got "
                         f"{y.size}; lower pot_quantile or give more data")
    ys = np.sort(y)
    n = ys.size
    l1 = ys.mean()
    l2 = 2 * np.sum(np.arange(n) / (n - 1) * ys) / n - l1
    kk = l1 / l2 - 2.0  # Hosking's shape (scipy genpareto c = -kk)
    alpha = l1 * (1 + kk)
    lam0 = n / H
    if rate >= lam0:
        level = u0  # the target is met below u0 already: do not go lower than u0
    elif abs(kk) < 1e-9:
        level = u0 + alpha * math.log(lam0 / rate)
    else:
        level = u0 + alpha / kk * (1 - (rate / lam0) ** kk)
        if kk > 0:
            level = min(level, u0 + alpha / kk)  # bounded tail: its end point
    return float(level), {"u0": u0, "episodes": int(n), "rate_u0_per_hour": lam0,
                          "shape_c": -kk, "scale": alpha}


def _calibration_statement(names, thr, rate, k, p_w, n_win, window, hours, resolved, emp,
                           obs, upper, ci, n_runs, gev, cluster) -> str:
    lines = [
        f"Target: {rate:.3g} false alarms per hour in total ({rate / k:.3g}/h per residual, "
        f"split equally over {k}); per {window:g}-s window p = {p_w:.3g}.",
        f"Data: {n_runs} fault-free runs, {n_win} windows, {hours * 60:.3g} min.",
    ]
    for j, nm in enumerate(names):
        c, loc, sc = gev[j]
        s = (f"{nm}: threshold {thr[j]:.4g} (GEV c={c:.3f}, loc={loc:.4g}, scale={sc:.4g}; "
             f"{cluster[j]:.2f} alarm onsets per exceeded window)")
        if np.all(np.isfinite(ci[j])):
            s += f", 95% bootstrap interval [{ci[j, 0]:.4g}, {ci[j, 1]:.4g}]"
        if resolved:
            s += f"; empirical quantile {emp[j]:.4g}"
        s += (f"; observed {int(obs[j])} alarms in the data ({obs[j] / hours:.3g}/h, "
              f"95% upper bound {upper[j]:.3g}/h)")
        lines.append(s)
    if resolved:
        lines.append("The data resolve the target (n_windows * p >= 10): the GEV threshold is "
                     "checked against the empirical quantile.")
    else:
        lines.append(
            f"The data do NOT resolve the target (n_windows * p = {n_win * p_w:.2g} < 10): the "
            "threshold is an extrapolation of the GEV tail; the observed rate only bounds the "
            f"true rate from above at {upper.max():.3g}/h (95%). About "
            f"{math.ceil(10 / max(p_w, 1e-300)):.3g} windows would be needed to check it."
        )
    return "\n".join(lines)
