"""System identification: virtual laboratory, datasets, MIMO ARX, realisation, validation.

Chain of Ch. III "Experimental Model" / Ch. IV-V "System Identification" (eq. 3-4, 4-1,
4-2, 5-1): band-limited white-noise tests -> MIMO ARX with full cross-coupling and a
direct term (batch least squares) -> block observer state space -> input-weighted
balanced reduction to 36 states -> a discrete model with ``D != 0``.

See ``docs/sysid.md`` for a walk-through.
"""

from .arx import ArxFit, ArxModel, arx_regressor, fit_arx, order_table
from .dataset import Dataset, Experiment, load_dataset, save_dataset
from .lab import LabSetup, excitation_filter, run_experiment, true_plant
from .modal import add_modes, find_modes, refine_io
from .pipeline import IdentificationResult, identify, save_model, virtual_lab_model
from .reduction import excitation_weight, weighted_balanced_reduction
from .simulate import simulate
from .validation import (
    compare_resonances,
    fit_percent,
    frf_figure,
    h1_estimate,
    resonances,
    vaf,
    validate_model,
)

__all__ = [
    "ArxFit",
    "ArxModel",
    "Dataset",
    "Experiment",
    "IdentificationResult",
    "LabSetup",
    "add_modes",
    "arx_regressor",
    "compare_resonances",
    "excitation_filter",
    "excitation_weight",
    "find_modes",
    "fit_arx",
    "fit_percent",
    "frf_figure",
    "h1_estimate",
    "identify",
    "load_dataset",
    "order_table",
    "refine_io",
    "resonances",
    "run_experiment",
    "save_dataset",
    "save_model",
    "simulate",
    "true_plant",
    "validate_model",
    "vaf",
    "virtual_lab_model",
    "weighted_balanced_reduction",
]
