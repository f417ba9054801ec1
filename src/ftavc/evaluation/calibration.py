"""Thresholds from a false-alarm target, calibrated on fault-free runs.

:func:`calibrate_thresholds` -- per-residual thresholds from fault-free runs for a
false-alarm rate per hour (or a false-alarm probability over a horizon). Default
(``method="rice"``): the alarm-onset rate of ``|r_j| > u`` follows the Rice form
``nu(u) = exp(a - b u^2)`` of a Gaussian-driven residual (eq. R in
:func:`calibrate_thresholds`), fitted by Poisson likelihood to the exact onset counts in
the tail; the premise is checked by a one-sided profile-likelihood test of the Gumbel
shape (``c = 0``, bounded shape prior) on the per-window maxima, and a rejection
(heavier tail: a non-stationary residual) is reported and falls back to the
bounded-shape GEV level. ``method="gev"`` fits the block maxima (shape rule ``shape``:
profile / Gumbel / free). The empirical quantile of the maxima is reported as a check
when the data resolve it, the observed alarm rate at the threshold with a Poisson upper
confidence bound, and a bootstrap interval over runs of the threshold itself.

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
from .stats import (
    gev_fit_lmoments,
    gev_fit_mle,
    gev_isf,
    gev_shape_test,
    gumbel_fit_mle,
    poisson_upper,
)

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
    method: str = "rice",
    split: str = "equal",
    settle: float = 0.0,
    n_bootstrap: int = 200,
    seed: int = 0,
    fault_names: Sequence[str] | None = None,
    seeds: Iterable[int] | int | None = None,
    pot_quantile: float = 0.999,
    shape: str = "profile",
    shape_bounds: tuple[float, float] = (-0.25, 0.25),
) -> ThresholdCalibration:
    """Per-residual thresholds meeting a false-alarm target, from fault-free runs.

    Parameters
    ----------
    nominal_residuals : array ``(n_runs, N, k)``, list of ``(N_i, k)`` arrays, runs, or a
        ``simulate(seed)`` callable (then ``seeds``)
        Residuals of fault-free runs (only the residuals are used), or a list of
        :class:`ResidualSummary` (block maxima and up-crossings, e.g. computed by the
        workers of a campaign; methods "rice", "gev" and "empirical" only).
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
    method : {"rice", "gev", "empirical", "pot"}
        ``"rice"`` (default): the alarm-onset rate of ``|r_j| > u`` is modelled by the
        Rice form ``nu(u) = exp(a - b u^2)`` (eq. R below), fitted by Poisson likelihood
        to the exact onset counts of the data at 12 levels between the median block
        maximum and the tenth largest one; the threshold is the level where
        ``nu(u) = target / k``. The premise (Gumbel domain) is checked first by the
        profile-likelihood test of ``shape``; if it is rejected towards a heavier tail,
        the bounded-shape GEV level is used instead and the statement says so.
        ``"gev"``: extreme-value quantile of the block maxima (shape rule ``shape``);
        ``"empirical"``: their empirical quantile (raises when the data do not resolve
        the target); ``"pot"``:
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
    shape : {"profile", "gumbel", "free"}
        Shape of the extreme-value law of the block maxima ``M`` (scipy's sign: ``c > 0``
        bounded, ``c < 0`` heavy upper tail):

        * ``"gumbel"``: ``c = 0``, ``P(M <= x) = exp(-exp(-(x - loc) / scale))``,
          ``(loc, scale)`` by maximum likelihood; the threshold for a per-window
          exceedance probability ``p`` is ``loc - scale ln(-ln(1 - p))``.
        * ``"profile"`` (default): the Gumbel law unless the one-sided profile-likelihood
          test of ``c = 0`` against a heavier tail, ``c in [shape_bounds[0], 0]`` (a
          bounded flat prior), rejects it at 95 %; then the GEV at the bounded
          maximum-likelihood shape, and the statement says the Gumbel premise failed. A
          lighter tail (``c > 0``) is not tested: the Gumbel law is conservative there.
        * ``"free"``: GEV with a free shape by L-moments (the former rule; kept for
          comparison -- from tens of windows its shape scatters by +-0.1 to 0.2, and
          extrapolated to ``p ~ 1e-5`` that moves the threshold by a factor ~2).

        Why (eq. R): a residual here is a linear filter of Gaussian disturbance
        and noise (plus a smooth envelope of it); the maximum of a stationary Gaussian
        sequence with summable correlations over ``n`` samples satisfies
        ``P(M_n <= a_n + b_n x) -> exp(-exp(-x))`` (Leadbetter, Lindgren & Rootzen 1983,
        Thm 4.3.3), with ``b_n ~ sigma / sqrt(2 ln n)``; its finite-``n`` (penultimate)
        shape is ``c ~ +1 / (2 ln n) > 0``, so a Gumbel extrapolation errs on the safe
        side (threshold slightly high). The alarm rate of ``|r| > u`` is then the Rice
        rate ``nu(u) = (1/pi) sqrt(lambda_2 / lambda_0) exp(-u^2 / (2 lambda_0))``
        (``lambda_i`` the spectral moments; Rice 1945, exact at every level for a stationary
        Gaussian process; per sample, exactly
        :func:`~ftavc.evaluation.stats.ar1_upcrossing_probability` with the lag-1
        correlation), which tests use as the independent reference: ``ln nu`` is linear
        in ``u^2``, equivalently the squared window maximum is Gumbel with scale
        ``2 lambda_0`` -- the Gumbel (``c = 0``) law in the level's natural scale. A
        Gumbel law fitted to the plain maxima ``M`` and extrapolated three to four decades
        (``p ~ 1e-5`` from 80 windows) puts the threshold of a Gaussian residual about
        35 % too high (rate ~1e-4 of the target, measured in the tests); the free shape
        scatters by a factor ~2; the Rice form is on target (tests:
        ``tests/test_calibration_shape.py``). A heavy-tailed fit
        (``c < 0``) of Gaussian-driven residuals signals a violated premise (e.g. a
        non-stationary residual: a random walk of marginal filter modes not removed by
        the conditioning), which the test reports instead of extrapolating silently.
    shape_bounds : (float, float)
        Bounds of the shape in the profile test.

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
    if shape not in ("profile", "gumbel", "free"):
        raise ModelError(f"shape must be 'profile', 'gumbel' or 'free', got {shape!r}")
    if not shape_bounds[0] < 0 < shape_bounds[1]:
        raise ModelError(f"shape_bounds must contain 0 inside, got {shape_bounds}")
    if method not in ("rice", "gev", "empirical", "pot"):
        raise ModelError(f"method must be 'rice', 'gev', 'empirical' or 'pot', got {method!r}")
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
    fit = _BlockFit(shape, tuple(float(b) for b in shape_bounds))
    thr, gev, cluster, p_j, exact = _block_thresholds(summ, allmax, p_w, emp, method, fit)
    rice: list[dict] = []
    if method == "rice":
        thr, rice = _rice_thresholds(summ, allmax, dt, target_rate / k, thr, fit.tests)
    pot_info: dict[str, Any] = {}
    hours_run = [s.n_samples * dt / HOUR for s in summ]
    if method == "pot":
        pot_info = _pot_thresholds(arrays, hours_run, target_rate / k, pot_quantile, thr)
        thr = np.array([p["level"] for p in pot_info["pot"]])
    ci = _bootstrap(method, n_bootstrap, seed, maxima, arrays, hours_run, p_j, pot_info,
                    target_rate / k, k, gev, summ, rice)
    # observed alarms at the thresholds in the nominal data
    hours = sum(s.n_samples for s in summ) * dt / HOUR
    obs = np.array([sum(s.onset_count(thr[j], j) for s in summ) for j in range(k)], int)
    exact = exact and all(bool(np.all(thr >= s.floor)) for s in summ)
    obs_rate = obs / hours
    upper = np.array([poisson_upper(int(o)) for o in obs]) / hours
    stmt = _calibration_statement(names, thr, target_rate, k, p_w, n_win, window, hours,
                                  resolved, emp, obs, upper, ci, len(summ), gev, cluster)
    if method != "empirical":
        stmt += _shape_statement(names, fit.tests, shape)
    if method == "rice":
        stmt += _rice_statement(names, rice)
    if method == "pot":
        stmt += _pot_statement(names, pot_info)
    return ThresholdCalibration(
        thresholds=thr, fault_names=names, method=method, target_rate_per_hour=target_rate,
        window=float(window), window_probability=float(p_w), n_runs=len(summ),
        n_windows=int(n_win), hours=float(hours), gev=gev, empirical_quantile=emp,
        resolved=bool(resolved), observed_alarms=obs, observed_rate_per_hour=obs_rate,
        rate_upper_95_per_hour=upper, threshold_ci=ci, statement=stmt,
        info={"dt": dt, "settle": settle, "split": split, "cluster_size": cluster, **pot_info,
              "shape_rule": shape, "shape_bounds": list(shape_bounds), "rice": rice,
              "shape_tests": fit.tests,
              "gumbel_rejected": [bool(t.get("heavier", False)) for t in fit.tests],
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


class _BlockFit:
    """The shape rule of the block maxima (``shape`` of :func:`calibrate_thresholds`);
    remembers each residual's profile-likelihood test in ``tests``."""

    def __init__(self, shape: str, bounds: tuple[float, float]) -> None:
        self.shape, self.bounds = shape, bounds
        self.tests: list[dict] = []

    def __call__(self, x: np.ndarray) -> tuple[float, float, float]:
        if self.shape == "free":
            self.tests.append({"rule": "free"})
            return gev_fit_lmoments(x)
        if self.shape == "gumbel":
            self.tests.append({"rule": "gumbel"})
            return gumbel_fit_mle(x)
        t = gev_shape_test(x, self.bounds, alternative="heavier")
        self.tests.append({"rule": "profile", **t})
        if t["heavier"]:
            return gev_fit_mle(x, t["c_hat"])[:3]
        return gumbel_fit_mle(x)


def _refit(x: np.ndarray, c: float) -> tuple[float, float, float]:
    """Refit ``(loc, scale)`` at the chosen shape ``c`` (bootstrap resamples)."""
    return gumbel_fit_mle(x) if c == 0.0 else gev_fit_mle(x, c)[:3]


def _block_thresholds(summ, allmax, p_w, emp, method, fit):
    """Extreme-value (or empirical) levels of the block maxima, corrected for alarm
    clusters."""
    k = allmax.shape[1]
    gev = []
    thr = np.empty(k)
    cluster = np.ones(k)
    p_j = np.full(k, p_w)
    exact = True
    for j in range(k):
        par = fit(allmax[:, j])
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
               lam_j, k, gev, summ, rice) -> np.ndarray:
    """95 % bootstrap interval over runs of each threshold (NaN when not computed)."""
    ci = np.full((k, 2), np.nan)
    if n_bootstrap <= 0 or len(maxima) < 3:
        return ci
    rng = np.random.default_rng(seed)
    if method == "rice":
        boot = np.full((n_bootstrap, k), np.nan)
        for b in range(n_bootstrap):
            pick = [summ[i] for i in rng.integers(0, len(summ), len(summ))]
            mx = np.vstack([s.maxima for s in pick])
            for j in range(k):
                if rice[j].get("used"):
                    try:
                        boot[b, j] = _rice_fit(pick, mx[:, j], j, lam_j, pick[0].dt)["level"]
                    except ModelError:
                        pass
                else:
                    boot[b, j] = gev_isf(p_j[j], *_refit(mx[:, j], gev[j][0]))
        return np.nanpercentile(boot, [2.5, 97.5], axis=0).T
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
                    boot[b, j] = gev_isf(p_j[j], *_refit(mx[:, j], gev[j][0]))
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


def _rice_fit(summ: Sequence[ResidualSummary], mx: np.ndarray, j: int, lam: float,
              dt: float, n_levels: int = 12) -> dict:
    """Eq. R fitted to residual ``j``'s exact onset counts: ``N(u) ~ Poisson(H exp(a - b
    u^2))`` at ``n_levels`` levels equally spaced in ``u^2`` from the median block maximum
    (at least every run's count floor) to the tenth largest block maximum; IRLS on the
    standardised ``s = (u^2 - u_lo^2) / (u_hi^2 - u_lo^2)``. Returns the level with onset
    rate ``lam`` per hour and the fit."""
    hours = sum(s.n_samples for s in summ) * dt / HOUR
    srt = np.sort(mx)
    u_lo = max(float(np.median(srt)), max(float(s.floor[j]) for s in summ))
    u_hi = float(srt[-min(10, srt.size)])
    if not u_hi > u_lo:
        raise ModelError("the block maxima do not spread above the median: no tail to fit")
    u = np.sqrt(np.linspace(u_lo**2, u_hi**2, n_levels))
    n = np.array([sum(s.onset_count(float(x), j) for s in summ) for x in u], float)
    sv = (u**2 - u_lo**2) / (u_hi**2 - u_lo**2)
    X = np.c_[np.ones_like(sv), -sv]
    beta = np.linalg.lstsq(X, np.log(np.maximum(n, 0.5)), rcond=None)[0]
    for _ in range(50):  # Poisson IRLS (log link)
        mu = np.exp(X @ beta)
        step = np.linalg.solve(X.T @ (mu[:, None] * X), X.T @ (n - mu))
        beta = beta + step
        if np.max(np.abs(step)) < 1e-12:
            break
    a, b = float(beta[0]), float(beta[1])
    if not b > 0:
        raise ModelError(f"onset counts do not fall with the level (slope {b:.3g}): no tail")
    s_star = (a - math.log(lam * hours)) / b
    level = math.sqrt(max(u_lo**2 + s_star * (u_hi**2 - u_lo**2), 0.0))
    # 2 lambda_0 of eq. R (the variance-like scale of the tail) in the residual's units^2
    return {"level": level, "u_lo": u_lo, "u_hi": u_hi, "levels": u.tolist(),
            "counts": n.astype(int).tolist(), "tail_variance": (u_hi**2 - u_lo**2) / (2 * b),
            "rate_at_u_lo_per_hour": math.exp(a) / hours, "extrapolation": s_star}


def _rice_thresholds(summ, allmax, dt, lam, thr_gev, tests) -> tuple[np.ndarray, list[dict]]:
    """Eq. R thresholds; the bounded-shape GEV level where the premise test rejected the
    Gumbel domain (heavier tail) or the counts show no tail."""
    thr = np.array(thr_gev, float)
    out = []
    for j in range(allmax.shape[1]):
        if tests[j].get("heavier"):
            out.append({"used": False, "why": "Gumbel domain rejected (heavier tail)"})
            continue
        try:
            fit = _rice_fit(summ, allmax[:, j], j, lam, dt)
        except ModelError as exc:
            out.append({"used": False, "why": str(exc)})
            continue
        thr[j] = fit["level"]
        out.append({"used": True, **fit})
    return thr, out


def _rice_statement(names, rice) -> str:
    lines = ["Tail: Rice form nu(u) = exp(a - b u^2) fitted to the exact onset counts "
             "(eq. R)."]
    for nm, r in zip(names, rice):
        if r.get("used"):
            lines.append(f"{nm}: onsets {r['counts'][0]} .. {r['counts'][-1]} at levels "
                         f"{r['u_lo']:.4g} .. {r['u_hi']:.4g}; tail variance "
                         f"{r['tail_variance']:.4g}; threshold {r['level']:.4g}")
        else:
            lines.append(f"{nm}: Rice form not used ({r['why']}); the GEV level stands")
    return "\n" + "\n".join(lines)


def _shape_statement(names, tests, shape) -> str:
    if shape != "profile":
        return f"\nShape rule: {shape} ({'c = 0' if shape == 'gumbel' else 'L-moments'})."
    lines = ["Shape rule: Gumbel (c = 0) unless a profile-likelihood test rejects it towards "
             "a heavier tail (95 %)."]
    for nm, t in zip(names, tests):
        verdict = ("REJECTED: heavier tail than Gumbel, GEV at the bounded shape used -- the "
                   "residual is not a stationary Gaussian functional (check its conditioning)"
                   if t["heavier"] else "Gumbel kept")
        lines.append(f"{nm}: c_hat = {t['c_hat']:.3f}, deviance {t['deviance']:.2f} "
                     f"(p = {t['p_value']:.3g}): {verdict}")
    return "\n" + "\n".join(lines)


def _calibration_statement(names, thr, rate, k, p_w, n_win, window, hours, resolved, emp,
                           obs, upper, ci, n_runs, gev, cluster) -> str:
    lines = [
        f"Target: {rate:.3g} false alarm{'' if rate == 1 else 's'} per hour in total "
        f"({rate / k:.3g}/h per residual, "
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
