"""Plant models: piezo-beam (Rayleigh-Ritz), interconnections, reduction, presets."""

from .beam import PiezoBeam, PointMass, PointSpring, StiffnessChange, sin_overlap
from .frequency import frequency_response
from .materials import BeamProperties, Patch, PiezoMaterial
from .presets import PRESETS, preset
from .reduction import balanced_reduction, modal_reduction, residualize, truncate
from .signals import (
    add_antialiasing,
    add_noise_inputs,
    butterworth,
    discretize,
    input_indices,
    output_indices,
)

__all__ = [
    "PRESETS",
    "BeamProperties",
    "Patch",
    "PiezoBeam",
    "PiezoMaterial",
    "PointMass",
    "PointSpring",
    "StiffnessChange",
    "add_antialiasing",
    "add_noise_inputs",
    "balanced_reduction",
    "butterworth",
    "discretize",
    "frequency_response",
    "input_indices",
    "modal_reduction",
    "output_indices",
    "preset",
    "residualize",
    "sin_overlap",
    "truncate",
]
