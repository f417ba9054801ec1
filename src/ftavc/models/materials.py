"""Material and geometry defaults, each with its source.

Beam: Table 3-1 of the dissertation (2024-T4 aluminium, simply supported).

PZT: a PZT-5A-class ceramic (e.g. Piezo Systems T105-A4E-602 / APC 850 class). The
numbers are the usual datasheet values for PZT-5A (IEEE Std 176 notation):

=====================  ===============  ==============================================
quantity               value            note
=====================  ===============  ==============================================
d31                    -171e-12 m/V     PZT-5A, Morgan / Piezo Systems datasheet
Young's modulus        62e9 Pa          1 / s11^E, s11^E = 16.4e-12 m^2/N
density                7750 kg/m^3      datasheet
thickness              0.1905e-3 m      0.0075 in sheet, common for bonded patches
rel. permittivity      1700             eps33^T / eps0, datasheet
=====================  ===============  ==============================================

Patch size 0.055 m x 0.027 m is the dissertation's (Chapters III-V).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .._validation import check_positive
from ..exceptions import ModelError

EPS0 = 8.8541878128e-12  # vacuum permittivity, F/m


@dataclass(frozen=True)
class BeamProperties:
    """Euler-Bernoulli beam data (defaults: Table 3-1).

    Parameters
    ----------
    length, width, thickness : float
        Geometry in metres (1.065, 0.0508, 0.003175).
    density : float
        kg/m^3 (2770).
    modulus : float
        Young's modulus in Pa (73.1e9).
    damping : float or tuple of float
        Modal damping ratio of every mode (0.05), or one ratio per mode.
    """

    length: float = 1.065
    width: float = 0.0508
    thickness: float = 0.003175
    density: float = 2770.0
    modulus: float = 73.1e9
    damping: float | tuple[float, ...] = 0.05

    def __post_init__(self) -> None:
        for name in ("length", "width", "thickness", "density", "modulus"):
            check_positive(getattr(self, name), f"beam.{name}")
        check_positive(self.damping, "beam.damping", allow_zero=True)

    @property
    def area(self) -> float:
        return self.width * self.thickness

    @property
    def second_moment(self) -> float:
        return self.width * self.thickness**3 / 12.0

    @property
    def mass(self) -> float:
        """Total beam mass in kg."""
        return self.density * self.area * self.length


@dataclass(frozen=True)
class PiezoMaterial:
    """Piezoceramic constants (defaults: PZT-5A class, see module docstring)."""

    d31: float = -171e-12
    modulus: float = 62e9
    density: float = 7750.0
    thickness: float = 0.1905e-3
    rel_permittivity: float = 1700.0

    def __post_init__(self) -> None:
        for name in ("modulus", "density", "thickness", "rel_permittivity"):
            check_positive(getattr(self, name), f"material.{name}")
        if not (abs(self.d31) > 0 and abs(self.d31) < 1e-6):
            raise ModelError(
                f"material.d31 must be a non-zero coupling below 1e-6 m/V, got {self.d31}"
            )

    @property
    def e31(self) -> float:
        """Piezoelectric stress constant e31 = d31 * E (C/m^2), 1-D approximation."""
        return self.d31 * self.modulus


ROLES = ("pair", "actuator", "sensor", "disturbance")


@dataclass(frozen=True)
class Patch:
    """A rectangular PZT patch bonded on the beam.

    Parameters
    ----------
    center : float
        Coordinate of the patch centre along the beam (m).
    role : {"pair", "actuator", "sensor", "disturbance"}
        ``pair`` is a collocated sensor/actuator pair (actuator on one face, sensor on
        the other: two ceramic layers); ``disturbance`` is an actuator driven by the
        disturbance signal.
    length, width : float
        Patch size (0.055 m x 0.027 m).
    material : PiezoMaterial
    name : str
        Label used for the model's input/output names (default from role and index).
    """

    center: float
    role: str = "pair"
    length: float = 0.055
    width: float = 0.027
    material: PiezoMaterial = field(default_factory=PiezoMaterial)
    name: str = ""

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise ModelError(f"patch.role must be one of {ROLES}, got {self.role!r}")
        check_positive(self.length, "patch.length")
        check_positive(self.width, "patch.width")
        try:
            c = float(self.center)
        except (TypeError, ValueError) as exc:
            raise ModelError(f"patch.center must be a number, got {self.center!r}") from exc
        if c != c or c in (float("inf"), float("-inf")):
            raise ModelError(f"patch.center must be finite, got {self.center!r}")

    @property
    def x1(self) -> float:
        return self.center - self.length / 2

    @property
    def x2(self) -> float:
        return self.center + self.length / 2

    @property
    def layers(self) -> int:
        """Number of ceramic layers (two for a collocated pair)."""
        return 2 if self.role == "pair" else 1

    @property
    def drives(self) -> bool:
        return self.role in ("pair", "actuator", "disturbance")

    @property
    def senses(self) -> bool:
        return self.role in ("pair", "sensor")
