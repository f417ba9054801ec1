"""Simply supported beam with bonded piezoelectric patches (Rayleigh-Ritz).

Implements the model of Chapter II eq. 2-1..2-3, Chapter III eq. 3-1..3-3 and
Chapter VI eq. 6-1..6-4 (after Hagood, Chung and von Flotow, 1990):

.. math::

    w(x, t) = \\sum_{n=1}^{N} \\sin(n\\pi x / L)\\, q_n(t)                      (3-1)

    (M_p + M_t)\\,\\ddot q + D_d\\,\\dot q + (K_p + K_t)\\,q = \\Theta_d v_d + \\Theta v   (3-2)

with ``M_p, K_p`` the beam's and ``M_t, K_t`` the transducers' mass and stiffness,
``Theta`` the electromechanical coupling (modal moment per volt). Each patch of
thickness ``t_p`` on a face of the beam (thickness ``t_b``) adds

* mass ``rho_p t_p w_p * int_{x1}^{x2} psi_m psi_n dx`` per ceramic layer,
* stiffness ``E_p w_p ((t_b/2 + t_p)^3 - (t_b/2)^3)/3 * int psi_m'' psi_n'' dx`` per layer
  (bending about the beam mid-plane; the neutral-axis shift of a single-face patch is
  neglected, it is absent for a collocated pair),
* actuation ``Theta_n = E_p d31 w_p z_c [psi_n'(x2) - psi_n'(x1)]`` with
  ``z_c = (t_b + t_p)/2``: the patch acts as two line moments at its edges, so the
  modal force is proportional to the slope difference across the patch.

Sensing. A sensor patch on the other face collects the charge
``Q = e31 w_p z_c [w'(x2) - w'(x1)] = Theta^T q`` (``e31 = d31 E_p``: the same
coupling vector as the actuator, by reciprocity). Two read-outs are modelled:

* ``"strain_rate"`` (default, as in the dissertation): the patch current
  ``i = dQ/dt`` into a transimpedance amplifier of gain ``transimpedance`` V/A
  (default 1e6 V/A = 1 MOhm), ``y = R_t Theta^T qdot``. A collocated
  strain-rate pair is passive (positive-real).
* ``"strain"``: a charge amplifier of gain ``charge_gain`` V/C (default 1e7 V/C,
  i.e. a 100 nF feedback capacitor), ``y = Theta^T q / C_f``.

The polarity of every sensor is wired so that a collocated pair has ``C B >= 0``.

Damping: modal damping ``zeta_n`` is applied in the coordinates of the undamped
eigenvectors ``Phi`` (``Phi^T M Phi = I``): ``D_d = M Phi diag(2 zeta_n omega_n) Phi^T M``.

State vector ``x = [q, qdot]`` (Ritz coordinates), as in eq. 3-3 / 6-4.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from .._validation import check_positive
from ..exceptions import ModelError
from . import piezo
from .materials import BeamProperties, Patch
from .piezo import SENSING, sin_overlap
from .ritz import RitzModel

__all__ = ["PiezoBeam", "sin_overlap", "SENSING"]


@dataclass(frozen=True)
class PointMass:
    """Point mass ``mass`` (kg) at ``position`` (m): ``dM = m phi phi^T`` (eq. 6-14)."""

    mass: float
    position: float


@dataclass(frozen=True)
class PointSpring:
    """Grounded translational spring ``stiffness`` (N/m) at ``position`` (m)."""

    stiffness: float
    position: float


@dataclass(frozen=True)
class StiffnessChange:
    """Bending stiffness EI multiplied by ``factor`` over ``[x1, x2]`` (whole beam default)."""

    factor: float
    x1: float | None = None
    x2: float | None = None


@dataclass(frozen=True)
class PiezoBeam(RitzModel):
    """A simply supported beam with PZT patches, any number of assumed modes.

    Parameters
    ----------
    patches : sequence of Patch
        Transducers; their order defines the numbering of inputs and outputs:
        disturbance patches give inputs ``d1, d2, ...`` (``d`` when there is one),
        actuators and pairs give inputs ``u1, u2, ...``, sensors and pairs give
        outputs ``y1, y2, ...``.
    n_modes : int
        Number of assumed modes ``sin(n pi x / L)`` (>= 1).
    beam : BeamProperties
        Table 3-1 defaults.
    sensing : {"strain_rate", "strain"}
    transimpedance : float
        V/A for strain-rate sensing (1e6).
    charge_gain : float
        V/C for strain sensing (1e7).
    bare : bool
        Leave out the patches' mass and stiffness (coupling is kept).
    point_masses, springs, stiffness_changes : tuple
        Parametric modifications (Chapter VI).

    Examples
    --------
    >>> from ftavc.models import preset
    >>> beam = preset("m1", n_modes=3)
    >>> sys = beam.statespace()
    >>> sys.ninputs, sys.noutputs, sys.nstates
    (4, 3, 6)
    """

    model_name = "piezo_beam"


    patches: tuple[Patch, ...]
    n_modes: int = 3
    beam: BeamProperties = field(default_factory=BeamProperties)
    sensing: str = "strain_rate"
    transimpedance: float = 1e6
    charge_gain: float = 1e7
    bare: bool = False
    point_masses: tuple[PointMass, ...] = ()
    springs: tuple[PointSpring, ...] = ()
    stiffness_changes: tuple[StiffnessChange, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "patches", tuple(self.patches))
        if isinstance(self.n_modes, bool) or not isinstance(self.n_modes, int | np.integer):
            raise ModelError(f"n_modes must be an integer, got {self.n_modes!r}")
        if self.n_modes < 1:
            raise ModelError(f"n_modes must be at least 1, got {self.n_modes}")
        piezo.check_model_size(int(self.n_modes), "PiezoBeam")
        if self.sensing not in SENSING:
            raise ModelError(f"sensing must be one of {SENSING}, got {self.sensing!r}")
        check_positive(self.transimpedance, "transimpedance")
        check_positive(self.charge_gain, "charge_gain")
        damping = np.atleast_1d(np.asarray(self.beam.damping, float))
        if damping.size not in (1, self.n_modes):
            raise ModelError(
                f"beam.damping must be one ratio or {self.n_modes} ratios (one per mode), "
                f"got {damping.size}"
            )
        L = self.beam.length
        for i, p in enumerate(self.patches):
            if not isinstance(p, Patch):
                raise ModelError(f"patches[{i}] must be a Patch, got {type(p).__name__}")
            if p.x1 < 0 or p.x2 > L:
                raise ModelError(
                    f"patches[{i}] (centre {p.center} m, length {p.length} m) lies outside the "
                    f"beam [0, {L}] m"
                )
        order = sorted(range(len(self.patches)), key=lambda i: self.patches[i].x1)
        for a, b in zip(order[:-1], order[1:]):
            pa, pb = self.patches[a], self.patches[b]
            if pb.x1 < pa.x2 - 1e-12:
                raise ModelError(
                    f"patches[{a}] (centre {pa.center} m) and patches[{b}] (centre {pb.center} m) "
                    "overlap"
                )
        for pm in self.point_masses:
            check_positive(pm.mass, "point mass")
            self._check_position(pm.position, "point mass position")
        for sp in self.springs:
            check_positive(sp.stiffness, "spring stiffness")
            self._check_position(sp.position, "spring position")
        for sc in self.stiffness_changes:
            check_positive(sc.factor, "stiffness change factor")
            for x in (sc.x1, sc.x2):
                if x is not None:
                    self._check_position(x, "stiffness change bound")

    def _check_position(self, x: float, what: str) -> None:
        if not np.isfinite(x) or x < 0 or x > self.beam.length:
            raise ModelError(f"{what} must lie on the beam [0, {self.beam.length}] m, got {x}")

    # ------------------------------------------------------------------ structure
    @property
    def modes(self) -> np.ndarray:
        return np.arange(1, self.n_modes + 1)

    @property
    def wavenumbers(self) -> np.ndarray:
        return np.pi * self.modes / self.beam.length

    @property
    def drive_patches(self) -> list[Patch]:
        return [p for p in self.patches if p.role in ("pair", "actuator")]

    @property
    def disturbance_patches(self) -> list[Patch]:
        return [p for p in self.patches if p.role == "disturbance"]

    @property
    def sensor_patches(self) -> list[Patch]:
        return [p for p in self.patches if p.senses]

    def mode_shapes(self, x: np.ndarray | float) -> np.ndarray:
        """Assumed modes ``psi_n(x) = sin(n pi x / L)``, shape ``(len(x), n_modes)``."""
        x = np.atleast_1d(np.asarray(x, float))
        return np.sin(np.outer(x, self.wavenumbers))

    def _patch_matrices(self, p: Patch) -> tuple[np.ndarray, np.ndarray]:
        b = self.beam
        n = self.modes
        S = sin_overlap(n, n, b.length, p.x1, p.x2)
        mat = p.material
        k = self.wavenumbers
        mass = mat.density * mat.thickness * p.width * p.layers * S
        half = b.thickness / 2
        i_layer = ((half + mat.thickness) ** 3 - half**3) / 3.0
        stiff = mat.modulus * p.width * i_layer * p.layers * (np.outer(k**2, k**2) * S)
        return mass, stiff

    def coupling(self, p: Patch) -> np.ndarray:
        """Modal moment per volt (and charge per unit q): ``Theta`` column of ``p``."""
        mat = p.material
        z_c = (self.beam.thickness + mat.thickness) / 2
        k = self.wavenumbers
        dslope = k * (np.cos(k * p.x2) - np.cos(k * p.x1))
        return abs(mat.d31) * mat.modulus * p.width * z_c * dslope

    @property
    def mass_matrix(self) -> np.ndarray:
        """``M_p + M_t`` (+ point masses), n_modes x n_modes."""
        b = self.beam
        M = np.eye(self.n_modes) * b.density * b.area * b.length / 2
        if not self.bare:
            for p in self.patches:
                M = M + self._patch_matrices(p)[0]
        for pm in self.point_masses:
            phi = self.mode_shapes(pm.position)[0]
            M = M + pm.mass * np.outer(phi, phi)
        return (M + M.T) / 2

    @property
    def stiffness_matrix(self) -> np.ndarray:
        """``K_p + K_t`` (+ springs and stiffness changes), n_modes x n_modes."""
        b = self.beam
        k = self.wavenumbers
        EI = b.modulus * b.second_moment
        K = np.diag(EI * k**4 * b.length / 2)
        if not self.bare:
            for p in self.patches:
                K = K + self._patch_matrices(p)[1]
        for sp in self.springs:
            phi = self.mode_shapes(sp.position)[0]
            K = K + sp.stiffness * np.outer(phi, phi)
        for sc in self.stiffness_changes:
            x1 = 0.0 if sc.x1 is None else sc.x1
            x2 = b.length if sc.x2 is None else sc.x2
            S = sin_overlap(self.modes, self.modes, b.length, x1, x2)
            K = K + (sc.factor - 1.0) * EI * np.outer(k**2, k**2) * S
        return (K + K.T) / 2

    @property
    def damping_ratios(self) -> np.ndarray:
        return np.broadcast_to(np.asarray(self.beam.damping, float), (self.n_modes,)).copy()

    def _check_io(self, B: np.ndarray, C: np.ndarray) -> None:
        piezo.check_io(B, C)

    # ------------------------------------------------------------------ changes
    def with_point_mass(self, mass: float, position: float) -> PiezoBeam:
        """Copy with a point mass added (eq. 6-14: ``dM = m phi phi^T``)."""
        return replace(self, point_masses=self.point_masses + (PointMass(mass, position),))

    def with_spring(self, stiffness: float, position: float) -> PiezoBeam:
        """Copy with a grounded spring added (``dK = k phi phi^T``)."""
        return replace(self, springs=self.springs + (PointSpring(stiffness, position),))

    def with_stiffness_change(
        self, factor: float, x1: float | None = None, x2: float | None = None
    ) -> PiezoBeam:
        """Copy with EI scaled by ``factor`` over ``[x1, x2]`` (whole beam by default)."""
        return replace(
            self, stiffness_changes=self.stiffness_changes + (StiffnessChange(factor, x1, x2),)
        )

    def with_modes(self, n_modes: int) -> PiezoBeam:
        """Copy with another number of assumed modes (damping must be a scalar)."""
        return replace(self, n_modes=n_modes)

    def with_damping(self, damping: float | Sequence[float]) -> PiezoBeam:
        d = damping if np.isscalar(damping) else tuple(float(v) for v in damping)
        return replace(self, beam=replace(self.beam, damping=d))
