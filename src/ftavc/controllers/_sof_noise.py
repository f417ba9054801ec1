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

__all__ = ["NoisyPlant", "add_sensor_noise", "check_sensor_noise"]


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
        n = self.n_plant + self.n_noise
        Qa = np.zeros((n, n))
        Qa[: self.n_plant, : self.n_plant] = Q
        return Qa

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
