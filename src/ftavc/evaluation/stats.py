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
