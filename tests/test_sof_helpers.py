"""Shared helpers of the SOF tests (no tests here): finite-difference Hessian of the
Levine-Athans cost and the gain-by-gain comparison of two controller libraries."""

from __future__ import annotations

import numpy as np


def fd_hessian(prob, K: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central differences of ``prob``'s analytic gradient at ``K`` (free entries only),
    symmetrised."""
    idx = np.arange(K.size) if prob.idx is None else prob.idx
    cols = []
    for k in idx:
        E = np.zeros(K.size)
        E[k] = h
        E = E.reshape(K.shape)
        gp, gm = prob.evaluate(K + E).G.ravel(), prob.evaluate(K - E).G.ravel()
        cols.append((gp - gm)[idx] / (2 * h))
    H = np.column_stack(cols)
    return (H + H.T) / 2


def assert_same_gains(lib, ref, rtol: float = 1e-9, atol: float = 1e-12) -> None:
    """Every mode of ``ref`` has the same static gain in ``lib`` (a mapping
    mode -> controller), to ``rtol`` / ``atol``."""
    for m in ref.modes:
        assert np.allclose(np.asarray(lib[m].D), np.asarray(ref[m].D), rtol=rtol, atol=atol), m
