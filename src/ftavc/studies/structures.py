"""Scenario plants other than the beam: the piezo plate and modal-data files.

``[plant] source = "plate"`` builds :class:`ftavc.models.PiezoPlate` from the ``[plate]``
section (a preset overridden key by key); ``source = "modal-file"`` reads a
:class:`ftavc.models.ModalStructure` from ``[plant] file`` (relative to the scenario file).
Used by :mod:`ftavc.studies.schema` (actuator count for the cross-checks, path
resolution) and :mod:`ftavc.studies.build` (the models).
"""

from __future__ import annotations

from pathlib import Path

from ..exceptions import ModelError, ScenarioError
from ..lti.interconnect import label_indices
from ..models import PLATE_PRESETS, PiezoPlate, PlatePatch, load_modal
from ..models.modal_structure import ModalStructure
from ..models.plate import PlateProperties

__all__ = ["check_structure", "modal_file_of", "plate_of"]


def _pairs(v: dict) -> list[tuple[float, float]]:
    spec = PLATE_PRESETS[v["preset"]]
    if not v["pairs_x"] and not v["pairs_y"]:
        return [tuple(c) for c in spec["pairs"]]
    if len(v["pairs_x"]) != len(v["pairs_y"]) or not v["pairs_x"]:
        raise ScenarioError(f"[plate] pairs_x has {len(v['pairs_x'])} values and pairs_y "
                            f"{len(v['pairs_y'])}: give one y per x")
    return list(zip(v["pairs_x"], v["pairs_y"]))


def _two(v: dict, key: str) -> tuple[float, float] | None:
    val = v[key]
    if not val:
        return None
    if len(val) != 2:
        raise ScenarioError(f"[plate] {key} = {val}: must be two numbers [x, y]")
    return float(val[0]), float(val[1])


def plate_of(s: dict, n_modes: int) -> PiezoPlate:
    """The plate of ``[plate]`` with ``n_modes`` modes, ``[plant]`` sensing and damping."""
    v = s["plate"]
    spec = PLATE_PRESETS[v["preset"]]
    base = PlateProperties()
    size = _two(v, "size") or (base.length_x, base.length_y)
    try:
        props = PlateProperties(length_x=size[0], length_y=size[1],
                                thickness=v["thickness"] or base.thickness,
                                damping=s["plant"]["damping"])
        psize = _two(v, "patch_size") or (0.055, 0.027)
        dist = _two(v, "disturbance") or spec["disturbance"]
        patches = [PlatePatch(dist, role="disturbance", size=psize, name="disturbance")]
        patches += [PlatePatch(c, role="pair", size=psize, name=f"pair{i + 1}")
                    for i, c in enumerate(_pairs(v))]
        return PiezoPlate(patches=tuple(patches), n_modes=n_modes, plate=props,
                          sensing=s["plant"]["sensing"])
    except ModelError as exc:
        raise ScenarioError(f"[plate]: {exc}") from None


def _resolve(plant: dict, where: str) -> Path:
    f = plant["file"]
    if not f:
        raise ScenarioError("[plant] source = 'modal-file' needs file = \"...\" (a .npz, .mat, "
                            ".json or .csv modal file, docs/modal-structure.md)")
    p = Path(f)
    if not p.is_absolute() and where and not where.startswith("<"):
        p = Path(where).parent / p
    return p


def modal_file_of(s: dict) -> ModalStructure:
    """The :class:`ModalStructure` of ``[plant] file`` (already resolved by the schema)."""
    try:
        return load_modal(s["plant"]["file"])
    except ModelError as exc:
        raise ScenarioError(f"[plant] file: {exc}") from None


def check_structure(s: dict, where: str) -> int:
    """Validate a plate / modal-file plant; return its number of actuators.

    A modal file's path is resolved relative to the scenario file (``where``) in place.
    """
    plant = s["plant"]
    if plant["source"] == "plate":
        return len(plate_of(s, 1).drive_patches)
    p = _resolve(plant, where)
    plant["file"] = str(p)
    ms = modal_file_of(s)
    if not label_indices(ms.input_names, "d"):
        raise ScenarioError(f"[plant] file {str(p)!r}: no disturbance input (d..): the studies "
                            "drive the structure through its disturbance input")
    return len(label_indices(ms.input_names, "u"))
