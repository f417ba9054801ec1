"""Sensor-noise criterion for the Levine-Athans design (issue 18, ``sensor_noise``).

The noise-free SOF cost ``tr(P X0)`` (eq. 3-6, ``X0 = B_d B_d^T``) charges only the modes
the disturbance excites. On collocated strain-rate plates (``C B != 0``) its optimum is
degenerate: a high-gain point in continuous time, and in discrete time a closed-loop
pole that hugs ``z = -1`` (``1 - max|z|`` ~ 1e-7..1e-9), because ``B_d B_d^T`` never
excites that Nyquist mode. A physically present sensor noise ``v`` enters the loop
through ``u = -K (y + v)``: the cost then charges every mode ``K`` excites and every high
gain. It is added as a design-model augmentation, like the disturbance shaping of
:mod:`._sof_shaping`, so the optimiser, gradient and Hessian run unchanged.

Discrete plant, white noise at the sample rate (RMS ``sigma_i`` per sensor), exact::

    x_v[k+1] = w_v[k],        y = C x + x_v,        E[w_v w_v^T] = V = diag(sigma^2)
    A_aug = blkdiag(A, 0),  B_aug = [B; 0],  C_aug = [C, I],
    Q_aug = blkdiag(Q, 0),  X0_aug = blkdiag(X0, V).

``x_v[k]`` is then white with covariance ``V`` and ``tr(P_aug X0_aug)`` equals the
stationary ``E[x^T Q x + u^T R u]`` per sample of the loop driven by white disturbance
(covariance ``X0``) and white sensor noise, including the direct term ``tr(R K V K^T)``
(it comes from ``Q_K = Q_aug + C_aug^T K^T R K C_aug``).

Continuous plant: white noise through a static gain has infinite ``E[u^T R u]``, so a
noise bandwidth is required: ``x_v' = -a x_v + sigma sqrt(2 a) w`` (``a = 2 pi
noise_band_hz``, stationary variance ``sigma^2``): ``A_v = -a I``, ``X0_v = 2 a V``.
A discrete plant with a band uses the exact sampling of that process, ``x_v[k+1] =
phi x_v[k] + sigma sqrt(1 - phi^2) w[k]`` with ``phi = e^{-a dt}`` (the ZOH pole of the
filter; the input gain keeps the stationary RMS ``sigma`` at any ``a dt``, which a plain
ZOH of the filter driven by unit discrete noise would not): ``A_v = phi I``,
``X0_v = (1 - phi^2) V``.

The closed loop is block triangular (``[[A - B K C, -B K], [0, A_v]]``): its poles are
the plant loop's plus ``p`` at ``z = 0`` (``e^{-a dt}``, ``-a``). The gain stays an
``m x p`` static gain on ``y``. With a shaped disturbance the noise states are appended
after the filter states (both augmentations compose).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from .._validation import check_statespace, is_discrete
from ..exceptions import ModelError
from ..lti._schur_lyap import LyapunovPair
from ._sof_shaping import pad_weight

__all__ = ["AUTO_NOISE_FRACTION", "NoisyPlant", "add_sensor_noise", "auto_sensor_noise",
           "check_sensor_noise", "resolve_sensor_noise"]

#: ``sensor_noise="auto"``: this fraction of each sensor's open-loop RMS under ``X0``
AUTO_NOISE_FRACTION = 1e-3


def _number(x: object) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)


def check_sensor_noise(sensor_noise: object, p: int, noise_band_hz: object,
                       discrete: bool) -> tuple[np.ndarray, float | None]:
    """Validate ``(sensor_noise, noise_band_hz)``; return ``(sigma (p,), band or None)``.

    Raises
    ------
    ModelError
        ``sensor_noise`` not one number or one per sensor, negative, non-finite or all
        zero; ``noise_band_hz`` not a positive finite number; a continuous plant without
        ``noise_band_hz``.
    """
    if noise_band_hz is not None and not (_number(noise_band_hz) and np.isfinite(noise_band_hz)
                                          and noise_band_hz > 0):
        raise ModelError(f"noise_band_hz must be a positive number of Hz, got {noise_band_hz!r}")
    if sensor_noise is None:
        if noise_band_hz is not None:
            raise ModelError("noise_band_hz needs sensor_noise (the RMS of the sensor noise)")
        raise ModelError("sensor_noise is None: nothing to add")
    try:
        sig = np.asarray(sensor_noise)
    except (TypeError, ValueError) as exc:  # pragma: no cover - ragged input
        raise ModelError(f"sensor_noise must be numbers, got {sensor_noise!r}") from exc
    if sig.dtype == bool or not np.issubdtype(sig.dtype, np.number) or np.iscomplexobj(sig):
        raise ModelError(f"sensor_noise must be real numbers (RMS per sensor), got "
                         f"{sensor_noise!r}")
    sig = sig.astype(float)
    if sig.ndim == 0:
        sig = np.full(p, float(sig))
    elif sig.shape != (p,):
        raise ModelError(f"sensor_noise must be one RMS or one per sensor ({p}), got shape "
                         f"{sig.shape}")
    if not np.all(np.isfinite(sig)) or np.any(sig < 0):
        raise ModelError(f"sensor_noise must be finite and >= 0, got {sig.tolist()}")
    if not np.any(sig > 0):
        raise ModelError("sensor_noise is zero on every sensor: leave it None for the "
                         "noise-free criterion")
    if not discrete and noise_band_hz is None:
        raise ModelError(
            "a continuous plant needs noise_band_hz with sensor_noise: white noise through "
            "the static gain K has infinite power E[u^T R u]; give the sensor noise's "
            "bandwidth (first-order low-pass, Hz)")
    return sig, None if noise_band_hz is None else float(noise_band_hz)


def auto_sensor_noise(plant: control.StateSpace, X0: np.ndarray | None,
                      noise_band_hz: float | None = None) -> np.ndarray | None:
    """``sensor_noise="auto"``: ``AUTO_NOISE_FRACTION`` of each sensor's open-loop RMS.

    The RMS is ``sqrt(diag(C W C^T))`` with ``W`` the open-loop Gramian of the design's
    ``X0`` (``A W A^T - W + X0 = 0``: the per-sample sensor RMS for white disturbance of
    covariance ``X0``; continuous ``A W + W A^T + X0 = 0``); an open loop that is not
    stable uses ``W = X0``. A sensor with zero RMS gets the largest one's. Returns
    ``None`` (noise-free) for a continuous plant without ``noise_band_hz`` (white noise
    through a static gain has infinite power) or when no sensor sees ``X0``.

    Why a default (measured, docs/controllers.md): without noise the discrete
    criterion's optimum on collocated strain-rate structures puts a pole within
    1e-7 .. 1e-15 of ``z = -1`` (a Nyquist oscillation ``X0`` never excites), and the
    search ends wherever rounding sends it (the m2 deployment's u1+u2+u3 design: a pole
    at ``1 - |z|`` = 4e-15 on one solver, 4e-7 on another). At 1e-3 of the sensor RMS
    every such design converges with the plant's own margin, and costs of designs that
    were interior change by ~1e-6.
    """
    discrete = is_discrete(plant)
    if not discrete and noise_band_hz is None:
        return None
    A, C = np.asarray(plant.A, float), np.asarray(plant.C, float)
    n = A.shape[0]
    X = np.eye(n) if X0 is None else np.asarray(X0, float)
    pair = LyapunovPair(A, discrete) if n else None
    W = X
    if pair is not None and pair.stable():
        try:
            W = pair.covariance(X)
        except np.linalg.LinAlgError:  # pragma: no cover - stable: nonsingular
            W = X
    rms = np.sqrt(np.maximum(np.diag(C @ W @ C.T), 0.0))
    if not np.all(np.isfinite(rms)) or not np.any(rms > 0):
        return None
    rms = np.where(rms > 0, rms, rms.max())
    return AUTO_NOISE_FRACTION * rms


def resolve_sensor_noise(sensor_noise: object, plant: control.StateSpace,
                         X0: np.ndarray | None,
                         noise_band_hz: float | None) -> tuple[object, bool]:
    """``(sensor_noise, auto)`` with ``"auto"`` replaced by :func:`auto_sensor_noise`
    (``None``: noise-free) and ``"none"`` / ``0`` by ``None``."""
    if isinstance(sensor_noise, str):
        if sensor_noise == "auto":
            return auto_sensor_noise(plant, X0, noise_band_hz), True
        if sensor_noise == "none":
            return None, False
        raise ModelError(f"sensor_noise must be 'auto', 'none', None or real numbers (RMS "
                         f"per sensor), got {sensor_noise!r}")
    if _number(sensor_noise) and sensor_noise == 0:
        return None, False
    return sensor_noise, False


@dataclass
class NoisyPlant:
    """The design model of :func:`add_sensor_noise`.

    Attributes
    ----------
    sys : StateSpace
        Inputs and outputs as the plant's, states ``[x; x_v]`` (noise states
        ``v_<sensor>``), ``C_aug = [C, I]``.
    n_plant, n_noise : int
        States of the model that was augmented (plant, or plant + disturbance filter)
        and noise states (``p``).
    noise_cov : ndarray
        ``X0_v`` (``p x p``, diagonal): the noise block of the augmented ``X0``.
    info : dict
        ``{"rms", "variance", "band_hz", "model", "n_noise_states"}`` (JSON-able).
    """

    sys: control.StateSpace
    n_plant: int
    n_noise: int
    noise_cov: np.ndarray
    info: dict

    def weight(self, Q: np.ndarray) -> np.ndarray:
        """``blkdiag(Q, 0)``: no weight on the noise states."""
        return pad_weight(Q, self.n_plant + self.n_noise)

    def covariance(self, X0: np.ndarray | None) -> np.ndarray:
        """``blkdiag(X0, X0_v)`` (``X0 = None``: identity on the augmented model's states)."""
        n = self.n_plant + self.n_noise
        Xa = np.zeros((n, n))
        Xa[: self.n_plant, : self.n_plant] = np.eye(self.n_plant) if X0 is None else X0
        Xa[self.n_plant:, self.n_plant:] = self.noise_cov
        return Xa


def add_sensor_noise(plant: control.StateSpace, sensor_noise: object,
                     noise_band_hz: float | None = None) -> NoisyPlant:
    """Augment ``plant`` with sensor-noise states ``y = C x + x_v`` (module docstring).

    Parameters
    ----------
    plant : StateSpace
        Continuous or discrete (numeric ``dt``) design model.
    sensor_noise : float or array_like (p,)
        RMS of the noise on each sensor (one value: every sensor), finite, >= 0, not
        all zero; in the sensor's units.
    noise_band_hz : float, optional
        First-order bandwidth of the noise (required for a continuous plant; a
        discrete plant without it has white noise at the sample rate).

    Returns
    -------
    NoisyPlant

    Raises
    ------
    ModelError
        See :func:`check_sensor_noise`; a discrete plant without a numeric ``dt``.
    """
    plant = check_statespace(plant, "plant")
    discrete = is_discrete(plant)
    p = plant.noutputs
    sig, band = check_sensor_noise(sensor_noise, p, noise_band_hz, discrete)
    if discrete and plant.dt is True:  # pragma: no cover - is_discrete refuses dt=True
        raise ModelError("a discrete plant needs a numeric dt for the sensor-noise model")
    A, B, C, D = (np.asarray(x, float) for x in (plant.A, plant.B, plant.C, plant.D))
    n = A.shape[0]
    var = sig**2
    if band is None:
        av, cov, model = 0.0, var, "white at the sample rate"
    else:
        a = 2.0 * np.pi * band
        if discrete:
            phi = float(np.exp(-a * float(plant.dt)))
            av, cov = phi, (1.0 - phi * phi) * var
            model = "first-order low-pass, exactly sampled"
        else:
            av, cov, model = -a, 2.0 * a * var, "first-order low-pass"
    A2 = np.zeros((n + p, n + p))
    A2[:n, :n] = A
    A2[n:, n:] = av * np.eye(p)
    B2 = np.vstack([B, np.zeros((p, B.shape[1]))])
    C2 = np.hstack([C, np.eye(p)])
    states = list(plant.state_labels) + [f"v_{lab}" for lab in plant.output_labels]
    kw = {"inputs": list(plant.input_labels), "outputs": list(plant.output_labels),
          "states": states, "name": f"{plant.name}_noisy"}
    args = (A2, B2, C2, D)
    sys = control.ss(*args, float(plant.dt), **kw) if discrete else control.ss(*args, **kw)
    info = {"rms": sig.tolist(), "variance": var.tolist(), "band_hz": band, "model": model,
            "n_noise_states": int(p)}
    return NoisyPlant(sys=sys, n_plant=n, n_noise=p, noise_cov=np.diag(cov), info=info)
