"""Evaluation layer: detection events, false alarms, threshold calibration, detection
performance over many runs, ROC curves and campaigns (one definition of each).

Layering: evaluation imports simulation (never studies or cli); simulation never imports
evaluation. The pure-numpy definitions of fault event, alarm onset, detection and false
alarm live in :mod:`ftavc.simulation.detection` (the simulator's results use them) and
are re-exported by :mod:`ftavc.evaluation.events`, their public home.

Modules: :mod:`.stats` (Wilson, exact Poisson, GEV, AR(1) up-crossings), :mod:`.events`
(definitions, the decision-level run evaluation of the studies), :mod:`.runs`,
:mod:`.calibration` (thresholds from a false-alarm target), :mod:`.performance`
(residual-level detection performance, ROC), :mod:`.campaign` (many-run campaigns).
"""

from ..simulation.detection import onsets as alarm_onsets
from .calibration import ResidualSummary, ThresholdCalibration, calibrate_thresholds
from .performance import (
    DetectionPerformance,
    ROCCurve,
    SweepCounts,
    detection_performance,
    plot_roc,
    roc_curve,
    roc_from_counts,
    threshold_sweep,
)
from .runs import Run, monte_carlo
from .stats import (
    ar1_upcrossing_probability,
    gev_fit_lmoments,
    gev_fit_mle,
    gev_isf,
    gev_shape_test,
    gumbel_fit_mle,
    poisson_interval,
    poisson_upper,
    wilson_interval,
)

__all__ = [
    "DetectionPerformance", "ROCCurve", "ResidualSummary", "Run", "SweepCounts",
    "ThresholdCalibration", "alarm_onsets", "ar1_upcrossing_probability",
    "calibrate_thresholds", "detection_performance", "gev_fit_lmoments", "gev_fit_mle",
    "gev_isf", "gev_shape_test", "gumbel_fit_mle",
    "monte_carlo", "plot_roc", "poisson_interval", "poisson_upper", "roc_curve",
    "roc_from_counts", "threshold_sweep", "wilson_interval",
]
