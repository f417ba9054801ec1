"""The regression model and the result of the modal RLS (Chapter VI, eq. 6-5, 6-7, 6-8).

:class:`ModalRegressionModel` holds the known numerators of eq. 6-5 (sensor and input
residues of each mode) and the nominal modal parameters ``a_n = 2 zeta_n omega_n``,
``omega_n^2``; :class:`RLSResult` the estimates over time. The estimators that use
them are in :mod:`ftavc.fdi.rls` (split from it; both names are re-exported there).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .._validation import check_positive
from ..exceptions import DesignError, ModelError

__all__ = ["ModalNumerators", "ModalRegressionModel", "RLSResult", "check_numerators",
           "hold_matrices", "input_columns", "quadratic_unpack", "signal_matrix"]


def input_columns(msys, inputs: Sequence[str] | None) -> tuple[list[str], list[int]]:
    """``(names, columns)`` of the beam model's inputs ``inputs`` (``None``: all), a
    :class:`ModelError` naming the unknown ones (both eq. 6-5 models' ``from_beam``)."""
    labels = list(msys.input_labels)
    names = labels if inputs is None else list(inputs)
    missing = [n for n in names if n not in labels]
    if missing:
        raise ModelError(f"inputs {missing} are not inputs of the beam model {labels}")
    return names, [labels.index(n) for n in names]


def check_numerators(model) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Validate the fields both eq. 6-5 models share (``sensor_residues (ny, N)``,
    ``input_residues (N, nu)``, ``nominal_a``, ``nominal_w2`` per mode, names, sensing):
    named :class:`ModelError` for wrong shapes or non-finite values; returns the arrays
    ``(C, B, a, w2)``."""
    C = np.asarray(model.sensor_residues, float)
    B = np.asarray(model.input_residues, float)
    if C.ndim != 2 or B.ndim != 2 or B.shape[0] != C.shape[1]:
        raise ModelError(f"sensor_residues (ny, N) and input_residues (N, nu) disagree: "
                         f"{C.shape}, {B.shape}")
    N = C.shape[1]
    a, w2 = (np.atleast_1d(np.asarray(v, float)) for v in (model.nominal_a, model.nominal_w2))
    if a.shape != (N,) or w2.shape != (N,):
        raise ModelError(f"nominal_a and nominal_w2 must have {N} entries (one per mode)")
    if not all(np.all(np.isfinite(v)) for v in (C, B, a, w2)):
        raise ModelError("the numerators and nominal parameters must be finite")
    check_positive(w2, "nominal_w2")
    if len(model.output_names) != C.shape[0] or len(model.input_names) != B.shape[1]:
        raise ModelError(f"{len(model.output_names)} output / {len(model.input_names)} input "
                         f"names for residues {C.shape} / {B.shape}")
    if model.sensing not in ("strain_rate", "strain"):
        raise ModelError(f"sensing must be 'strain_rate' or 'strain', got {model.sensing!r}")
    return C, B, a, w2


def hold_matrices(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, ...]:
    """``x+ = Phi x + G0 u + G1 u'`` for inputs with value ``u`` and slope ``u'`` on the
    interval (exact: one matrix exponential of ``[[A, B, 0], [0, 0, I], [0, 0, 0]] dt``);
    ZOH channels have zero slope."""
    import scipy.linalg as sla

    n, m = B.shape
    M = np.zeros((n + 2 * m, n + 2 * m))
    M[:n, :n] = A
    M[:n, n:n + m] = B
    M[n:n + m, n + m:] = np.eye(m)
    E = sla.expm(M * dt)
    return E[:n, :n], E[:n, n:n + m], E[:n, n + m:]


def quadratic_unpack(vals: np.ndarray, p: int, dR: np.ndarray, db: np.ndarray,
                     dzz: np.ndarray, n: int) -> None:
    """Scatter the quadratic forms of mode ``n`` (columns: the pairs ``(i, j), i <= j < p``,
    then ``(i, p)``, then ``(p, p)``) into ``dR[:, n]`` (symmetric), ``db[:, n]``,
    ``dzz[:, n]`` (the information increments of eq. 6-8)."""
    r = 0
    for i in range(p):
        for j in range(i, p):
            dR[:, n, i, j] = vals[:, r]
            dR[:, n, j, i] = vals[:, r]
            r += 1
    db[:, n, :] = vals[:, r:r + p]
    dzz[:, n] = vals[:, r + p]


def signal_matrix(inputs, names: Sequence[str], T: int) -> np.ndarray:
    """``(T, len(names))`` input record of an estimator: from a mapping name -> samples
    (every name required) or an array (columns in ``names`` order); named errors for a
    missing signal, a wrong shape or non-finite samples."""
    if isinstance(inputs, Mapping):
        missing = [n for n in names if n not in inputs]
        if missing:
            raise ModelError(f"inputs is missing signals {missing}")
        u = np.column_stack([np.asarray(inputs[n], float).reshape(-1) for n in names])
    else:
        u = np.asarray(inputs, float)
        u = u[:, None] if u.ndim == 1 else u
    if u.shape != (T, len(names)):
        raise ModelError(f"inputs must have shape ({T}, {len(names)}) for {list(names)}, "
                         f"got {u.shape}")
    if not np.all(np.isfinite(u)):
        raise ModelError("inputs has non-finite samples")
    return u


# --------------------------------------------------------------------------- model
@dataclass(frozen=True)
class ModalNumerators:
    """The fields both eq. 6-5 models share (:class:`ModalRegressionModel`,
    :class:`ftavc.fdi.rls_pem.PartialFractionModel`): known numerators, nominal modal
    parameters, signal names, sensing and the known remainder; validated by
    :func:`check_numerators` in each model's ``__post_init__``."""

    sensor_residues: np.ndarray  # (ny, N)
    input_residues: np.ndarray  # (N, nu)
    nominal_a: np.ndarray
    nominal_w2: np.ndarray
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    sensing: str = "strain_rate"
    residual: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


@dataclass(frozen=True)
class ModalRegressionModel(ModalNumerators):
    """Known numerators of eq. 6-5 and the nominal modal parameters.

    ``y = sensor_residues @ m`` with ``m`` the modal velocities (strain-rate
    sensing) or modal displacements (strain sensing); the modal force of mode ``n``
    is ``w_n = input_residues[n] @ u`` over the inputs ``input_names``.

    Parameters
    ----------
    sensor_residues : (ny, N) array
    input_residues : (N, nu) array
    nominal_a : (N,) array
        ``2 zeta_n omega_n`` (rad/s).
    nominal_w2 : (N,) array
        ``omega_n^2`` (rad^2/s^2).
    input_names, output_names : sequence of str
    sensing : {"strain_rate", "strain"}
    residual : (A_r, B_r, C_r) or None
        Known (not estimated) dynamics of the remaining modes, continuous-time, from
        the inputs ``input_names`` to the sensors. Their response is computed from the
        known inputs and subtracted from ``y`` before the modal filter, so that modes
        beyond the estimated ones do not leak into the regression
        (:meth:`from_beam` with ``n_estimated``).
    """

    _pinv: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        C, B, a, w2 = check_numerators(self)
        check_positive(a, "nominal_a", allow_zero=True)
        N = C.shape[1]
        sv = np.linalg.svd(C, compute_uv=False)
        if C.shape[0] < N or sv[-1] <= 1e-10 * sv[0]:
            raise DesignError(
                f"rank(sensor_residues) < {N}: {C.shape[0]} sensors cannot separate {N} modes, "
                "so the sum-of-modes regression (eq. 6-5) is not linear in (a_n, omega_n^2); "
                "estimate fewer modes (ModalRegressionModel.from_beam(beam, n_estimated=k), "
                "the others known) or add sensors"
            )
        for name, val in (("sensor_residues", C), ("input_residues", B), ("nominal_a", a),
                          ("nominal_w2", w2)):
            object.__setattr__(self, name, val)
        if self.residual is not None:
            Ar, Br, Cr = (np.asarray(mat, float) for mat in self.residual)
            nr = Ar.shape[0]
            if Ar.shape != (nr, nr) or Br.shape != (nr, B.shape[1]) or Cr.shape != (C.shape[0], nr):
                raise ModelError(
                    f"residual (A, B, C) must be ({nr}x{nr}, {nr}x{B.shape[1]}, "
                    f"{C.shape[0]}x{nr}), got {Ar.shape}, {Br.shape}, {Cr.shape}"
                )
            object.__setattr__(self, "residual", (Ar, Br, Cr))
        object.__setattr__(self, "input_names", tuple(self.input_names))
        object.__setattr__(self, "output_names", tuple(self.output_names))
        object.__setattr__(self, "_pinv", np.linalg.pinv(C))

    @classmethod
    def from_beam(
        cls, beam, inputs: Sequence[str] | None = None, n_estimated: int | None = None
    ) -> ModalRegressionModel:
        """Numerators and modal parameters of a :class:`~ftavc.models.PiezoBeam`.

        ``inputs`` selects the known inputs by label (default: every input, i.e. the
        disturbance drive ``d`` and the actuators ``u1..um``). ``n_estimated`` (default:
        all modes) estimates only the first modes; the others become the known
        ``residual`` dynamics (nominal), subtracted from the measurements.
        """
        msys = beam.modal_statespace()
        N = beam.n_modes
        ne = N if n_estimated is None else int(n_estimated)
        if not 1 <= ne <= N:
            raise ModelError(f"n_estimated must be in 1..{N}, got {n_estimated}")
        w, _ = beam.eigen()
        z = beam.damping_ratios
        names, cols = input_columns(msys, inputs)
        Bm = np.asarray(msys.B)[N:, cols]
        Cfull = np.asarray(msys.C)
        Cm = Cfull[:, N:] if beam.sensing == "strain_rate" else Cfull[:, :N]
        residual = None
        if ne < N:
            idx = np.arange(ne, N)
            sel = np.concatenate([idx, N + idx])
            A = np.asarray(msys.A)
            residual = (A[np.ix_(sel, sel)], np.asarray(msys.B)[sel][:, cols], Cfull[:, sel])
        return cls(Cm[:, :ne], Bm[:ne], 2 * z[:ne] * w[:ne], w[:ne] ** 2, tuple(names),
                   tuple(msys.output_labels), beam.sensing, residual)

    @property
    def n_modes(self) -> int:
        return int(self.sensor_residues.shape[1])

    @property
    def nominal_frequencies_hz(self) -> np.ndarray:
        return np.sqrt(self.nominal_w2) / (2 * np.pi)

    def nominal_theta(self, estimate_gain: bool = False) -> np.ndarray:
        """``(N, p)`` array of ``[a_n, omega_n^2]`` (and ``g_n = 1``)."""
        cols = [self.nominal_a, self.nominal_w2]
        if estimate_gain:
            cols.append(np.ones(self.n_modes))
        return np.column_stack(cols)

    def modal_signals(self, y: np.ndarray) -> np.ndarray:
        """``m = C^+ y`` for samples ``y`` of shape ``(T, ny)``."""
        return np.asarray(y, float) @ self._pinv.T

    def modal_forces(self, u: np.ndarray) -> np.ndarray:
        """``w = u B_v^T`` for samples ``u`` of shape ``(T, nu)``."""
        return np.asarray(u, float) @ self.input_residues.T


# --------------------------------------------------------------------------- result
@dataclass
class RLSResult:
    """Estimates over time.

    Attributes
    ----------
    t : (T,) sample times (s)
    theta : (T, N, p) estimates ``[a_n, omega_n^2 (, g_n)]`` at each sample
    P : (T, N, p, p) RLS matrix ``P`` of eq. 6-8 (per mode, in physical parameter units)
    residual_ms : (T, N) exponentially weighted mean-square equation error
        ``int w (z - phi^T theta(t))^2 / int w`` (in normalised signal units)
    covariance : (T, N, p, p) approximate parameter covariance ``sigma_e^2 P``
        (continuous RLS: ``sigma_e^2 dt P`` -- the equation error treated as white at
        the sample rate; it is coloured by the state-variable filter, so read it as an
        order of magnitude)
    """

    t: np.ndarray
    theta: np.ndarray
    P: np.ndarray
    residual_ms: np.ndarray
    covariance: np.ndarray
    method: str = "continuous"
    alpha: float = 0.0
    info: dict = field(default_factory=dict)

    @property
    def a(self) -> np.ndarray:
        return self.theta[..., 0]

    @property
    def omega2(self) -> np.ndarray:
        return self.theta[..., 1]

    @property
    def frequencies_hz(self) -> np.ndarray:
        """``sqrt(omega_n^2) / 2 pi`` (NaN while the estimate of omega_n^2 is <= 0)."""
        w2 = self.omega2
        with np.errstate(invalid="ignore"):
            return np.where(w2 > 0, np.sqrt(np.abs(w2)), np.nan) / (2 * np.pi)

    @property
    def damping_ratios(self) -> np.ndarray:
        w2 = self.omega2
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(w2 > 0, self.a / (2 * np.sqrt(np.abs(w2))), np.nan)

    @property
    def frequency_std_hz(self) -> np.ndarray:
        """Delta-method standard deviation of the frequency estimates (Hz)."""
        w2 = np.abs(self.omega2)
        var = np.clip(self.covariance[..., 1, 1], 0, None)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.sqrt(var) / (2 * np.sqrt(w2)) / (2 * np.pi)

    def settling_time(
        self, target_hz: np.ndarray, rel_tol: float = 0.01, start: float = 0.0
    ) -> np.ndarray:
        """Per mode, the first time after ``start`` from which ``|f/target - 1| <= rel_tol``
        holds to the end of the record, minus ``start`` (NaN if never)."""
        target = np.broadcast_to(np.asarray(target_hz, float), (self.theta.shape[1],))
        f = self.frequencies_hz
        sel = self.t >= start
        out = np.full(target.shape, np.nan)
        for n in range(target.size):
            ok = np.abs(f[sel, n] / target[n] - 1) <= rel_tol
            if ok.size == 0 or not ok[-1]:
                continue
            bad = np.flatnonzero(~ok)
            k = 0 if bad.size == 0 else bad[-1] + 1
            out[n] = self.t[sel][k] - start
        return out
