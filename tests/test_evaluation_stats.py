"""Evidence statistics against independent references: Wilson and exact Poisson
intervals from their defining tests (scipy.stats), AR(1) up-crossing rates against the
closed form, the one-pass threshold sweep against a naive per-scale count, and a
sabotage check (a broken detector's interval excludes the claim)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import optimize, stats

from ftavc.evaluation import (
    ResidualSummary,
    ar1_upcrossing_probability,
    gev_fit_lmoments,
    poisson_interval,
    threshold_sweep,
    wilson_interval,
)
from ftavc.evaluation.campaign import check_campaign, evaluate_faulty_run, summarise_rows
from ftavc.exceptions import ModelError
from ftavc.simulation.detection import onsets


@pytest.mark.parametrize("k,n", [(0, 10), (3, 10), (10, 10), (47, 50), (500, 1000)])
def test_wilson_is_the_score_test_inversion(k, n):
    """Wilson's bounds are the p where the score statistic |p_hat - p| / sqrt(p(1-p)/n)
    equals z (found here by root finding, not by the closed form)."""
    z = stats.norm.ppf(0.975)
    ph = k / n

    def score(p):
        return abs(ph - p) / math.sqrt(p * (1 - p) / n) - z

    lo, hi = wilson_interval(k, n)
    ref_lo = 0.0 if k == 0 else optimize.brentq(score, 1e-12, ph - 1e-12 * (k == n))
    ref_hi = 1.0 if k == n else optimize.brentq(score, ph + 1e-12 * (k == 0), 1 - 1e-12)
    assert lo == pytest.approx(ref_lo, abs=1e-9)
    assert hi == pytest.approx(ref_hi, abs=1e-9)


def test_wilson_coverage_and_errors():
    rng = np.random.default_rng(0)
    n, p = 60, 0.9
    ks = rng.binomial(n, p, 4000)
    cover = np.mean([lo <= p <= hi for lo, hi in (wilson_interval(k, n) for k in ks)])
    assert 0.92 < cover < 0.98
    assert wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ModelError):
        wilson_interval(5, 3)


@pytest.mark.parametrize("n", [0, 1, 4, 30])
def test_exact_poisson_interval_defining_tails(n):
    """Garwood: P(X >= n | lo) = P(X <= n | hi) = 2.5 %; per unit exposure."""
    lo, hi = poisson_interval(n, exposure=2.0)
    assert stats.poisson.cdf(n, hi * 2.0) == pytest.approx(0.025, rel=1e-9)
    if n == 0:
        assert lo == 0.0
    else:
        assert stats.poisson.sf(n - 1, lo * 2.0) == pytest.approx(0.025, rel=1e-9)
    with pytest.raises(ModelError):
        poisson_interval(1, exposure=0.0)


def _ar1(phi, n, seed):
    from scipy.signal import lfilter

    e = np.random.default_rng(seed).standard_normal(n) * math.sqrt(1 - phi * phi)
    return lfilter([1.0], [1.0, -phi], e)


def test_ar1_upcrossing_rate_closed_form():
    """Onsets of |x| > c of a unit-variance AR(1) match the bivariate-normal rate."""
    phi, c, n = 0.8, 2.6, 1_000_000
    x = _ar1(phi, n, 1)
    count = int(onsets(np.abs(x) > c).sum())
    p = ar1_upcrossing_probability(phi, c)
    # independent check of the closed form itself: phi = 0 gives p0 (1 - p0)
    p0 = 2 * stats.norm.sf(c)
    assert ar1_upcrossing_probability(0.0, c) == pytest.approx(p0 * (1 - p0), rel=1e-6)
    lo, hi = poisson_interval(count, exposure=n, level=0.999)
    assert lo <= p <= hi, (count / n, p)


def _naive_counts(t, r, fa, c, n_hold):
    """Reference: one scale, plain loops (alarm = |r| > c held n_hold samples)."""
    N, k = r.shape
    alarm = np.zeros_like(fa)
    for j in range(k):
        run = 0
        for i in range(N):
            run = run + 1 if abs(r[i, j]) > c[j] else 0
            alarm[i, j] = run >= n_hold
    fa_count = np.zeros(k, int)
    det = np.zeros(k, int)
    for j in range(k):
        for i in range(N):
            on = alarm[i, j] and (i == 0 or not alarm[i - 1, j])
            if on and not fa[i].any():
                fa_count[j] += 1
        col = fa[:, j]
        i = 0
        while i < N:
            if col[i] and (i == 0 or not col[i - 1]):
                e = i
                while e < N and col[e]:
                    e += 1
                det[j] += bool(alarm[i:e, j].any())
                i = e
            else:
                i += 1
    return fa_count, det


def test_threshold_sweep_matches_naive_per_scale_counts():
    rng = np.random.default_rng(3)
    N = 3000
    t = np.arange(N) * 1e-3
    fa = np.zeros((N, 2), bool)
    fa[1000:1800, 0] = True
    fa[2200:, 1] = True
    r = 0.4 * _ar1(0.9, 2 * N, 4).reshape(N, 2) + 0.8 * fa
    base = np.array([0.9, 1.1])
    scales = np.array([0.3, 0.7, 1.0, 1.6])
    sw = threshold_sweep((t, r, fa), base, scales, min_duration=0.003)
    for i, s in enumerate(scales):
        ref_fa, ref_det = _naive_counts(t, r, fa, base * s, 3)
        assert sw.false_alarms[:, i].tolist() == ref_fa.tolist()
        assert sw.n_detected[:, i].tolist() == ref_det.tolist()
    assert rng is not None


def test_residual_summary_counts_are_exact_above_floor():
    x = np.abs(_ar1(0.95, 40_000, 5))[:, None]
    s = ResidualSummary.from_residuals(x, 1e-3, 1.0)
    for level in (s.floor[0], s.floor[0] * 1.1, 3.0):
        assert s.onset_count(level, 0) == int(onsets(x[:, 0] > level).sum())
    assert s.maxima.shape == (40, 1)


def test_gev_fit_recovers_parameters():
    c, loc, scale = 0.1, 2.0, 0.5
    x = stats.genextreme.rvs(c, loc, scale, size=20_000, random_state=7)
    cc, ll, ss = gev_fit_lmoments(x)
    assert cc == pytest.approx(c, abs=0.03)
    assert ll == pytest.approx(loc, abs=0.02)
    assert ss == pytest.approx(scale, abs=0.02)


def _decision_run(seed, leak):
    """A synthetic faulty run: u1 fails at 0.5 s; the decision = residual over 0.5."""
    rng = np.random.default_rng(seed)
    N = 2000
    t = np.arange(N) * 1e-3
    fa = np.zeros((N, 1), bool)
    fa[500:, 0] = True
    r = 0.1 * rng.standard_normal((N, 1)) + leak * fa
    mode = np.maximum.accumulate((np.abs(r[:, 0]) > 0.5).astype(np.int64))
    return {"t": t, "mode": mode, "mode_codes": [0, 1], "mode_names": ["none", "u1"],
            "fault_active": fa, "fault_names": ["u1"], "fault_bits": [0], "residual": r,
            "threshold": [0.5], "bounded": True}


def test_sabotage_broken_detector_fails_the_isolation_claim():
    """A sound detector's Wilson lower bound clears 0.8; a broken one (the fault leaks
    into the residual at 15 %) has an interval that excludes the claim."""
    checks = [{"metric": "faults.u1.isolation_rate_ci.0", "op": ">=", "value": 0.8}]
    out = {}
    for name, leak in (("good", 1.0), ("broken", 0.15)):
        rows = [evaluate_faulty_run(_decision_run(s, leak), [1.0]) for s in range(60)]
        camp = summarise_rows(rows, ["u1"], calibration_runs=0, target=1.0,
                              thresholds=[0.5], workers=1, seed=0)
        out[name] = (camp, check_campaign(checks, camp)[0]["passed"])
    assert out["good"][1] is True
    assert out["broken"][1] is False
    assert out["broken"][0]["faults"]["u1"]["isolation_rate_ci"][1] < 0.8


def test_maximum_likelihood_gev_against_scipy():
    """Gumbel and fixed-shape GEV maximum likelihood against scipy.stats' own fits (an
    independent optimiser of the same likelihood), and the profile-likelihood shape test
    against its chi-square calibration: under c = 0 it rejects in about 5 % of samples,
    and it rejects a clearly heavy tail (c = -0.2, 500 maxima) every time."""
    from ftavc.evaluation.stats import gev_fit_mle, gev_shape_test, gumbel_fit_mle

    x = stats.gumbel_r.rvs(3.0, 2.0, size=400, random_state=1)
    _, loc, scale = gumbel_fit_mle(x)
    ref = stats.gumbel_r.fit(x)
    assert loc == pytest.approx(ref[0], rel=1e-8) and scale == pytest.approx(ref[1], rel=1e-8)
    y = stats.genextreme.rvs(-0.2, 3.0, 2.0, size=400, random_state=2)
    c, loc, scale, nll = gev_fit_mle(y, -0.2)
    ref = stats.genextreme.fit(y, f0=-0.2)
    assert nll <= stats.genextreme.nnlf(ref, y) + 1e-6
    assert loc == pytest.approx(ref[1], rel=1e-4) and scale == pytest.approx(ref[2], rel=1e-4)
    rng = np.random.default_rng(5)
    rej = [gev_shape_test(stats.gumbel_r.rvs(size=200, random_state=rng),
                          alternative="heavier")["rejected"] for _ in range(60)]
    assert np.mean(rej) <= 0.15  # nominal 5 %; binomial(60, 0.05) exceeds 9 with p < 0.001
    heavy = [gev_shape_test(stats.genextreme.rvs(-0.2, size=500, random_state=rng),
                            alternative="heavier")["heavier"] for _ in range(5)]
    assert all(heavy)
