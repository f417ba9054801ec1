"""Simply supported rectangular plate with bonded rectangular PZT patches (Rayleigh-Ritz).

The plate counterpart of :class:`~ftavc.models.beam.PiezoBeam` (Chapter III eq. 3-1..3-3
extended to two dimensions, Kirchhoff plate theory, after Hagood, Chung and von Flotow,
1990). The plate occupies ``0 <= x <= a``, ``0 <= y <= b``, thickness ``h``:

.. math::

    w(x, y, t) = \\sum_i \\psi_i(x, y)\\, q_i(t), \\qquad
    \\psi_i = \\sin(m_i \\pi x / a)\\,\\sin(n_i \\pi y / b)

    (M_p + M_t)\\,\\ddot q + D_d\\,\\dot q + (K_p + K_t)\\,q = \\Theta_d v_d + \\Theta v

The modes ``(m_i, n_i)`` are the ``n_modes`` lowest of the bare plate, ordered by
``m^2/a^2 + n^2/b^2`` (ties by m, then n), or given explicitly (``mode_set``).

Plate. ``M_p = rho h a b / 4 I`` and ``K_p = D (k_m^2 + l_n^2)^2 a b / 4`` (diagonal),
``D = E h^3 / (12 (1 - nu^2))``: the bare plate has the Navier frequencies
``omega_mn = pi^2 (m^2/a^2 + n^2/b^2) sqrt(D / (rho h))``.

Patch (per ceramic layer, thickness ``t_p`` from ``h/2`` to ``h/2 + t_p``, over its
rectangle ``P = [x1, x2] x [y1, y2]``):

* mass ``rho_p t_p int_P psi_i psi_j dA``;
* bending stiffness, isotropic layer ``D_l = E_p/(1 - nu_p^2) ((h/2 + t_p)^3 - (h/2)^3)/3``,
  ``K_ij = D_l int_P [lap psi_i lap psi_j - (1 - nu_p)(psi_i,xx psi_j,yy + psi_i,yy psi_j,xx
  - 2 psi_i,xy psi_j,xy)] dA`` (the twist term does not vanish on a part of the plate);
* actuation. A voltage ``v`` gives the isotropic in-plane piezo strain ``d31 v / t_p``; in
  plane stress the layer carries the isotropic stress ``e v / t_p`` with ``e = d31 E_p /
  (1 - nu_p)``, i.e. a uniform bending moment per unit length ``M_p = e z_c v``
  (``z_c = (h + t_p)/2``) in both directions over ``P``. Its virtual work is
  ``M_p int_P lap(dw) dA``, and by the divergence theorem

  .. math::

      \\Theta_i = e\\, z_c \\int_P \\nabla^2 \\psi_i\\, dA
               = e\\, z_c \\oint_{\\partial P} \\frac{\\partial \\psi_i}{\\partial n}\\, ds

  the patch acts as line moments along its boundary: the modal force is the boundary
  integral of the normal slope. For the rectangle this is

  .. math::

      \\Theta_i / (e z_c) = \\int_{y_1}^{y_2} [\\psi_{i,x}(x_2, y) - \\psi_{i,x}(x_1, y)] dy
                         + \\int_{x_1}^{x_2} [\\psi_{i,y}(x, y_2) - \\psi_{i,y}(x, y_1)] dx

  (:meth:`PiezoPlate.coupling`; ``|e|`` is used, polarity as for the beam). The
  one-dimensional beam formula ``Theta = e31 w_p z_c [psi'(x2) - psi'(x1)]`` is the first
  term with a slope that does not vary across the width and ``e31 = d31 E_p``.

Sensing. A sensor patch collects the charge ``Q = e z_c oint dw/dn ds = Theta^T q`` (the
same vector, by reciprocity); ``"strain_rate"`` reads ``i = dQ/dt`` through a ``1e6`` V/A
transimpedance amplifier, ``"strain"`` reads ``Q`` through a ``1e7`` V/C (100 nF) charge
amplifier, exactly as for the beam (:mod:`ftavc.models.piezo`). The polarity of every
patch is wired so that each patch's ``Theta`` is the expression above whatever its face:
a collocated actuator/sensor pair has ``C B >= 0``.

Edge conditions. The basis ``sin sin`` satisfies ``w = 0`` and zero bending moment on all
four edges: it is the exact (Navier) basis of the simply supported plate, which is what
is implemented. It is also admissible (satisfies the only geometric condition ``w = 0``)
for edges elastically restrained in rotation, which would add an edge-energy term
``k_r oint psi_i,n psi_j,n ds`` (not implemented: convergence of the slope at such edges
is slow in this basis). Clamped edges (``w_n = 0``) and free edges need another basis
(beam functions or polynomials) and are not supported.

State vector ``x = [q, qdot]``; inputs ``d`` (or ``d1, d2..``), ``u1..``; outputs
``y1..`` -- the conventions of :class:`~ftavc.models.beam.PiezoBeam`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .._validation import check_positive
from ..exceptions import ModelError
from . import piezo
from .materials import ROLES, PiezoMaterial
from .piezo import SENSING, cos_overlap, sin_integral, sin_overlap
from .ritz import RitzModel

__all__ = ["PLATE_PRESETS", "PiezoPlate", "PlatePatch", "PlateProperties", "plate_preset",
           "plot_plate"]

#: Poisson ratio of PZT-5A, ``-s12^E / s11^E = 5.74 / 16.4`` (same datasheet as the
#: modulus in :mod:`ftavc.models.materials`).
PZT_POISSON = 0.35
FACES = ("top", "bottom")
_TOL = 1e-12


@dataclass(frozen=True)
class PlateProperties:
    """Kirchhoff plate data (defaults: 6061-T6 aluminium, 0.5 m x 0.4 m x 2 mm).

    Parameters
    ----------
    length_x, length_y, thickness : float
        ``a``, ``b``, ``h`` in metres.
    density : float
        kg/m^3 (2700, ASM handbook 6061-T6).
    modulus : float
        Young's modulus, Pa (68.9e9, ASM handbook 6061-T6).
    poisson : float
        Poisson ratio (0.33).
    damping : float or tuple of float
        Modal damping ratio of every mode, or one per mode (0.02: a bare aluminium plate
        with bonded patches is lightly damped, typically 0.5-2 %).
    """

    length_x: float = 0.5
    length_y: float = 0.4
    thickness: float = 0.002
    density: float = 2700.0
    modulus: float = 68.9e9
    poisson: float = 0.33
    damping: float | tuple[float, ...] = 0.02

    def __post_init__(self) -> None:
        for name in ("length_x", "length_y", "thickness", "density", "modulus"):
            check_positive(getattr(self, name), f"plate.{name}")
        if not (-1.0 < float(self.poisson) < 0.5):
            raise ModelError(f"plate.poisson must lie in (-1, 0.5), got {self.poisson}")
        check_positive(self.damping, "plate.damping", allow_zero=True)

    @property
    def flexural_rigidity(self) -> float:
        """``D = E h^3 / (12 (1 - nu^2))`` in N m."""
        return self.modulus * self.thickness**3 / (12.0 * (1.0 - self.poisson**2))

    @property
    def mass(self) -> float:
        return self.density * self.thickness * self.length_x * self.length_y

    def navier_hz(self, m: np.ndarray, n: np.ndarray) -> np.ndarray:
        """Bare-plate frequencies ``pi^2 (m^2/a^2 + n^2/b^2) sqrt(D/(rho h)) / (2 pi)``."""
        m = np.asarray(m, float)
        n = np.asarray(n, float)
        lam = (m / self.length_x) ** 2 + (n / self.length_y) ** 2
        return math.pi**2 * lam * math.sqrt(self.flexural_rigidity /
                                            (self.density * self.thickness)) / (2 * math.pi)


@dataclass(frozen=True)
class PlatePatch:
    """A rectangular PZT patch bonded on the plate, edges parallel to the plate's.

    Parameters
    ----------
    center : (float, float)
        Centre ``(x, y)`` in metres.
    role : {"pair", "actuator", "sensor", "disturbance"}
        ``pair``: collocated actuator (on ``face``) and sensor (on the other face).
    size : (float, float)
        Extent along x and along y (0.055 m x 0.027 m, the dissertation's patch).
    face : {"top", "bottom"}
        Face of a single patch (the actuator's face for a pair).
    material : PiezoMaterial
    poisson : float
        Poisson ratio of the ceramic (0.35, PZT-5A).
    name : str
    """

    center: tuple[float, float]
    role: str = "pair"
    size: tuple[float, float] = (0.055, 0.027)
    face: str = "top"
    material: PiezoMaterial = field(default_factory=PiezoMaterial)
    poisson: float = PZT_POISSON
    name: str = ""

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise ModelError(f"patch.role must be one of {ROLES}, got {self.role!r}")
        if self.face not in FACES:
            raise ModelError(f"patch.face must be one of {FACES}, got {self.face!r}")
        for what, val in (("center", self.center), ("size", self.size)):
            try:
                pair = tuple(float(v) for v in val)
            except (TypeError, ValueError):
                raise ModelError(f"patch.{what} must be two numbers (x, y), got {val!r}")\
                    from None
            if len(pair) != 2 or not all(math.isfinite(v) for v in pair):
                raise ModelError(f"patch.{what} must be two finite numbers (x, y), got {val!r}")
            object.__setattr__(self, what, pair)
        check_positive(self.size, "patch.size")
        if not (-1.0 < float(self.poisson) < 0.5):
            raise ModelError(f"patch.poisson must lie in (-1, 0.5), got {self.poisson}")

    @property
    def x1(self) -> float:
        return self.center[0] - self.size[0] / 2

    @property
    def x2(self) -> float:
        return self.center[0] + self.size[0] / 2

    @property
    def y1(self) -> float:
        return self.center[1] - self.size[1] / 2

    @property
    def y2(self) -> float:
        return self.center[1] + self.size[1] / 2

    @property
    def faces(self) -> tuple[str, ...]:
        return FACES if self.role == "pair" else (self.face,)

    @property
    def layers(self) -> int:
        return len(self.faces)

    @property
    def drives(self) -> bool:
        return self.role in ("pair", "actuator", "disturbance")

    @property
    def senses(self) -> bool:
        return self.role in ("pair", "sensor")

    @property
    def coupling_constant(self) -> float:
        """``|e| = |d31| E_p / (1 - nu_p)``: isotropic plane-stress piezo stress per field."""
        return abs(self.material.d31) * self.material.modulus / (1.0 - self.poisson)


def _select_modes(n_modes: int, a: float, b: float) -> np.ndarray:
    """The ``n_modes`` lowest ``(m, n)`` of the bare plate (ties: m, then n)."""
    side = int(2 * math.isqrt(n_modes)) + 2
    while True:
        m, n = np.meshgrid(np.arange(1, side + 1), np.arange(1, side + 1), indexing="ij")
        m, n = m.ravel(), n.ravel()
        key = (m / a) ** 2 + (n / b) ** 2
        order = np.lexsort((n, m, key))[:n_modes]
        edge = min(((side + 1) / a) ** 2 + (1 / b) ** 2, (1 / a) ** 2 + ((side + 1) / b) ** 2)
        if key[order[-1]] < edge:
            return np.column_stack([m[order], n[order]])
        side *= 2


@dataclass(frozen=True)
class PiezoPlate(RitzModel):
    """A simply supported rectangular plate with PZT patches, any number of modes.

    Parameters
    ----------
    patches : sequence of PlatePatch
        Their order numbers the inputs (``d``/``d1..``, ``u1..``) and outputs (``y1..``)
        as for :class:`~ftavc.models.beam.PiezoBeam`.
    n_modes : int
        Number of assumed modes, the lowest of the bare plate.
    plate : PlateProperties
    sensing : {"strain_rate", "strain"}
    transimpedance, charge_gain : float
        1e6 V/A and 1e7 V/C, as for the beam.
    bare : bool
        Leave out the patches' mass and stiffness (coupling kept).
    mode_set : sequence of (m, n), optional
        Explicit assumed modes (then ``n_modes`` is set to its length).

    Examples
    --------
    >>> plate = plate_preset("plate4", n_modes=10)
    >>> sys = plate.statespace()
    >>> sys.ninputs, sys.noutputs, sys.nstates
    (5, 4, 20)
    """

    model_name = "piezo_plate"


    patches: tuple[PlatePatch, ...]
    n_modes: int = 10
    plate: PlateProperties = field(default_factory=PlateProperties)
    sensing: str = "strain_rate"
    transimpedance: float = 1e6
    charge_gain: float = 1e7
    bare: bool = False
    mode_set: tuple[tuple[int, int], ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "patches", tuple(self.patches))
        if self.mode_set is not None:
            ms = np.asarray(self.mode_set)
            if ms.ndim != 2 or ms.shape[1] != 2 or ms.shape[0] < 1 or np.any(ms < 1) or \
                    not np.all(ms == np.round(ms)):
                raise ModelError("mode_set must be a list of (m, n) pairs of integers >= 1, "
                                 f"got {self.mode_set!r}")
            if len({tuple(r) for r in ms.tolist()}) != ms.shape[0]:
                raise ModelError("mode_set has a repeated (m, n) pair")
            object.__setattr__(self, "mode_set", tuple((int(r[0]), int(r[1])) for r in ms))
            object.__setattr__(self, "n_modes", ms.shape[0])
        if isinstance(self.n_modes, bool) or not isinstance(self.n_modes, int | np.integer):
            raise ModelError(f"n_modes must be an integer, got {self.n_modes!r}")
        if self.n_modes < 1:
            raise ModelError(f"n_modes must be at least 1, got {self.n_modes}")
        piezo.check_model_size(int(self.n_modes), "PiezoPlate")
        if self.sensing not in SENSING:
            raise ModelError(f"sensing must be one of {SENSING}, got {self.sensing!r}")
        check_positive(self.transimpedance, "transimpedance")
        check_positive(self.charge_gain, "charge_gain")
        damping = np.atleast_1d(np.asarray(self.plate.damping, float))
        if damping.size not in (1, self.n_modes):
            raise ModelError(f"plate.damping must be one ratio or {self.n_modes} ratios (one "
                             f"per mode), got {damping.size}")
        self._check_patches()
        if self.mode_set is None:
            mn = _select_modes(int(self.n_modes), self.plate.length_x, self.plate.length_y)
        else:
            mn = np.asarray(self.mode_set, int)
        object.__setattr__(self, "_mn", mn)

    def _check_patches(self) -> None:
        a, b = self.plate.length_x, self.plate.length_y
        for i, p in enumerate(self.patches):
            if not isinstance(p, PlatePatch):
                raise ModelError(f"patches[{i}] must be a PlatePatch, got {type(p).__name__}")
            if p.x1 < -_TOL or p.x2 > a + _TOL or p.y1 < -_TOL or p.y2 > b + _TOL:
                raise ModelError(
                    f"patches[{i}] (centre {p.center} m, size {p.size} m) lies outside the "
                    f"plate [0, {a}] x [0, {b}] m")
        for face in FACES:
            on = [i for i, p in enumerate(self.patches) if face in p.faces]
            for k, i in enumerate(on):
                for j in on[k + 1:]:
                    p, q = self.patches[i], self.patches[j]
                    if (min(p.x2, q.x2) - max(p.x1, q.x1) > _TOL
                            and min(p.y2, q.y2) - max(p.y1, q.y1) > _TOL):
                        raise ModelError(
                            f"patches[{i}] (centre {p.center} m) and patches[{j}] (centre "
                            f"{q.center} m) overlap on the {face} face")

    # ------------------------------------------------------------------ structure
    @property
    def mode_indices(self) -> np.ndarray:
        """``(n_modes, 2)`` integer array of the assumed modes ``(m, n)``."""
        return self._mn.copy()

    @property
    def wavenumbers(self) -> tuple[np.ndarray, np.ndarray]:
        """``(k_m, l_n) = (m pi / a, n pi / b)`` per assumed mode."""
        return (np.pi * self._mn[:, 0] / self.plate.length_x,
                np.pi * self._mn[:, 1] / self.plate.length_y)

    @property
    def drive_patches(self) -> list[PlatePatch]:
        return [p for p in self.patches if p.role in ("pair", "actuator")]

    @property
    def disturbance_patches(self) -> list[PlatePatch]:
        return [p for p in self.patches if p.role == "disturbance"]

    @property
    def sensor_patches(self) -> list[PlatePatch]:
        return [p for p in self.patches if p.senses]

    def mode_shapes(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Assumed modes ``psi_i(x, y)`` at the points ``(x[k], y[k])``: ``(npts, n_modes)``."""
        x, y = np.broadcast_arrays(np.atleast_1d(np.asarray(x, float)),
                                   np.atleast_1d(np.asarray(y, float)))
        k, l_ = self.wavenumbers
        return np.sin(np.outer(x.ravel(), k)) * np.sin(np.outer(y.ravel(), l_))

    def mode_slopes(self, x: np.ndarray | float, y: np.ndarray | float
                    ) -> tuple[np.ndarray, np.ndarray]:
        """``(d psi_i / dx, d psi_i / dy)`` at the points, each ``(npts, n_modes)``."""
        x, y = np.broadcast_arrays(np.atleast_1d(np.asarray(x, float)),
                                   np.atleast_1d(np.asarray(y, float)))
        k, l_ = self.wavenumbers
        X, Y = np.outer(x.ravel(), k), np.outer(y.ravel(), l_)
        return k * np.cos(X) * np.sin(Y), l_ * np.sin(X) * np.cos(Y)

    def _overlaps(self, p: PlatePatch):
        """Sin and cos overlap integrals over the patch, per pair of assumed modes."""
        a, b = self.plate.length_x, self.plate.length_y
        mu, im = np.unique(self._mn[:, 0], return_inverse=True)
        nu, jn = np.unique(self._mn[:, 1], return_inverse=True)
        sx = sin_overlap(mu, mu, a, p.x1, p.x2)[np.ix_(im, im)]
        sy = sin_overlap(nu, nu, b, p.y1, p.y2)[np.ix_(jn, jn)]
        cx = cos_overlap(mu, mu, a, p.x1, p.x2)[np.ix_(im, im)]
        cy = cos_overlap(nu, nu, b, p.y1, p.y2)[np.ix_(jn, jn)]
        return sx * sy, cx * cy

    def _patch_matrices(self, p: PlatePatch) -> tuple[np.ndarray, np.ndarray]:
        mat = p.material
        SS, CC = self._overlaps(p)
        k, l_ = self.wavenumbers
        k2, l2 = k**2, l_**2
        mass = mat.density * mat.thickness * p.layers * SS
        half = self.plate.thickness / 2
        d_layer = mat.modulus / (1 - p.poisson**2) * ((half + mat.thickness) ** 3 - half**3) / 3
        lap = np.outer(k2 + l2, k2 + l2) * SS
        twist = (np.outer(k2, l2) + np.outer(l2, k2)) * SS - 2 * np.outer(k * l_, k * l_) * CC
        stiff = d_layer * p.layers * (lap - (1 - p.poisson) * twist)
        return mass, stiff

    def coupling(self, p: PlatePatch) -> np.ndarray:
        """Modal moment per volt (and charge per unit q) of ``p``: the boundary integral
        ``e z_c oint d psi_i / dn ds`` (module docstring), in closed form."""
        a, b = self.plate.length_x, self.plate.length_y
        m, n = self._mn[:, 0], self._mn[:, 1]
        k, l_ = self.wavenumbers
        z_c = (self.plate.thickness + p.material.thickness) / 2
        edges_x = k * (np.cos(k * p.x2) - np.cos(k * p.x1)) * sin_integral(n, b, p.y1, p.y2)
        edges_y = l_ * (np.cos(l_ * p.y2) - np.cos(l_ * p.y1)) * sin_integral(m, a, p.x1, p.x2)
        return p.coupling_constant * z_c * (edges_x + edges_y)

    @property
    def mass_matrix(self) -> np.ndarray:
        pl = self.plate
        M = np.eye(self.n_modes) * pl.density * pl.thickness * pl.length_x * pl.length_y / 4
        if not self.bare:
            for p in self.patches:
                M = M + self._patch_matrices(p)[0]
        return (M + M.T) / 2

    @property
    def stiffness_matrix(self) -> np.ndarray:
        pl = self.plate
        k, l_ = self.wavenumbers
        K = np.diag(pl.flexural_rigidity * (k**2 + l_**2) ** 2 * pl.length_x * pl.length_y / 4)
        if not self.bare:
            for p in self.patches:
                K = K + self._patch_matrices(p)[1]
        return (K + K.T) / 2

    @property
    def damping_ratios(self) -> np.ndarray:
        return np.broadcast_to(np.asarray(self.plate.damping, float), (self.n_modes,)).copy()

    def with_modes(self, n_modes: int) -> PiezoPlate:
        return replace(self, n_modes=n_modes, mode_set=None)

    def with_damping(self, damping: float | Sequence[float]) -> PiezoPlate:
        d = damping if np.isscalar(damping) else tuple(float(v) for v in damping)
        return replace(self, plate=replace(self.plate, damping=d))


# ---------------------------------------------------------------------- presets
PLATE_PRESETS: dict[str, dict[str, Any]] = {
    "plate4": {
        "pairs": ((0.115, 0.108), (0.355, 0.076), (0.185, 0.296), (0.415, 0.248)),
        "disturbance": (0.29, 0.33),
        "description": "0.5 m x 0.4 m x 2 mm aluminium plate (6061-T6), simply supported; four "
        "collocated 55 x 27 mm PZT-5A pairs at (0.115, 0.108), (0.355, 0.076), (0.185, 0.296), "
        "(0.415, 0.248) m, disturbance patch at (0.29, 0.33) m",
    },
}


def plate_preset(name: str = "plate4", n_modes: int = 10, **kwargs: Any) -> PiezoPlate:
    """A plate layout of :data:`PLATE_PRESETS`.

    ``plate4``: the plate of :class:`PlateProperties` (6061-T6, ASM handbook constants,
    a 0.5 x 0.4 m, 2 mm panel: first mode ~50 Hz, 100 modes reach ~3 kHz) with four
    collocated pairs of the dissertation's 55 x 27 mm patches. The centres avoid the low
    modes' nodal lines (``x/a``, ``y/b`` are not simple fractions), so every pair sees
    most modes. ``kwargs`` go to :class:`PiezoPlate` (``plate``, ``sensing``, ``bare``).
    """
    if name not in PLATE_PRESETS:
        raise ModelError(f"unknown plate preset {name!r}; choose one of {sorted(PLATE_PRESETS)}")
    spec = PLATE_PRESETS[name]
    patches = [PlatePatch(spec["disturbance"], role="disturbance", name="disturbance")]
    patches += [PlatePatch(c, role="pair", name=f"pair{i + 1}")
                for i, c in enumerate(spec["pairs"])]
    return PiezoPlate(patches=tuple(patches), n_modes=n_modes, **kwargs)


def plot_plate(plate: PiezoPlate, mode: int = 1, path: str | Path | None = None,
               formats: Sequence[str] = ("png",)):
    """Figure of the plate, its patches and the eigenmode ``mode`` (1-based).

    The mode shape is the eigenvector of the full model (patches included), normalised
    to a peak of 1. Returns the figure, or the written paths when ``path`` is given.
    """
    from ..plotting import save, style

    with style():
        fig = _plate_fig(plate, mode)
    if path is None:
        return fig
    return save(fig, path, formats)


def _plate_fig(plate: PiezoPlate, mode: int):
    from ..plotting import figure

    w, phi = plate.eigen()
    if not 1 <= mode <= plate.n_modes:
        raise ModelError(f"mode must be 1..{plate.n_modes}, got {mode}")
    a, b = plate.plate.length_x, plate.plate.length_y
    xg, yg = np.meshgrid(np.linspace(0, a, 121), np.linspace(0, b, 97))
    shape = (plate.mode_shapes(xg, yg) @ phi[:, mode - 1]).reshape(xg.shape)
    shape = shape / shape.ravel()[np.argmax(np.abs(shape))]
    fig, ax = figure(figsize=(6.4, 4.6))
    cs = ax.contourf(xg, yg, shape, levels=21, cmap="RdBu_r", vmin=-1, vmax=1)
    fig.colorbar(cs, ax=ax, label="normalised displacement w / max|w|")
    colors = {"pair": "k", "actuator": "tab:green", "sensor": "tab:purple",
              "disturbance": "tab:orange"}
    labels = {"pair": "pair", "actuator": "act", "sensor": "sen", "disturbance": "dist"}
    count = {"pair": 0, "actuator": 0, "sensor": 0, "disturbance": 0}
    for p in plate.patches:
        count[p.role] += 1
        ax.add_patch(_rectangle(p, colors[p.role]))
        ax.text(*p.center, f"{labels[p.role]}{count[p.role]}", ha="center", va="center",
                fontsize=7, color="k")
    ax.set_xlim(0, a)
    ax.set_ylim(0, b)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"simply supported plate {a} m x {b} m x {plate.plate.thickness * 1e3:g} mm"
                 f"\nmode {mode} of {plate.n_modes}: {w[mode - 1] / (2 * np.pi):.1f} Hz "
                 "(patches: solid = top face, dashed = bottom)")
    return fig


def _rectangle(p: PlatePatch, color: str):
    from matplotlib.patches import Rectangle

    return Rectangle((p.x1, p.y1), p.size[0], p.size[1], fill=False, lw=1.2, ec=color,
                     ls="-" if p.face == "top" else "--")
