"""Shared builders for the RLS / parametric tests (no tests here).

``closed_loop_record`` is an independent exact simulation of the continuous loop
``u = -k y`` (collocated velocity feedback) around the beam, discretised exactly (ZOH
on the disturbance drive and the sensor noise), with the plant switched at
``switch_time`` (state carried over, same Ritz coordinates). It does not use
``ftavc.simulation``.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import scipy.linalg as sla

from ftavc.models import preset


def _zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = sla.expm(M * h)
    return E[:n, :n], E[:n, n:]


@cache
def beams() -> tuple:
    b = preset("m1", n_modes=3)
    bm = b.with_point_mass(0.1 * b.beam.mass, b.beam.length / 2)
    return b, bm


def closed_loop_record(
    before, after=None, *, duration: float = 4.0, switch_time: float = 2.0, dt: float = 5e-4,
    gain: float = 0.5, noise: float = 0.01, d_rms: float = 10.0, seed: int = 0,
) -> dict:
    """White piecewise-constant disturbance drive ``d`` (RMS ``d_rms`` V at 1/dt) and white
    sensor noise of ``noise`` x the noise-free sensor RMS, inside the loop."""
    after = before if after is None else after
    N = int(round(duration / dt))
    t = np.arange(N) * dt
    rng = np.random.default_rng(seed)
    d = rng.standard_normal(N) * d_rms
    nn = rng.standard_normal((N, 3))
    mats = []
    for b in (before, after):
        A, B, C, _ = b.matrices()
        Bd, Bu = B[:, :1], B[:, 1:]
        K = gain * np.eye(3)
        Phi, Gam = _zoh(A - Bu @ K @ C, np.hstack([Bd, -Bu @ K]), dt)
        mats.append((Phi, Gam, K, C))

    def run(level: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.zeros(2 * before.n_modes)
        Y = np.zeros((N, 3))
        U = np.zeros((N, 3))
        for k in range(N):
            Phi, Gam, K, C = mats[0 if t[k] < switch_time else 1]
            nk = level * nn[k]
            y = C @ x + nk
            Y[k] = y
            U[k] = -K @ y
            x = Phi @ x + Gam @ np.concatenate([[d[k]], nk])
        return Y, U

    Y0, _ = run(np.zeros(3))
    level = noise * np.sqrt(np.mean(Y0**2, axis=0))
    Y, U = run(level)
    return {"t": t, "dt": dt, "y": Y, "inputs": np.column_stack([d, U]), "noise_rms": level}


@cache
def cached_record(kind: str, duration: float = 4.0, seed: int = 0) -> dict:
    b, bm = beams()
    if kind == "nominal":
        return closed_loop_record(b, duration=duration, seed=seed)
    if kind == "mass":
        return closed_loop_record(bm, duration=duration, seed=seed)
    if kind == "step":
        return closed_loop_record(b, bm, duration=duration, switch_time=2.0, seed=seed)
    raise ValueError(kind)
