"""Transducer layouts used in the dissertation.

=========  ======================================================  =====================
name       patches                                                 where from
=========  ======================================================  =====================
``m1``     pairs at 0.255 / 0.535 / 0.865 m, disturbance 0.11 m     Ch. II-IV (manuscripts
                                                                    1-3; Ch. IV Results)
``m4``     pairs at 0.26 / 0.54 / 0.87 m, disturbance 0.11 m        Ch. V Experimental
                                                                    Setup (PZT2/4/7)
``sysid6`` pairs at 0.25, 0.39, 0.54, 0.75, 0.87, 0.98 m,          Ch. III/IV system
           disturbance 0.11 m                                       identification set-up
=========  ======================================================  =====================

Patch size is 0.055 m x 0.027 m throughout (Ch. III "Experimental Model").
"""

from __future__ import annotations

from typing import Any

from ..exceptions import ModelError
from .beam import PiezoBeam
from .materials import Patch

PRESETS: dict[str, dict[str, Any]] = {
    "m1": {
        "pairs": (0.255, 0.535, 0.865),
        "disturbance": 0.11,
        "description": "three collocated pairs at 0.255/0.535/0.865 m, disturbance at 0.11 m "
        "(manuscripts 1-3)",
    },
    "m4": {
        "pairs": (0.26, 0.54, 0.87),
        "disturbance": 0.11,
        "description": "three collocated pairs at 0.26/0.54/0.87 m, disturbance at 0.11 m "
        "(manuscript 4, PZT2/PZT4/PZT7)",
    },
    "sysid6": {
        "pairs": (0.25, 0.39, 0.54, 0.75, 0.87, 0.98),
        "disturbance": 0.11,
        "description": "six collocated pairs at 0.25/0.39/0.54/0.75/0.87/0.98 m, disturbance at "
        "0.11 m (identification set-up)",
    },
}


def preset(name: str = "m1", n_modes: int = 3, **kwargs: Any) -> PiezoBeam:
    """Build one of the dissertation's beams.

    Parameters
    ----------
    name : {"m1", "m4", "sysid6"}
    n_modes : int
        Number of assumed modes.
    **kwargs
        Passed to :class:`PiezoBeam` (``beam``, ``sensing``, ``bare``, ...).

    Examples
    --------
    >>> beam = preset("m1", n_modes=20)
    >>> round(float(beam.natural_frequencies_hz[0]), 1) > 6.0
    True
    """
    if name not in PRESETS:
        raise ModelError(f"unknown preset {name!r}; choose one of {sorted(PRESETS)}")
    spec = PRESETS[name]
    patches = [Patch(spec["disturbance"], role="disturbance", name="disturbance")]
    patches += [Patch(c, role="pair", name=f"pair{i + 1}") for i, c in enumerate(spec["pairs"])]
    return PiezoBeam(patches=tuple(patches), n_modes=n_modes, **kwargs)
