"""System identification: virtual laboratory, datasets, MIMO ARX, realisation, validation.

Chain of Ch. III "Experimental Model" / Ch. IV-V "System Identification" (eq. 3-4, 4-1,
4-2, 5-1): band-limited tests (one input at a time or all at once; noise, multisine or
chirp) -> (decimation to the band) -> MIMO ARX with full cross-coupling and a direct
term (batch least squares) -> block observer state space -> input-weighted balanced
reduction to 36 states -> weak low modes, fixed-pole refit -> a discrete model whose
feed-through ``D`` is kept where the held-out data support it; ``save_model`` /
``load_model`` and the scenario snippet to reuse it.

See ``docs/sysid.md`` for a walk-through.
"""

from .arx import ArxFit, ArxModel, arx_regressor, fit_arx, order_table
from .dataset import Dataset, Experiment, save_dataset
from .lab import LabSetup, chirp, excitation_filter, multisine, run_experiment, true_plant
from .modal import add_modes, find_modes, refine_io
from .modelfile import load_model, save_model, scenario_snippet
from .oe import refine_low_poles
from .pipeline import IdentificationResult, identify, virtual_lab_model
from .rates import decimate_dataset, decimation_factor, to_rate
from .readers import load_dataset
from .reduction import excitation_weight, weighted_balanced_reduction
from .simulate import simulate
from .validation import (
    compare_resonances,
    fit_percent,
    frf_estimates,
    frf_figure,
    h1_estimate,
    h1_mimo,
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
    "chirp",
    "compare_resonances",
    "decimate_dataset",
    "decimation_factor",
    "excitation_filter",
    "excitation_weight",
    "find_modes",
    "fit_arx",
    "fit_percent",
    "frf_estimates",
    "frf_figure",
    "h1_estimate",
    "h1_mimo",
    "identify",
    "load_dataset",
    "load_model",
    "multisine",
    "order_table",
    "refine_io",
    "refine_low_poles",
    "resonances",
    "run_experiment",
    "save_dataset",
    "save_model",
    "scenario_snippet",
    "simulate",
    "to_rate",
    "true_plant",
    "validate_model",
    "vaf",
    "virtual_lab_model",
    "weighted_balanced_reduction",
]
