"""Detection-performance tools on signals with known statistics."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as ss
from scipy import stats

from ftavc.evaluation import (
    ThresholdCalibration,
    alarm_onsets,
    ar1_upcrossing_probability,
    calibrate_thresholds,
    detection_performance,
    gev_fit_lmoments,
    gev_isf,
    monte_carlo,
    plot_roc,
    roc_curve,
)
from ftavc.exceptions import ModelError

PHI = 0.95
DT = 1e-3


def ar1(seed: int, n: int, k: int = 2) -> np.ndarray:
    """Stationary unit-variance Gaussian AR(1) columns."""
    rng = np.random.default_rng(seed)
    e = rng.standard_normal((n, k)) * np.sqrt(1 - PHI**2)
    x0 = rng.standard_normal(k)
    zi = (PHI * x0)[None, :]
    return ss.lfilter([1.0], [1.0, -PHI], e, axis=0, zi=zi)[0]


@pytest.fixture(scope="module")
def nominal():
    return [ar1(s, 60_000) for s in range(20)]  # 20 runs x 60 s


def test_gev_lmoments_recovers_parameters():
    c, loc, scale = 0.1, 2.0, 0.5
    x = stats.genextreme.rvs(c, loc, scale, size=4000, random_state=3)
    ch, lh, sh = gev_fit_lmoments(x)
    assert abs(ch - c) < 0.04 and abs(lh - loc) < 0.03 and abs(sh - scale) < 0.03
    p = 1e-3
    assert gev_isf(p, c, loc, scale) == pytest.approx(stats.genextreme.isf(p, c, loc, scale))
    assert gev_isf(p, 0.0, loc, scale) == pytest.approx(stats.gumbel_r.isf(p, loc, scale))


def test_ar1_upcrossing_formula_matches_simulation():
    x = ar1(99, 400_000, 1)
    c = 2.5
    emp = alarm_onsets(np.abs(x) > c).sum() / x.shape[0]
    ana = ar1_upcrossing_probability(PHI, c)
    sd = np.sqrt(ana * x.shape[0]) / x.shape[0] * 2.0  # clustered: ~2x Poisson spread
    assert abs(emp - ana) < 4 * sd


@pytest.mark.parametrize("rate", [360.0, 36.0])
def test_calibrated_threshold_meets_rate_analytically(nominal, rate):
    cal = calibrate_thresholds(nominal, DT, false_alarm_rate_per_hour=rate, window=1.0,
                               n_bootstrap=40)
    assert isinstance(cal, ThresholdCalibration)
    # analytic alarm rate of the chosen thresholds (all residuals together)
    ana = sum(ar1_upcrossing_probability(PHI, c) for c in cal.thresholds) / DT * 3600
    assert rate / 1.6 < ana < rate * 1.6
    # both residuals have the same law: thresholds agree within their bootstrap spread
    assert abs(cal.thresholds[0] - cal.thresholds[1]) < 0.25
    assert np.all(cal.threshold_ci[:, 0] < cal.thresholds)
    assert np.all(cal.thresholds < cal.threshold_ci[:, 1])
    assert np.all(cal.info["cluster_size"] >= 1.0)
    if rate == 360.0:
        assert cal.resolved
        np.testing.assert_allclose(cal.empirical_quantile, cal.thresholds, atol=0.25)
        assert "resolve the target" in cal.statement
    else:
        assert not cal.resolved and np.all(np.isnan(cal.empirical_quantile))
        assert "do NOT resolve" in cal.statement and "extrapolation" in cal.statement


def test_calibration_probability_target_and_errors(nominal):
    # P(false alarm in a 60-s run) = 0.1 -> rate = -ln(0.9)/60 s
    cal = calibrate_thresholds(nominal, DT, false_alarm_probability=0.1, n_bootstrap=0)
    assert cal.target_rate_per_hour == pytest.approx(-np.log(0.9) / 60 * 3600)
    ref = calibrate_thresholds(nominal, DT, false_alarm_rate_per_hour=cal.target_rate_per_hour,
                               n_bootstrap=0)
    np.testing.assert_allclose(cal.thresholds, ref.thresholds)
    emp = calibrate_thresholds(nominal, DT, false_alarm_rate_per_hour=360.0, method="empirical",
                               n_bootstrap=0)
    gev = calibrate_thresholds(nominal, DT, false_alarm_rate_per_hour=360.0, n_bootstrap=0)
    np.testing.assert_allclose(emp.thresholds, gev.thresholds, atol=0.15)
    assert np.all(ref.thresholds > gev.thresholds + 0.5)  # 6.3/h needs a higher level
    with pytest.raises(ModelError, match="exactly one"):
        calibrate_thresholds(nominal, DT)
    with pytest.raises(ModelError, match="empirical quantile needs"):
        calibrate_thresholds(nominal, DT, false_alarm_rate_per_hour=0.1, method="empirical")
    with pytest.raises(ModelError, match="dt is required"):
        calibrate_thresholds(nominal, false_alarm_rate_per_hour=1.0)
    with pytest.raises(ModelError, match="windows"):
        calibrate_thresholds([np.zeros((100, 1))], DT, false_alarm_rate_per_hour=1.0)


def _fault_run(seed: int, mu=1.0, tau=0.05, sigma=0.1, t_on=2.0, leak=0.0, T=4.0):
    """AR(1) noise (std sigma) + a first-order fault signature on residual 1."""
    t = np.arange(0, T, DT)
    r = sigma * ar1(seed, t.size)
    sig = mu * (1 - np.exp(-(t - t_on) / tau)) * (t >= t_on)
    r[:, 0] += sig
    r[:, 1] += leak * sig
    fa = np.zeros((t.size, 2), bool)
    fa[t >= t_on, 0] = True
    return t, r, fa


def test_detection_delay_probability_and_isolation():
    runs = monte_carlo(_fault_run, 30)
    assert [r.seed for r in runs] == list(range(30))
    c = 0.5
    perf = detection_performance(runs, [c, c])
    assert perf.n_events.tolist() == [30, 0]
    assert perf.probability_of_detection[0] == 1.0
    # noise-free delay of mu (1 - exp(-t/tau)) crossing c: -tau ln(1 - c/mu)
    d0 = -0.05 * np.log(1 - c / 1.0)
    assert abs(perf.median_delay[0] - d0) < 0.01
    assert perf.p95_delay[0] >= perf.median_delay[0]
    assert perf.isolation_rate[0] == 1.0
    # sigma = 0.1 AR(1): c = 5 sigma -> analytic false alarms over 2 s of fault-free time
    ana = 2 * ar1_upcrossing_probability(PHI, 5.0) / DT * 3600
    assert perf.false_alarms_per_hour <= max(10 * ana, perf.false_alarm_upper_95_per_hour)
    # cross-talk of 80 % on residual 2: detected, never isolated
    bad = detection_performance(lambda s: _fault_run(s, leak=0.8), [c, c], seeds=10,
                                isolation_window=0.5)
    assert bad.probability_of_detection[0] == 1.0 and bad.isolation_rate[0] == 0.0
    assert bad.cross_alarms[1] >= 10
    # a large fault is detected faster; a tiny one is missed with max_delay
    small = detection_performance(lambda s: _fault_run(s, mu=0.3, sigma=0.03), [c, c], seeds=10,
                                  max_delay=0.5)
    assert small.probability_of_detection[0] == 0.0 and small.delays[0].size == 0


def test_false_alarm_rate_matches_ar1_theory():
    runs = [(np.arange(60_000) * DT, 1.0 * ar1(100 + s, 60_000), np.zeros((60_000, 2), bool))
            for s in range(10)]
    c = 3.0
    perf = detection_performance(runs, [c, c])
    ana = 2 * ar1_upcrossing_probability(PHI, c) / DT * 3600
    n = perf.false_alarms.sum()
    expected = ana * perf.fault_free_hours
    assert abs(n - expected) < 5 * np.sqrt(2 * expected)  # clustered counts: ~2x Poisson var
    assert perf.fault_free_hours == pytest.approx(10 * 60 / 3600)


def test_debounce_and_guard():
    t = np.arange(0, 1, DT)
    r = np.zeros((t.size, 1))
    r[100:103, 0] = 2.0  # 3-sample spike
    r[500:700, 0] = 2.0  # long excursion
    fa = np.zeros((t.size, 1), bool)
    perf = detection_performance([(t, r, fa)], [1.0])
    assert perf.false_alarms.sum() == 2
    perf = detection_performance([(t, r, fa)], [1.0], min_duration=0.01)
    assert perf.false_alarms.sum() == 1
    fa2 = fa.copy()
    fa2[400:450, 0] = True  # the fault ends 50 ms before the excursion
    perf = detection_performance([(t, r, fa2)], [1.0], guard=0.1)
    assert perf.false_alarms.sum() == 1


def test_roc_curve_monotone_and_figure(tmp_path):
    runs = monte_carlo(lambda s: _fault_run(s, mu=0.8, sigma=0.1), 12)
    roc = roc_curve(runs, [0.5, 0.5], np.geomspace(0.5, 3, 8))
    assert np.all(np.diff(roc.probability_of_detection) <= 1e-12)
    assert np.all(np.diff(roc.false_alarms_per_hour) <= 1e-12)
    assert roc.probability_of_detection[0] == 1.0 and roc.probability_of_detection[-1] == 0.0
    assert roc.false_alarms_per_hour[0] > 0 and roc.thresholds.shape == (8, 2)
    d = roc.as_dict()
    assert len(d["pd"]) == 8
    plot_roc(roc, tmp_path / "roc", labels=["AR(1)"])
    assert (tmp_path / "roc.png").stat().st_size > 1000


def test_run_validation():
    t = np.arange(10) * DT
    with pytest.raises(ModelError, match="shapes disagree"):
        detection_performance([(t, np.zeros((10, 2)), np.zeros((9, 2), bool))], [1, 1])
    with pytest.raises(ModelError, match="uniformly"):
        detection_performance([(t**2, np.zeros((10, 1)), np.zeros((10, 1), bool))], [1])
    with pytest.raises(ModelError, match="positive"):
        detection_performance([(t, np.zeros((10, 1)), np.zeros((10, 1), bool))], [0.0])
    with pytest.raises(ModelError, match="seeds"):
        detection_performance(lambda s: None, [1.0])


def test_peaks_over_threshold_calibration(nominal):
    cal = calibrate_thresholds(nominal, DT, false_alarm_rate_per_hour=36.0, method="pot",
                               n_bootstrap=20)
    ana = sum(ar1_upcrossing_probability(PHI, c) for c in cal.thresholds) / DT * 3600
    assert 36.0 / 1.6 < ana < 36.0 * 1.6
    for par in cal.info["pot"]:
        assert par["episodes"] > 100 and abs(par["shape_c"]) < 0.2  # Gaussian: ~Gumbel
    # the block-maxima cross-check (Gumbel on the plain maxima: conservative for a Gaussian
    # residual, tests/test_calibration_shape.py) lies above, within ~12 %; the Rice form agrees
    gev = np.asarray(cal.info["gev_thresholds"])
    assert np.all(gev >= cal.thresholds) and np.all(gev <= 1.12 * cal.thresholds)
    rice = calibrate_thresholds(nominal, DT, false_alarm_rate_per_hour=36.0, n_bootstrap=0)
    np.testing.assert_allclose(cal.thresholds, rice.thresholds, atol=0.3)
    assert np.all(cal.threshold_ci[:, 0] <= cal.thresholds)
    assert np.all(cal.thresholds <= cal.threshold_ci[:, 1])
    with pytest.raises(ModelError, match="excursions"):
        calibrate_thresholds(nominal, DT, false_alarm_rate_per_hour=36.0, method="pot",
                             pot_quantile=1 - 1e-7, n_bootstrap=0)
