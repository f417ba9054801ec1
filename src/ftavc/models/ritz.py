"""The state-space plumbing every Rayleigh-Ritz piezo structure shares (beam, plate).

A structure class provides ``mass_matrix``, ``stiffness_matrix``, ``damping_ratios``,
``coupling(patch)``, the patch lists ``drive_patches`` / ``disturbance_patches`` /
``sensor_patches``, ``n_modes`` and the sensing fields (``sensing``, ``transimpedance``,
``charge_gain``); :class:`RitzModel` turns them into eq. 3-3,
``M q'' + D q' + K q = Theta u``, ``y = Theta_s^T q'`` (or ``q``), with the project's labels
(inputs ``d``/``d1..``, ``u1..``; outputs ``y1..``; states ``q1.., dq1..``).
"""

from __future__ import annotations

from typing import Any

import control
import numpy as np

from . import piezo

__all__ = ["RitzModel"]


class RitzModel:
    """Mixin: modal analysis and python-control models of a Ritz piezo structure."""

    #: prefix of the python-control system names (``piezo_beam_20modes``)
    model_name = "piezo_structure"

    n_modes: int
    sensing: str
    transimpedance: float
    charge_gain: float

    # provided by the structure -------------------------------------------------------
    mass_matrix: np.ndarray
    stiffness_matrix: np.ndarray
    damping_ratios: np.ndarray
    drive_patches: list[Any]
    disturbance_patches: list[Any]
    sensor_patches: list[Any]

    def coupling(self, p: Any) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    # modal analysis ----------------------------------------------------------------
    def eigen(self) -> tuple[np.ndarray, np.ndarray]:
        """Undamped natural frequencies (rad/s) and mass-normalised eigenvectors."""
        return piezo.eigen(self.stiffness_matrix, self.mass_matrix)

    @property
    def natural_frequencies_hz(self) -> np.ndarray:
        return self.eigen()[0] / (2 * np.pi)

    @property
    def damping_matrix(self) -> np.ndarray:
        """Modal damping ``zeta_n`` applied in the undamped eigenbasis."""
        w, phi = self.eigen()
        return piezo.damping_matrix(self.mass_matrix, w, phi, self.damping_ratios)

    def _columns(self, patches: list[Any]) -> np.ndarray:
        cols = [self.coupling(p) for p in patches]
        return np.column_stack(cols) if cols else np.zeros((self.n_modes, 0))

    @property
    def actuation_matrix(self) -> np.ndarray:
        """``Theta`` for the control inputs, n_modes x n_actuators."""
        return self._columns(self.drive_patches)

    @property
    def disturbance_matrix(self) -> np.ndarray:
        """``Theta_d`` for the disturbance inputs, n_modes x n_disturbances."""
        return self._columns(self.disturbance_patches)

    @property
    def sensing_matrix(self) -> np.ndarray:
        """``Theta_s^T``, n_sensors x n_modes (charge per unit generalised coordinate)."""
        rows = [self.coupling(p) for p in self.sensor_patches]
        return np.vstack(rows) if rows else np.zeros((0, self.n_modes))

    # names -------------------------------------------------------------------------
    @property
    def input_names(self) -> list[str]:
        return piezo.input_names(len(self.disturbance_patches), len(self.drive_patches))

    @property
    def output_names(self) -> list[str]:
        return [f"y{i + 1}" for i in range(len(self.sensor_patches))]

    @property
    def state_names(self) -> list[str]:
        n = self.n_modes
        return [f"q{i + 1}" for i in range(n)] + [f"dq{i + 1}" for i in range(n)]

    # models ------------------------------------------------------------------------
    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, C, D)`` of eq. 3-3 with ``x = [q, qdot]``, ``u = [d..., u...]``."""
        Theta = np.hstack([self.disturbance_matrix, self.actuation_matrix])
        return piezo.second_order_matrices(
            self.mass_matrix, self.stiffness_matrix, self.damping_matrix, Theta,
            self.sensing_matrix, self.sensing, self.transimpedance, self.charge_gain,
        )

    def statespace(self) -> control.StateSpace:
        """Continuous-time python-control model with named inputs, outputs and states."""
        A, B, C, D = self.matrices()
        piezo.check_io(B, C)
        return control.ss(A, B, C, D, inputs=self.input_names, outputs=self.output_names,
                          states=self.state_names, name=f"{self.model_name}_{self.n_modes}modes")

    def modal_statespace(self) -> control.StateSpace:
        """The same model in decoupled modal coordinates ``x = [eta, eta_dot]``.

        ``q = Phi eta`` with ``Phi^T M Phi = I``; each mode is
        ``eta_n'' + 2 zeta_n w_n eta_n' + w_n^2 eta_n = phi_n^T Theta u``.
        """
        w, phi = self.eigen()
        Theta = np.hstack([self.disturbance_matrix, self.actuation_matrix])
        A, B, C, D = piezo.modal_matrices(w, self.damping_ratios, phi.T @ Theta,
                                          self.sensing_matrix @ phi, self.sensing,
                                          self.transimpedance, self.charge_gain)
        piezo.check_io(B, C)
        n = self.n_modes
        states = [f"eta{i + 1}" for i in range(n)] + [f"deta{i + 1}" for i in range(n)]
        return control.ss(A, B, C, D, inputs=self.input_names, outputs=self.output_names,
                          states=states, name=f"{self.model_name}_modal_{n}modes")
