"""Threshold calibration against closed forms: the tail model must not depend on luck.

Residuals with a known false-alarm rate: unit-variance stationary Gaussian sequences
(AR(1), and an AR(2) resonance -- a lightly damped mode driven by white noise). For any
stationary Gaussian sequence the per-sample probability that ``|x|`` enters ``(u, inf)``
depends only on the lag-1 correlation ``rho_1``
(:func:`ftavc.evaluation.stats.ar1_upcrossing_probability`, a bivariate-normal
integral; its continuous-time limit is the Rice rate), so the true alarm-onset rate of
any threshold is known exactly. Checked over many seeds:

* thresholds from 8 and from 50 calibration runs (independent data) agree within 20 %
  in at least 85 % of the seeds, and the median true rate is on target (within a factor
  2.5 for 50 runs, 4 for 8 runs: at 5 sigma a 5 % threshold error is a factor ~3 in
  rate);
* the same with independent runs: the alarm onsets counted on fresh records at the
  calibrated thresholds agree with the closed form (Poisson interval) and with the target;
* sabotage: the former free-shape GEV fit (L-moments) on the same data fails the
  agreement check; a Gumbel law on the plain maxima is grossly conservative; a
  non-stationary residual (random scale per run, as a drifting marginal filter mode
  gives) is flagged by the profile-likelihood test of the Gumbel premise.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from ftavc.evaluation import calibrate_thresholds
from ftavc.evaluation.stats import ar1_upcrossing_probability, gev_shape_test

DT = 1e-3
N = 1000  # 1-s runs, ten 0.1-s windows each
TARGET = 1.0  # false alarms per hour


def _ar1(rng, n_runs, phi=0.9, n=N):
    x0 = rng.standard_normal(n_runs)
    e = rng.standard_normal((n_runs, n)) * np.sqrt(1 - phi**2)
    return lfilter([1.0], [1.0, -phi], e, axis=1, zi=(phi * x0)[:, None])[0], phi


def _ar2(rng, n_runs, r=0.98, f=20.0, n=N):
    th = 2 * np.pi * f * DT
    a1, a2 = 2 * r * np.cos(th), -r * r
    g0 = (1 - a2) / ((1 + a2) * ((1 - a2) ** 2 - a1**2))  # closed-form variance
    e = rng.standard_normal((n_runs, n + 2000))
    x = lfilter([1.0], [1.0, -a1, -a2], e, axis=1)[:, 2000:] / np.sqrt(g0)
    return x, a1 / (1 - a2)  # lag-1 correlation of an AR(2)


def _true_rate(u, rho):
    """Exact alarm onsets per hour of ``|x| > u`` (no debounce)."""
    return ar1_upcrossing_probability(rho, u) / DT * 3600.0


def _threshold(runs, **kw):
    kw.setdefault("false_alarm_rate_per_hour", TARGET)
    return float(calibrate_thresholds(list(runs[:, :, None]), DT, window=0.1, n_bootstrap=0,
                                      **kw).thresholds[0])


def _campaign(process, seeds, **kw):
    out = []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        a8, rho = process(rng, 8)
        a50, _ = process(rng, 50)
        t8, t50 = _threshold(a8, **kw), _threshold(a50, **kw)
        out.append((t8, t50, _true_rate(t8, rho), _true_rate(t50, rho)))
    return np.array(out)


def _agree(v):
    ratio = v[:, 0] / v[:, 1]
    return float(np.mean(np.abs(np.log(ratio)) < np.log(1.2))), float(np.median(ratio))


@pytest.mark.parametrize("process", [_ar1, _ar2], ids=["ar1", "ar2-resonance"])
def test_rice_thresholds_agree_and_meet_the_target(process):
    v = _campaign(process, range(30))
    frac, med = _agree(v)
    assert frac >= 0.85, f"8- vs 50-run thresholds within 20 % in only {frac:.0%} of seeds"
    assert 0.9 <= med <= 1.1
    r8, r50 = np.median(v[:, 2]), np.median(v[:, 3])
    assert TARGET / 2.5 <= r50 <= 2.5 * TARGET, f"median true rate (50 runs) {r50:.3g}/h"
    assert TARGET / 4 <= r8 <= 4 * TARGET, f"median true rate (8 runs) {r8:.3g}/h"


def test_free_shape_fails_the_agreement_check():
    """Sabotage: the former rule (GEV, shape free by L-moments) on the same data."""
    v = _campaign(_ar1, range(30), method="gev", shape="free")
    frac, _ = _agree(v)
    assert frac < 0.85, f"the free-shape fit agreed in {frac:.0%} of seeds"


def test_plain_gumbel_is_grossly_conservative():
    """A Gumbel law on the plain maxima ``M`` extrapolated from 80-500 windows: the
    threshold of a Gaussian residual is far too high (rate < 1 % of the target)."""
    v = _campaign(_ar1, range(10), method="gev", shape="gumbel")
    assert np.median(v[:, 3]) < 0.01 * TARGET
    rice = _campaign(_ar1, range(10))
    assert np.median(v[:, 1] / rice[:, 1]) > 1.2


def test_independent_runs_confirm_the_rate():
    """Onsets counted on fresh records at thresholds calibrated from 8 runs (36/h, i.e.
    12x beyond the 80 calibration windows) against the closed form and the target."""
    from ftavc.evaluation.stats import poisson_interval

    target = 36.0
    count, expect = 0, 0.0
    hours = 0.0
    for seed in range(10):
        rng = np.random.default_rng(1000 + seed)
        a8, rho = _ar1(rng, 8)
        u = _threshold(a8, false_alarm_rate_per_hour=target)
        x, _ = _ar1(rng, 1, n=720_000)  # 0.2 h of fresh data
        a = np.abs(x[0])
        count += int(np.count_nonzero((a[1:] > u) & (a[:-1] <= u)))
        expect += _true_rate(u, rho) * 0.2
        hours += 0.2
    lo, hi = poisson_interval(count, hours)
    assert lo * hours <= expect <= hi * hours, (count, expect)  # closed form holds
    assert target / 2.5 <= count / hours <= 2.5 * target, count / hours


def test_profile_test_flags_a_non_stationary_residual():
    """Sabotage of the premise: each run's residual has its own scale (log-normal, like a
    slow random walk left in the residual); the block maxima pool into a heavier-than-
    Gumbel tail, which the one-sided profile-likelihood test rejects; the calibration
    then says so and does not use the Rice form."""
    rng = np.random.default_rng(7)
    x, _ = _ar1(rng, 50)
    x *= np.exp(0.5 * rng.standard_normal(50))[:, None]
    cal = calibrate_thresholds(list(x[:, :, None]), DT, false_alarm_rate_per_hour=TARGET,
                               window=0.1, n_bootstrap=0)
    assert cal.info["gumbel_rejected"] == [True]
    assert not cal.info["rice"][0]["used"]
    assert "REJECTED" in cal.statement
    clean, _ = _ar1(rng, 50)
    assert not gev_shape_test(np.abs(clean).reshape(500, 100).max(axis=1),
                              alternative="heavier")["rejected"]
