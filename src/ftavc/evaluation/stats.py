"""Statistics of detection evidence: confidence intervals and extreme-value fits.

* :func:`wilson_interval` -- Wilson score interval of a binomial proportion (detection,
  isolation rates over runs).
* :func:`poisson_interval` / :func:`poisson_upper` -- exact (Garwood, chi-square) interval
  of a Poisson rate (false alarms per hour of fault-free operation).
* :func:`gev_fit_lmoments` / :func:`gev_isf` -- generalised extreme-value law of block
  maxima by L-moments (Hosking, Wallis & Wood, 1985), used by threshold calibration.
* :func:`ar1_upcrossing_probability` -- the analytic per-sample up-crossing probability of
  ``|x|`` for a unit-variance AR(1) sequence (a closed-form false-alarm rate to test the
  counting against).

Pure numpy/scipy; no other ftavc module is imported.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import special, stats

from ..exceptions import ModelError

__all__ = [
    "ar1_upcrossing_probability",
    "gev_fit_mle",
    "gev_shape_test",
    "gumbel_fit_mle",
    "gev_fit_lmoments",
    "gev_isf",
    "poisson_interval",
    "poisson_upper",
    "wilson_interval",
]


def _z(level: float) -> float:
    if not 0.0 < level < 1.0:
        raise ModelError(f"confidence level must be in (0, 1), got {level}")
    return float(stats.norm.ppf(0.5 + level / 2.0))


def wilson_interval(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a proportion ``k / n`` (two-sided, ``level``).

    ``(p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)`` with ``z`` the normal
    quantile. ``n = 0`` gives the uninformative ``(0, 1)``.
    """
    k, n = int(k), int(n)
    if n < 0 or not 0 <= k <= max(n, 0):
        raise ModelError(f"wilson_interval needs 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return (0.0, 1.0)
    z = _z(level)
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    lo = 0.0 if k == 0 else max(0.0, mid - half)  # exact endpoints, no round-off
    hi = 1.0 if k == n else min(1.0, mid + half)
    return (lo, hi)


def poisson_interval(count: int, exposure: float = 1.0,
                     level: float = 0.95) -> tuple[float, float]:
    """Exact (Garwood) two-sided interval of a Poisson rate after ``count`` events.

    ``[chi2_{a/2}(2n) / 2, chi2_{1-a/2}(2n + 2) / 2] / exposure`` with ``a = 1 - level``
    (lower bound 0 when ``count = 0``). ``exposure`` is the observation time (e.g. the
    fault-free hours), so the interval is of the rate per unit exposure.
    """
    n = int(count)
    if n < 0:
        raise ModelError(f"count must be >= 0, got {count}")
    if not exposure > 0:
        raise ModelError(f"exposure must be > 0, got {exposure}")
    _z(level)
    a = 1.0 - level
    lo = 0.0 if n == 0 else 0.5 * float(stats.chi2.ppf(a / 2, 2 * n))
    hi = 0.5 * float(stats.chi2.ppf(1 - a / 2, 2 * (n + 1)))
    return (lo / exposure, hi / exposure)


def poisson_upper(count: int, level: float = 0.95) -> float:
    """One-sided upper confidence limit of a Poisson mean after observing ``count``."""
    return 0.5 * float(stats.chi2.ppf(level, 2 * (int(count) + 1)))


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


# ----------------------------------------------------------- maximum-likelihood GEV
def _gev_nll(x: np.ndarray, c: float, loc: float, scale: float) -> float:
    """Negative log-likelihood of a GEV(c, loc, scale) sample (scipy's sign of ``c``)."""
    if scale <= 0:
        return math.inf
    z = (x - loc) / scale
    if abs(c) < 1e-9:
        return float(x.size * math.log(scale) + np.sum(z) + np.sum(np.exp(-z)))
    t = 1.0 - c * z
    if np.any(t <= 0):
        return math.inf
    lt = np.log(t)
    return float(x.size * math.log(scale) + (1.0 - 1.0 / c) * np.sum(lt)
                 + np.sum(np.exp(lt / c)))


def gumbel_fit_mle(x: np.ndarray) -> tuple[float, float, float]:
    """Gumbel (GEV with ``c = 0``) parameters ``(0, loc, scale)`` by maximum likelihood.

    The likelihood equations reduce to one equation in the scale (Coles 2001, sec. 3.3):
    ``scale = mean(x) - sum(x exp(-x/scale)) / sum(exp(-x/scale))``, solved by bracketing
    on standardised data; then ``loc = -scale ln(mean(exp(-x/scale)))``.
    """
    x = np.asarray(x, float).ravel()
    if x.size < 3 or np.ptp(x) == 0:
        raise ModelError(f"Gumbel fit needs at least 3 distinct maxima, got {x.size}")
    m, s = float(x.mean()), float(x.std())
    z = (x - m) / s

    def g(b: float) -> float:
        w = np.exp(-(z - z.min()) / b)  # shifted: no overflow; the ratio is unchanged
        return b - (z.mean() - float(np.sum(z * w) / np.sum(w)))

    from scipy.optimize import brentq

    lo, hi = 1e-3, 10.0
    while g(lo) > 0 and lo > 1e-8:
        lo /= 10
    b = brentq(g, lo, hi, xtol=1e-14, rtol=1e-12)
    zmin = z.min()
    loc_z = zmin - b * math.log(float(np.mean(np.exp(-(z - zmin) / b))))
    return 0.0, float(m + s * loc_z), float(s * b)


def gev_fit_mle(x: np.ndarray, c: float,
                start: tuple[float, float] | None = None) -> tuple[float, float, float, float]:
    """GEV ``(c, loc, scale)`` by maximum likelihood at a *fixed* shape ``c``, and the
    negative log-likelihood at the optimum (Nelder-Mead on ``(loc, ln scale)`` of
    standardised data, started from ``start`` = ``(loc, scale)`` or the Gumbel fit; the
    likelihood of :func:`scipy.stats.genextreme`)."""
    from scipy.optimize import minimize

    x = np.asarray(x, float).ravel()
    m, s = float(x.mean()), float(x.std())
    z = (x - m) / s
    if start is None:
        _, l0, s0 = gumbel_fit_mle(z)
    else:
        l0, s0 = (start[0] - m) / s, start[1] / s
    if abs(c) < 1e-9 and start is None:
        return 0.0, m + s * l0, s * s0, _gev_nll(z, 0.0, l0, s0) + x.size * math.log(s)
    # start inside the support 1 - c (z - loc) / scale > 0 for every sample
    if c > 0:
        s0 = max(s0, 1.01 * c * (z.max() - l0))
    elif c < 0:
        s0 = max(s0, 1.01 * -c * (l0 - z.min()))
    res = minimize(lambda p: _gev_nll(z, c, p[0], math.exp(p[1])), [l0, math.log(s0)],
                   method="Nelder-Mead", options={"xatol": 1e-6, "fatol": 1e-7,
                                                  "maxiter": 4000})
    loc, scale = float(res.x[0]), math.exp(float(res.x[1]))
    return float(c), m + s * loc, s * scale, float(res.fun) + x.size * math.log(s)


def gev_shape_test(x: np.ndarray, bounds: tuple[float, float] = (-0.25, 0.25),
                   level: float = 0.95, n_grid: int = 11,
                   alternative: str = "two-sided") -> dict:
    """Profile-likelihood test of the Gumbel hypothesis ``c = 0`` for block maxima ``x``.

    The profile negative log-likelihood ``nll(c) = min_{loc, scale} -ln L`` is evaluated on
    ``n_grid`` shapes in ``bounds`` (a bounded, flat shape prior: the maximum of a
    stationary Gaussian sequence, or of a smooth function of one with an exponential-type
    tail, lies in the Gumbel domain of attraction, and its finite-block shape is
    slightly *positive* in scipy's sign, so a strongly negative -- heavy-tailed -- shape
    from tens of maxima is sampling noise or a violated premise, not a tail). The
    deviance ``D = 2 (nll(0) - min_c nll(c))`` is compared with the chi-square(1)
    quantile at ``level`` (Coles 2001, sec. 2.6.6). ``alternative = "heavier"`` profiles
    only ``c in [bounds[0], 0]`` (half the work): the one-sided deviance is then a 50:50
    mixture of chi-square(0) and chi-square(1) under ``c = 0`` (Self & Liang 1987), so its
    critical value is the chi-square(1) quantile at ``2 level - 1``.

    Returns ``{"c_hat", "deviance", "critical", "p_value", "rejected", "heavier"}``
    (``heavier``: the rejection points to a heavier-than-Gumbel tail, ``c_hat < 0``).
    """
    if alternative not in ("two-sided", "heavier"):
        raise ModelError(f"alternative must be 'two-sided' or 'heavier', got {alternative!r}")
    x = np.asarray(x, float).ravel()
    grid = np.unique(np.r_[np.linspace(bounds[0], bounds[1], n_grid), 0.0])
    if alternative == "heavier":
        grid = grid[grid <= 0.0]
    nll = np.empty(grid.size)
    i0 = int(np.flatnonzero(grid == 0.0)[0])
    _, loc0, sc0 = gumbel_fit_mle(x)
    nll[i0] = gev_fit_mle(x, 0.0)[3]
    for side in (range(i0 + 1, grid.size), range(i0 - 1, -1, -1)):
        start = (loc0, sc0)  # warm start from the neighbouring shape
        for i in side:
            _, loc, sc, nll[i] = gev_fit_mle(x, float(grid[i]), start)
            start = (loc, sc)
    i = int(np.argmin(nll))
    dev = max(0.0, 2.0 * (float(nll[grid == 0.0][0]) - float(nll[i])))
    one = alternative == "heavier"
    crit = float(stats.chi2.ppf(2 * level - 1 if one else level, 1))
    rej = bool(dev > crit)
    pval = float(stats.chi2.sf(dev, 1)) * (0.5 if one and dev > 0 else 1.0)
    return {"c_hat": float(grid[i]), "deviance": dev, "critical": crit,
            "p_value": pval if dev > 0 or not one else 1.0, "rejected": rej,
            "heavier": bool(rej and grid[i] < 0)}
