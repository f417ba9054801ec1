"""Detection performance over many runs; thresholds from a false-alarm target.

Generic over any residual source: a run is ``(t, residuals, fault_active)`` with
``residuals`` of shape ``(N, k)`` (one column per monitored fault, as the ``f1..fk``
outputs of every ``monitor`` in :mod:`ftavc.fdi`) and ``fault_active`` a boolean
``(N, k)`` array (which faults are present at each sample). A *simulate* callable
``simulate(seed) -> (t, residuals, fault_active)`` plugs in the simulator (issue 6) or
the studies (issue 9); :func:`monte_carlo` runs it over seeds.

* :func:`calibrate_thresholds` - per-residual thresholds from fault-free runs for a
  false-alarm rate per hour (or a false-alarm probability over a horizon). The
  per-window maxima of ``|r_j|`` are fitted with a generalised extreme-value (GEV)
  distribution by L-moments (Hosking, 1985: fast and reliable for tens of maxima);
  the threshold is the GEV quantile for the per-window exceedance probability that the
  target implies. The empirical quantile of the maxima is reported as a check when the
  data resolve it, the observed alarm rate at the threshold with a Poisson upper
  confidence bound, and a bootstrap interval over runs of the threshold itself.
* :func:`detection_performance` - probability of detection, correct-isolation rate,
  detection-delay distribution (median, 95th percentile), false alarms per hour (with
  confidence bounds), cross-alarms.
* :func:`roc_curve` / :func:`plot_roc` - detection probability against false alarms per
  hour as the thresholds are scaled.

Definitions (used throughout)
-----------------------------
alarm ``j``
    ``|r_j| > c_j`` held for ``min_duration`` seconds (``0``: a single sample).
false alarm
    the onset of an alarm at a sample where *no* fault is active and at least ``guard``
    seconds after the last fault ended (and after ``settle`` seconds of the run).
detection of a fault event ``j``
    the first sample in ``[onset, end)`` (or ``onset + max_delay``) with alarm ``j`` on;
    the delay is measured from the fault onset.
correct isolation of an event ``j``
    detected, and no alarm of a residual whose fault is inactive between the onset and
    ``isolation_window`` seconds after the detection.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import special, stats

from .._validation import check_positive
from ..exceptions import ModelError

__all__ = [
    "DetectionPerformance",
    "ROCCurve",
    "Run",
    "ThresholdCalibration",
    "alarm_onsets",
    "ar1_upcrossing_probability",
    "calibrate_thresholds",
    "detection_performance",
    "gev_fit_lmoments",
    "gev_isf",
    "monte_carlo",
    "plot_roc",
    "roc_curve",
]

HOUR = 3600.0


# --------------------------------------------------------------------------- runs
@dataclass
class Run:
    """One simulated or recorded run: ``t (N,)``, ``residuals (N, k)``, ``fault_active (N, k)``."""

    t: np.ndarray
    residuals: np.ndarray
    fault_active: np.ndarray
    seed: int | None = None

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])


def _as_run(obj: Any, k: int | None = None, seed: int | None = None) -> Run:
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
    return [_as_run(simulate(int(s)), seed=int(s)) for s in seq]


def _runs(runs: Any, seeds: Iterable[int] | int | None) -> list[Run]:
    if callable(runs):
        if seeds is None:
            raise ModelError("seeds is required when runs is a simulate(seed) callable")
        return monte_carlo(runs, seeds)
    out = [_as_run(r) for r in runs]
    if not out:
        raise ModelError("no runs given")
    k = out[0].residuals.shape[1]
    for r in out:
        if r.residuals.shape[1] != k:
            raise ModelError("all runs must have the same number of residuals")
    return out


# --------------------------------------------------------------------------- statistics
def gev_fit_lmoments(x: np.ndarray) -> tuple[float, float, float]:
    """GEV parameters ``(c, loc, scale)`` by L-moments (Hosking, Wallis & Wood, 1985).

    ``c`` follows scipy's :data:`scipy.stats.genextreme` convention (``c > 0``: bounded
    upper tail; ``c = 0``: Gumbel). Needs at least 3 distinct values.
    """
    x = np.sort(np.asarray(x, float).ravel())
    n = x.size
    if n < 3 or np.ptp(x) == 0:
        raise ModelError(f"GEV fit needs at least 3 distinct maxima, got {n}")
    i = np.arange(n)
    b0 = x.mean()
    b1 = np.sum(i / (n - 1) * x) / n
    b2 = np.sum(i * (i - 1) / ((n - 1) * (n - 2)) * x) / n
    l1, l2, l3 = b0, 2 * b1 - b0, 6 * b2 - 6 * b1 + b0
    t3 = l3 / l2
    z = 2.0 / (3.0 + t3) - math.log(2) / math.log(3)
    c = 7.8590 * z + 2.9554 * z * z
    if abs(c) < 1e-6:
        scale = l2 / math.log(2)
        loc = l1 - np.euler_gamma * scale
        return 0.0, float(loc), float(scale)
    g = special.gamma(1 + c)
    scale = l2 * c / ((1 - 2.0 ** (-c)) * g)
    loc = l1 - scale * (1 - g) / c
    return float(c), float(loc), float(scale)


def gev_isf(p: float | np.ndarray, c: float, loc: float, scale: float) -> np.ndarray:
    """Level exceeded with probability ``p`` by a GEV(``c``, ``loc``, ``scale``) maximum."""
    p = np.asarray(p, float)
    y = -np.log1p(-p)  # -ln F
    if abs(c) < 1e-9:
        return loc - scale * np.log(y)
    return loc + scale / c * (1 - y**c)


def _poisson_upper(n: int, level: float = 0.95) -> float:
    """One-sided upper confidence limit of a Poisson mean after observing ``n``."""
    return 0.5 * float(stats.chi2.ppf(level, 2 * (n + 1)))


def _wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, mid - half), min(1.0, mid + half))


def ar1_upcrossing_probability(phi: float, level: float) -> float:
    """Per-sample probability that ``|x|`` enters ``(level, inf)`` for a unit-variance AR(1).

    ``x_n = phi x_{n-1} + sqrt(1 - phi^2) e_n``: ``P(|x_{n-1}| <= c, |x_n| > c)`` from
    the bivariate normal with correlation ``phi`` (the analytic false-alarm rate of a
    threshold ``c`` with ``min_duration = 0``).
    """
    c = float(level)
    cov = [[1.0, phi], [phi, 1.0]]
    F = stats.multivariate_normal(mean=[0, 0], cov=cov).cdf
    box = F([c, c]) - F([-c, c]) - F([c, -c]) + F([-c, -c])
    inside = stats.norm.cdf(c) - stats.norm.cdf(-c)
    return float(inside - box)


# --------------------------------------------------------------------------- alarms
def _alarm(r: np.ndarray, c: np.ndarray, n_hold: int) -> np.ndarray:
    """Boolean alarm state ``(N, k)``: ``|r| > c`` held for ``n_hold`` samples."""
    above = np.abs(r) > c[None, :]
    if n_hold <= 1:
        return above
    # run length of consecutive True up to each sample
    out = np.zeros_like(above)
    for j in range(above.shape[1]):
        a = above[:, j].astype(np.int64)
        cs = np.cumsum(a)
        reset = np.where(a == 0, cs, 0)
        run = cs - np.maximum.accumulate(reset)
        out[:, j] = run >= n_hold
    return out


def alarm_onsets(alarm: np.ndarray) -> np.ndarray:
    """Boolean ``(N, k)``: samples where an alarm switches on (sample 0 counts if on)."""
    a = np.asarray(alarm, bool)
    prev = np.vstack([np.zeros((1, a.shape[1]), bool), a[:-1]])
    return a & ~prev


def _fault_free_mask(fa: np.ndarray, dt: float, guard: float, settle: float) -> np.ndarray:
    any_f = fa.any(axis=1)
    ok = ~any_f
    n_guard = int(round(guard / dt))
    if n_guard > 0 and any_f.any():
        last = np.where(any_f, np.arange(any_f.size), -10**12)
        last = np.maximum.accumulate(last)
        ok &= (np.arange(any_f.size) - last) > n_guard
    n_settle = int(round(settle / dt))
    ok[:n_settle] = False
    return ok


# --------------------------------------------------------------------------- calibration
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
        Residuals of fault-free runs (only the residuals are used).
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
    arrays, dt = _nominal_arrays(nominal_residuals, dt, seeds)
    check_positive(dt, "dt")
    check_positive(window, "window")
    k = arrays[0].shape[1]
    names = list(fault_names) if fault_names is not None else [f"f{j + 1}" for j in range(k)]
    if len(names) != k:
        raise ModelError(f"fault_names must have {k} entries")
    n_settle = int(round(settle / dt))
    arrays = [a[n_settle:] for a in arrays]
    w = int(round(window / dt))
    if w < 1:
        raise ModelError(f"window {window} s is shorter than one sample ({dt} s)")
    blocks_per_run = [a.shape[0] // w for a in arrays]
    if sum(blocks_per_run) < 5:
        raise ModelError(
            f"only {sum(blocks_per_run)} windows of {window} s in the nominal data: need >= 5 "
            "(use longer/more runs or a shorter window)"
        )
    run_len = float(np.mean([a.shape[0] for a in arrays])) * dt
    # per-residual per-window exceedance probability
    if false_alarm_rate_per_hour is not None:
        check_positive(false_alarm_rate_per_hour, "false_alarm_rate_per_hour")
        rate = float(false_alarm_rate_per_hour)
        p_w = -math.expm1(-rate / k * window / HOUR)
        target_rate = rate
    else:
        P = float(false_alarm_probability)  # type: ignore[arg-type]
        if not 0 < P < 1:
            raise ModelError(f"false_alarm_probability must be in (0, 1), got {P}")
        H = run_len if horizon is None else float(horizon)
        check_positive(H, "horizon")
        per_res = -math.expm1(math.log1p(-P) / k)
        p_w = -math.expm1(math.log1p(-per_res) * window / H)
        target_rate = -math.log1p(-P) / H * HOUR
    # block maxima, grouped by run (for the bootstrap)
    maxima = [np.abs(a[: nb * w]).reshape(nb, w, k).max(axis=1) for a, nb in
              zip(arrays, blocks_per_run) if nb > 0]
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
    gev = []
    thr = np.empty(k)
    cluster = np.ones(k)
    p_j = np.full(k, p_w)
    for j in range(k):
        par = gev_fit_lmoments(allmax[:, j])
        gev.append(par)
        c0 = float(gev_isf(p_w, *par)) if method == "gev" else float(emp[j])
        # alarms are onsets, and one exceeded window may hold several (a cluster): measure
        # the onsets per exceeded window at the highest level with >= 10 exceeded windows
        # (or at c0 if lower) and lower the per-window probability accordingly.
        top = np.sort(allmax[:, j])
        level = min(c0, float(top[-min(10, top.size)]) - 1e-12 * abs(top[-1]))
        n_ex = int(np.sum(allmax[:, j] > level))
        n_on = sum(int(alarm_onsets(np.abs(a[:, j:j + 1]) > level).sum()) for a in arrays)
        cluster[j] = max(1.0, n_on / n_ex) if n_ex else 1.0
        p_j[j] = p_w / cluster[j]
        if method == "gev":
            thr[j] = float(gev_isf(p_j[j], *par))
        else:
            thr[j] = float(np.quantile(allmax[:, j], 1 - p_j[j]))
    pot_info: dict[str, Any] = {}
    if method == "pot":
        thr_gev = thr.copy()
        hours_run = [a.shape[0] * dt / HOUR for a in arrays]
        lam_j = target_rate / k
        pot_par = []
        for j in range(k):
            u0 = float(np.quantile(np.concatenate([np.abs(a[:, j]) for a in arrays]),
                                   pot_quantile))
            peaks = [_episode_peaks(np.abs(a[:, j]), u0) for a in arrays]
            thr[j], par = _pot_level(peaks, hours_run, u0, lam_j)
            pot_par.append(par)
        pot_info = {"pot": pot_par, "gev_thresholds": thr_gev}
    # bootstrap over runs
    ci = np.full((k, 2), np.nan)
    if n_bootstrap > 0 and len(maxima) >= 3 and method == "pot":
        rng = np.random.default_rng(seed)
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
        ci = np.nanpercentile(boot, [2.5, 97.5], axis=0).T
    if n_bootstrap > 0 and len(maxima) >= 3 and method == "gev":
        rng = np.random.default_rng(seed)
        boot = np.empty((n_bootstrap, k))
        for b in range(n_bootstrap):
            pick = rng.integers(0, len(maxima), len(maxima))
            mx = np.vstack([maxima[i] for i in pick])
            for j in range(k):
                try:
                    boot[b, j] = gev_isf(p_j[j], *gev_fit_lmoments(mx[:, j]))
                except ModelError:
                    boot[b, j] = np.nan
        ci = np.nanpercentile(boot, [2.5, 97.5], axis=0).T
    # observed alarms at the thresholds in the nominal data
    hours = sum(a.shape[0] for a in arrays) * dt / HOUR
    obs = np.zeros(k, int)
    for a in arrays:
        obs += alarm_onsets(np.abs(a) > thr[None, :]).sum(axis=0)
    obs_rate = obs / hours
    upper = np.array([_poisson_upper(int(o)) for o in obs]) / hours
    stmt = _calibration_statement(names, thr, target_rate, k, p_w, n_win, window, hours,
                                  resolved, emp, obs, upper, ci, len(arrays), gev, cluster)
    if method == "pot":
        stmt += "\nMethod: peaks over threshold (thresholds above are the POT levels; GEV " \
            "values in info['gev_thresholds']):"
        for j, nm in enumerate(names):
            par = pot_info["pot"][j]
            stmt += (f"\n{nm}: u0 = {par['u0']:.4g}, {par['episodes']} excursions "
                     f"({par['rate_u0_per_hour']:.3g}/h), GPD c = {par['shape_c']:.3f}, "
                     f"scale {par['scale']:.4g}; GEV level {pot_info['gev_thresholds'][j]:.4g}")
    return ThresholdCalibration(
        thresholds=thr, fault_names=names, method=method, target_rate_per_hour=target_rate,
        window=float(window), window_probability=float(p_w), n_runs=len(arrays),
        n_windows=int(n_win), hours=float(hours), gev=gev, empirical_quantile=emp,
        resolved=bool(resolved), observed_alarms=obs, observed_rate_per_hour=obs_rate,
        rate_upper_95_per_hour=upper, threshold_ci=ci, statement=stmt,
        info={"dt": dt, "settle": settle, "split": split, "cluster_size": cluster, **pot_info,
              "window_probability_per_residual": p_j},
    )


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


def _nominal_arrays(data: Any, dt: float | None, seeds) -> tuple[list[np.ndarray], float]:
    if callable(data):
        runs = _runs(data, seeds)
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
            runs = [_as_run(x) for x in items]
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


# --------------------------------------------------------------------------- performance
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
        return [_wilson(int(d), int(n)) for d, n in zip(self.n_detected, self.n_events)]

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
        return _poisson_upper(int(self.false_alarms.sum())) / self.fault_free_hours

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
    rl = _runs(runs, seeds)
    k = rl[0].residuals.shape[1]
    if isinstance(thresholds, ThresholdCalibration):
        names = thresholds.fault_names
        c = np.asarray(thresholds.thresholds, float)
    else:
        c = np.broadcast_to(np.asarray(thresholds, float), (k,)).astype(float)
        names = [f"f{j + 1}" for j in range(k)]
    if fault_names is not None:
        names = list(fault_names)
    if c.shape != (k,) or np.any(~np.isfinite(c)) or np.any(c <= 0):
        raise ModelError(f"thresholds must be {k} positive numbers, got {c}")
    n_events = np.zeros(k, int)
    n_det = np.zeros(k, int)
    n_iso = np.zeros(k, int)
    delays: list[list[float]] = [[] for _ in range(k)]
    fa = np.zeros(k, int)
    cross = np.zeros(k, int)
    free_samples = 0
    dt0 = rl[0].dt
    for run in rl:
        dt = run.dt
        n_hold = max(1, int(round(min_duration / dt)))
        alarm = _alarm(run.residuals, c, n_hold)
        on = alarm_onsets(alarm)
        fact = run.fault_active
        free = _fault_free_mask(fact, dt, guard, settle)
        free_samples += int(free.sum())
        fa += (on & free[:, None]).sum(axis=0)
        # cross alarms: onsets on a residual whose fault is inactive while another is active
        cross += (on & ~fact & fact.any(axis=1)[:, None]).sum(axis=0)
        N = run.t.size
        wrong = alarm & ~fact  # alarm on a residual whose fault is not active
        n_iso_w = int(round(isolation_window / dt))
        for j in range(k):
            f = fact[:, j]
            starts = np.flatnonzero(f & ~np.concatenate([[False], f[:-1]]))
            ends = np.flatnonzero(f & ~np.concatenate([f[1:], [False]])) + 1
            for s0, e0 in zip(starts, ends):
                n_events[j] += 1
                e1 = e0 if max_delay is None else min(e0, s0 + int(round(max_delay / dt)) + 1)
                hit = np.flatnonzero(alarm[s0:e1, j])
                if hit.size == 0:
                    continue
                kd = s0 + int(hit[0])
                n_det[j] += 1
                delays[j].append((kd - s0) * dt)
                stop = min(N, kd + n_iso_w + 1)
                if not wrong[s0:stop].any():
                    n_iso[j] += 1
    return DetectionPerformance(
        fault_names=names, thresholds=c.copy(), n_runs=len(rl), n_events=n_events,
        n_detected=n_det, n_isolated=n_iso, delays=[np.asarray(d) for d in delays],
        false_alarms=fa, fault_free_hours=free_samples * dt0 / HOUR, cross_alarms=cross,
        info={"min_duration": min_duration, "max_delay": max_delay,
              "isolation_window": isolation_window, "guard": guard, "settle": settle},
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
    ``kwargs`` go to :func:`detection_performance`.
    """
    rl = _runs(runs, seeds)
    nl = _runs(nominal_runs, None) if nominal_runs is not None else []
    base = thresholds.thresholds if isinstance(thresholds, ThresholdCalibration) else thresholds
    k = rl[0].residuals.shape[1]
    base = np.broadcast_to(np.asarray(base, float), (k,)).astype(float)
    sc = np.geomspace(0.25, 4.0, 25) if scales is None else np.asarray(scales, float)
    if sc.ndim != 1 or np.any(sc <= 0):
        raise ModelError("scales must be a 1-D array of positive numbers")
    pd, far, up, iso, med = [], [], [], [], []
    hours = 0.0
    for s in sc:
        perf = detection_performance(rl + nl, base * s, **kwargs)
        pd.append(perf.pd_overall)
        far.append(perf.false_alarms_per_hour)
        up.append(perf.false_alarm_upper_95_per_hour)
        iso.append(perf.isolation_overall)
        d = np.concatenate(perf.delays) if any(x.size for x in perf.delays) else np.zeros(0)
        med.append(float(np.median(d)) if d.size else np.nan)
        hours = perf.fault_free_hours
    return ROCCurve(sc, np.outer(sc, base), np.array(pd), np.array(far), np.array(up),
                    np.array(iso), np.array(med), hours)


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
