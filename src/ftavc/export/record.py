"""Input records for the exported loop: a closed-loop run of the Python runtime.

:func:`closed_loop_record` runs :class:`ftavc.runtime.FaultTolerantRuntime` against the
true plant (discrete, exact ZOH at the control rate) with band-limited disturbance,
sensor noise, the given actuator faults and, optionally, guard events written into the
delivered sensor stream (NaN, +-inf, out-of-range samples, a dropout burst that latches
a sensor-fault flag). :func:`replay` feeds a recorded stream to any runtime with the
same ``step`` API (Python or :class:`ftavc.export.CRuntime`) and records its outputs:
the two are then compared on the same input record.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["closed_loop_record", "glitch", "replay"]


def _band_noise(n: int, dt: float, rms: float, band: Sequence[float], rng) -> np.ndarray:
    from scipy import signal

    w = rng.standard_normal(n)
    lo, hi = float(band[0]), float(band[1])
    nyq = 0.5 / dt
    hi = min(hi, 0.95 * nyq)
    if lo > 0:
        sos = signal.butter(4, [lo / nyq, hi / nyq], btype="band", output="sos")
    else:
        sos = signal.butter(4, hi / nyq, output="sos")
    x = signal.sosfilt(sos, w)
    s = float(np.std(x))
    return x * (rms / s) if s > 0 else x


def glitch(y: np.ndarray, full_scale: float, seed: int, per_10k: int = 10) -> np.ndarray:
    """A copy of ``y`` with guard events: ``per_10k`` NaN, inf and out-of-range
    (``3 full_scale``) samples per 10^4 samples on random sensors, and a 40-sample NaN
    dropout of the last sensor in the middle (latches its sensor-fault flag)."""
    rng = np.random.default_rng(seed)
    y = np.array(y, float)
    n, my = y.shape
    m = max(1, per_10k * n // 10_000)
    for value in (np.nan, np.inf, -np.inf, 3.0 * full_scale, -3.0 * full_scale):
        y[rng.integers(0, n, m), rng.integers(0, my, m)] = value
    k0 = n // 2
    y[k0:k0 + 40, my - 1] = np.nan
    return y


def replay(rt, y: np.ndarray, d: np.ndarray | None = None) -> dict:
    """Reset ``rt`` and step it through ``y`` (and ``d``); returns ``u``, ``mode`` (code
    in force after each step), ``residual``, ``residual_raw``, ``switched``."""
    n = y.shape[0]
    rt.reset()
    u = np.empty((n, rt.mu))
    mode = np.empty(n, np.int64)
    c = np.empty((n, rt.kz))
    r = np.empty((n, rt.kz))
    sw = np.zeros(n, bool)
    rows = [np.ascontiguousarray(a, dtype=float) for a in y]
    drows = None if d is None or rt.nd == 0 else [np.ascontiguousarray(a, dtype=float)
                                                  for a in d]
    for k in range(n):
        before = rt.n_switches
        u[k] = rt.step(rows[k], None if drows is None else drows[k])
        mode[k] = rt.mode.code
        c[k] = rt.residual
        r[k] = rt.residual_raw
        sw[k] = rt.n_switches != before
    return {"y": y, "d": np.zeros((n, rt.nd)) if d is None else d, "u": u, "mode": mode,
            "residual": c, "residual_raw": r, "switched": sw}


def closed_loop_record(rt, plant, n: int, *, faults: Sequence = (), seed: int = 0,
                       disturbance_rms: float = 1.0, band_hz: Sequence[float] = (0.0, 600.0),
                       noise_rms: float | Sequence[float] | None = 0.0,
                       glitches: bool = True) -> dict:
    """Closed loop of ``rt`` and ``plant`` for ``n`` samples; returns the delivered sensor
    stream ``y`` (with guard events), the known disturbance ``d`` (the runtime's
    disturbance inputs) and the runtime's outputs (:func:`replay` of that stream).

    The plant is stepped as a sampled-data plant: ``y_k = C x_k + D_d d_k + D_u
    u_{k-1}`` (the command held since the last sample), ``x_{k+1} = A x_k + B_d d_k +
    B_u (g_k u_k + p_k)`` with the faults' effectiveness ``g`` and additive input ``p``
    (:class:`ftavc.simulation.timeline.FaultTimeline`).
    """
    from ..models import input_indices, output_indices
    from ..simulation.timeline import FaultTimeline

    dt = float(rt.dt)
    rng = np.random.default_rng(seed)
    A, B, C, D = (np.asarray(m, float) for m in (plant.A, plant.B, plant.C, plant.D))
    iu, idd, iy = input_indices(plant, "u"), input_indices(plant, "d"), output_indices(plant)
    labels = list(plant.input_labels)
    t = np.arange(n) * dt
    tl = FaultTimeline.build(list(faults), t, dt, len(iu), len(iy), lambda p: 0)
    dist = np.column_stack([_band_noise(n, dt, disturbance_rms, band_hz, rng)
                            for _ in idd]) if idd else np.zeros((n, 0))
    noise = np.zeros((n, len(iy)))
    if noise_rms is not None and np.any(np.asarray(noise_rms) > 0):
        noise = rng.standard_normal((n, len(iy))) * np.asarray(noise_rms, float)
    jd = [labels.index(lab) for lab in rt.d_labels if lab in labels]
    Bu, Bd, Du, Dd = B[:, iu], B[:, idd], D[iy][:, iu], D[iy][:, idd]
    Cy = C[iy]
    x = np.zeros(A.shape[0])
    u_prev = np.zeros(len(iu))
    y = np.empty((n, len(iy)))
    rt.reset()
    dk_rt = np.zeros(rt.nd)
    gl = glitch(np.zeros((n, len(iy))), float(np.min(rt.guard.sensor_limits(rt.my))),
                seed + 1) if glitches else None
    for k in range(n):
        yk = Cy @ x + Dd @ dist[k] + Du @ u_prev + noise[k]
        if gl is not None:
            bad = ~np.isfinite(gl[k]) | (gl[k] != 0)
            yk = np.where(bad, gl[k], yk)
        y[k] = yk
        for c, j in enumerate(jd):
            dk_rt[c] = dist[k, idd.index(j)]
        u = rt.step(yk, dk_rt if rt.nd else None)
        ua = tl.gains[k] * u + tl.p[k]
        x = A @ x + Bd @ dist[k] + Bu @ ua
        u_prev = ua
    d_rt = np.column_stack([dist[:, idd.index(j)] for j in jd]) if jd else np.zeros((n, 0))
    rec = replay(rt, y, d_rt)
    rec["t"] = t
    return rec
