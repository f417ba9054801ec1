"""Code shared by the piezo-structure models (beam, plate, modal structures).

* closed-form overlap integrals of the assumed modes (``sin_overlap``, ``cos_overlap``,
  ``sin_integral``);
* the sensing read-outs of Chapter III (strain rate into a transimpedance amplifier,
  strain/charge into a charge amplifier) as one output-matrix builder;
* the second-order assembly of eq. 3-2 / 3-3 in Ritz coordinates and in decoupled modal
  coordinates, with modal damping;
* the memory guard of large models (:func:`check_model_size`, raising
  :class:`~ftavc.exceptions.ResourceError` with the estimate).

:class:`~ftavc.models.beam.PiezoBeam`, :class:`~ftavc.models.plate.PiezoPlate` and
:class:`~ftavc.models.modal_structure.ModalStructure` all build their state-space models
here, so the three give the same conventions (``x = [q, qdot]`` or ``[eta, eta_dot]``,
inputs ``d.., u..``, outputs ``y..``).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from .._validation import array_bytes, check_memory
from ..exceptions import ModelError

__all__ = [
    "SENSING",
    "check_io",
    "check_model_size",
    "cos_overlap",
    "damping_matrix",
    "eigen",
    "input_names",
    "modal_matrices",
    "output_matrix",
    "second_order_matrices",
    "sin_integral",
    "sin_overlap",
]

SENSING = ("strain_rate", "strain")


def _wavenumbers(m: np.ndarray, n: np.ndarray, length: float):
    km = np.pi * np.asarray(m, float)[:, None] / length
    kn = np.pi * np.asarray(n, float)[None, :] / length
    return km, kn


def sin_overlap(m: np.ndarray, n: np.ndarray, length: float, x1: float, x2: float) -> np.ndarray:
    """Closed form of ``int_{x1}^{x2} sin(m pi x/L) sin(n pi x/L) dx`` for all m, n.

    ``m`` and ``n`` are integer arrays; the result has shape ``(m.size, n.size)``.
    """
    km, kn = _wavenumbers(m, n, length)
    diff = km - kn
    summ = km + kn
    same = np.isclose(diff, 0.0)
    safe = np.where(same, 1.0, diff)

    def prim(x: float) -> np.ndarray:
        off = np.sin(safe * x) / (2 * safe) - np.sin(summ * x) / (2 * summ)
        diag = x / 2 - np.sin(summ * x) / (2 * summ)
        return np.where(same, diag, off)

    return prim(x2) - prim(x1)


def cos_overlap(m: np.ndarray, n: np.ndarray, length: float, x1: float, x2: float) -> np.ndarray:
    """Closed form of ``int_{x1}^{x2} cos(m pi x/L) cos(n pi x/L) dx`` (m, n >= 1)."""
    km, kn = _wavenumbers(m, n, length)
    diff = km - kn
    summ = km + kn
    same = np.isclose(diff, 0.0)
    safe = np.where(same, 1.0, diff)

    def prim(x: float) -> np.ndarray:
        off = np.sin(safe * x) / (2 * safe) + np.sin(summ * x) / (2 * summ)
        diag = x / 2 + np.sin(summ * x) / (2 * summ)
        return np.where(same, diag, off)

    return prim(x2) - prim(x1)


def sin_integral(m: np.ndarray, length: float, x1: float, x2: float) -> np.ndarray:
    """``int_{x1}^{x2} sin(m pi x / L) dx`` for every entry of ``m``."""
    k = np.pi * np.asarray(m, float) / length
    return (np.cos(k * x1) - np.cos(k * x2)) / k


def check_model_size(n_modes: int, what: str) -> None:
    """Memory guard of a second-order model with ``n_modes`` coordinates.

    The assembly holds about ten ``n x n`` (mass, stiffness, damping, eigenvectors and the
    plate's overlap temporaries) and four ``2n x 2n`` float64 arrays (``A``, the block
    temporary, python-control's copy, the modal form) at once. Uses the project's
    memory guard (:func:`ftavc._validation.check_memory`, :class:`ResourceError`).
    """
    n = int(n_modes)
    nbytes = array_bytes(*([(n, n)] * 10 + [(2 * n, 2 * n)] * 4))
    check_memory(nbytes, f"a {what} model with {n_modes} modes")


def output_matrix(S: np.ndarray, sensing: str, transimpedance: float,
                  charge_gain: float) -> np.ndarray:
    """Sensor output matrix on ``x = [q, qdot]`` from the charge matrix ``S = Theta_s^T``.

    ``"strain_rate"``: ``y = R_t S qdot`` (patch current into a ``R_t`` V/A
    transimpedance amplifier); ``"strain"``: ``y = S q / C_f`` (charge amplifier of gain
    ``charge_gain = 1/C_f`` V/C).
    """
    if sensing == "strain_rate":
        return np.hstack([np.zeros_like(S), transimpedance * S])
    if sensing == "strain":
        return np.hstack([charge_gain * S, np.zeros_like(S)])
    raise ModelError(f"sensing must be one of {SENSING}, got {sensing!r}")


def damping_matrix(M: np.ndarray, w: np.ndarray, phi: np.ndarray, zeta: np.ndarray) -> np.ndarray:
    """Modal damping ``D_d = M Phi diag(2 zeta_n omega_n) Phi^T M`` (``Phi^T M Phi = I``)."""
    Mphi = M @ phi
    return Mphi @ np.diag(2 * zeta * w) @ Mphi.T


def eigen(K: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Undamped natural frequencies (rad/s) and mass-normalised eigenvectors of ``(K, M)``."""
    lam, phi = sla.eigh(K, M)
    if np.any(lam <= 0):
        raise ModelError("stiffness matrix is not positive definite")
    return np.sqrt(lam), phi


def second_order_matrices(
    M: np.ndarray, K: np.ndarray, Dd: np.ndarray, Theta: np.ndarray, S: np.ndarray,
    sensing: str, transimpedance: float, charge_gain: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C, D)`` of eq. 3-3 with ``x = [q, qdot]``.

    ``M qdd + D_d qd + K q = Theta u`` (eq. 3-2), ``y`` from :func:`output_matrix`.
    """
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ Dd]])
    B = np.vstack([np.zeros((n, Theta.shape[1])), Minv @ Theta])
    C = output_matrix(S, sensing, transimpedance, charge_gain)
    D = np.zeros((C.shape[0], B.shape[1]))
    return A, B, C, D


def modal_matrices(
    w: np.ndarray, zeta: np.ndarray, Bq: np.ndarray, Sq: np.ndarray, sensing: str,
    transimpedance: float, charge_gain: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Decoupled modal model ``x = [eta, eta_dot]``.

    ``eta_n'' + 2 zeta_n w_n eta_n' + w_n^2 eta_n = Bq[n] u``, ``y = C(Sq)`` with ``Bq =
    Phi^T Theta`` (modal force per volt) and ``Sq = Theta_s^T Phi`` (charge per unit modal
    coordinate).
    """
    n = w.size
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.diag(w**2), -np.diag(2 * zeta * w)]])
    B = np.vstack([np.zeros((n, Bq.shape[1])), Bq])
    C = output_matrix(Sq, sensing, transimpedance, charge_gain)
    D = np.zeros((C.shape[0], B.shape[1]))
    return A, B, C, D


def input_names(n_disturbances: int, n_actuators: int) -> list[str]:
    """``d`` (one disturbance) or ``d1, d2..``, then ``u1..um``."""
    dn = ["d"] if n_disturbances == 1 else [f"d{i + 1}" for i in range(n_disturbances)]
    return dn + [f"u{i + 1}" for i in range(n_actuators)]


def check_io(B: np.ndarray, C: np.ndarray) -> None:
    """A state-space model needs an input and an output."""
    if B.shape[1] == 0 or C.shape[0] == 0:
        raise ModelError(
            "a state-space model needs at least one driven patch (pair, actuator or "
            f"disturbance) and one sensing patch (pair or sensor); got {B.shape[1]} inputs "
            f"and {C.shape[0]} outputs"
        )
