"""Plant models: piezo-beam and piezo-plate (Rayleigh-Ritz), modal structures, reduction,
presets."""

from .beam import PiezoBeam, PointMass, PointSpring, StiffnessChange, sin_overlap
from .frequency import frequency_response
from .materials import BeamProperties, Patch, PiezoMaterial
from .modal_structure import FETransducer, ModalStructure, from_fe_export, load_modal, save_modal
from .plate import PLATE_PRESETS, PiezoPlate, PlatePatch, PlateProperties, plate_preset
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
    "PLATE_PRESETS",
    "PRESETS",
    "BeamProperties",
    "FETransducer",
    "ModalStructure",
    "Patch",
    "PiezoBeam",
    "PiezoMaterial",
    "PiezoPlate",
    "PlatePatch",
    "PlateProperties",
    "PointMass",
    "PointSpring",
    "StiffnessChange",
    "add_antialiasing",
    "add_noise_inputs",
    "balanced_reduction",
    "butterworth",
    "discretize",
    "from_fe_export",
    "frequency_response",
    "input_indices",
    "load_modal",
    "modal_reduction",
    "output_indices",
    "plate_preset",
    "preset",
    "residualize",
    "save_modal",
    "sin_overlap",
    "truncate",
]
