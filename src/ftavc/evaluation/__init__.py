"""Evaluation layer: detection events, false alarms, threshold calibration, detection
performance over many runs, ROC curves and campaigns (one definition of each, used by
the simulator's results, the studies and ``ftavc campaign``)."""

from .performance import (
    DetectionPerformance,
    ROCCurve,
    Run,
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

__all__ = [
    "DetectionPerformance", "ROCCurve", "Run", "ThresholdCalibration", "alarm_onsets",
    "ar1_upcrossing_probability", "calibrate_thresholds", "detection_performance",
    "gev_fit_lmoments", "gev_isf", "monte_carlo", "plot_roc", "roc_curve",
]
