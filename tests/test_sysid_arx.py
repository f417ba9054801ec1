"""MIMO ARX: exact recovery, solver agreement, order selection, persistence-of-excitation errors."""

from __future__ import annotations

import numpy as np
import pytest

from ftavc.exceptions import ModelError
from ftavc.sysid import ArxModel, arx_regressor, fit_arx, order_table, simulate


def _known_arx(seed=3, ny=2, nu=3, n=3):
    rng = np.random.default_rng(seed)
    # stable A(q): scale random coefficients until the realisation is stable
    A = rng.standard_normal((n, ny, ny)) * 0.5
    B = rng.standard_normal((n + 1, ny, nu))
    while True:
        m = ArxModel(A, B, 1e-3)
        if np.abs(np.linalg.eigvals(np.asarray(m.statespace().A))).max() < 0.9:
            return m
        A = A * np.array([0.8 ** (i + 1) for i in range(n)])[:, None, None]


def _loop_regressor(u, y, na, nb):
    """Reference: per-sample construction of phi(t) = [u(t); -y(t-1); u(t-1); ...]."""
    n = max(na, nb)
    rows = []
    for t in range(n, u.shape[0]):
        phi = [u[t]]
        for i in range(1, n + 1):
            if i <= na:
                phi.append(-y[t - i])
            if i <= nb:
                phi.append(u[t - i])
        rows.append(np.concatenate(phi))
    return np.array(rows)


def test_regressor_matches_per_sample_construction():
    rng = np.random.default_rng(0)
    u, y = rng.standard_normal((50, 3)), rng.standard_normal((50, 2))
    for na, nb in [(3, 3), (2, 4), (4, 1)]:
        np.testing.assert_array_equal(arx_regressor(u, y, na, nb), _loop_regressor(u, y, na, nb))


@pytest.mark.parametrize("solver", ["refined", "qr"])
def test_noise_free_known_arx_recovered_to_1e8(solver):
    m = _known_arx()
    ss = m.statespace()
    rng = np.random.default_rng(1)
    exps = []
    for _ in range(2):  # two experiments, stacked
        u = rng.standard_normal((1500, m.nu))
        exps.append((u, simulate(ss, u)))
    fit = fit_arx(exps, 3, solver=solver)
    assert fit.info["solver"] == solver
    assert np.abs(fit.model.A - m.A).max() < 1e-8
    assert np.abs(fit.model.B - m.B).max() < 1e-8
    assert np.abs(fit.model.B[0]).min() > 1e-3  # the direct term is estimated, not zero


def test_solvers_agree_with_lstsq_on_noisy_data():
    m = _known_arx(seed=5)
    rng = np.random.default_rng(2)
    exps = []
    for _ in range(3):
        u = rng.standard_normal((800, m.nu))
        y = simulate(m.statespace(), u) + 0.05 * rng.standard_normal((800, m.ny))
        exps.append((u, y))
    na = 4
    Phi = np.vstack([arx_regressor(u, y, na, na) for u, y in exps])
    Y = np.vstack([y[na:] for _, y in exps])
    ref = np.linalg.lstsq(Phi, Y, rcond=None)[0].T
    for solver in ("refined", "qr"):
        fit = fit_arx(exps, na, solver=solver)
        th = fit.model
        lag = np.hstack([th.B[0]] + [blk for i in range(1, na + 1)
                                     for blk in (th.A[i - 1], th.B[i])])
        np.testing.assert_allclose(lag, ref, rtol=0, atol=1e-10 * np.abs(ref).max())


def test_statespace_realisation_reproduces_arx_recursion():
    m = _known_arx(seed=7)
    rng = np.random.default_rng(4)
    u = rng.standard_normal((300, m.nu))
    y = simulate(m.statespace(), u)
    # the ARX equation holds sample by sample: y(t) = -sum A_i y(t-i) + sum B_i u(t-i)
    yp = m.predict(u, y)
    np.testing.assert_allclose(yp[3:], y[3:], atol=1e-10 * np.abs(y).max())
    ss = m.statespace()
    np.testing.assert_array_equal(np.asarray(ss.D), m.B[0])
    assert ss.nstates == m.ny * 3


def test_order_table_leading_blocks_equal_direct_fits():
    m = _known_arx(seed=11)
    rng = np.random.default_rng(6)
    u = rng.standard_normal((2000, m.nu))
    y = simulate(m.statespace(), u) + 0.02 * rng.standard_normal((2000, m.ny))
    nmax = 6
    tab = order_table(fit_arx([(u, y)], nmax), [2, 4, 6])
    for row in tab:
        n = row["order"]
        # same rows as the table (t >= nmax): drop the first nmax - n samples
        direct = fit_arx([(u[nmax - n:], y[nmax - n:])], n, solver="qr").model
        np.testing.assert_allclose(row["model"].theta, direct.theta, atol=1e-8)


def test_information_criteria_pick_true_order():
    m = _known_arx(seed=13, n=2)
    rng = np.random.default_rng(8)
    N = 6000
    u = rng.standard_normal((N, m.nu))
    # equation-error noise: the ARX model class is exact, so AIC/BIC must find n = 2
    e = 0.1 * rng.standard_normal((N, m.ny))
    # A(q) y = B(q) u + e: the ARX model with e as extra inputs (B_e0 = I)
    Be = np.zeros((3, m.ny, m.ny))
    Be[0] = np.eye(m.ny)
    full = ArxModel(m.A, np.concatenate([m.B, Be], axis=2), 1.0)
    yy = simulate(full.statespace(), np.hstack([u, e]))
    tab = order_table(fit_arx([(u, yy)], 5))
    assert min(tab, key=lambda r: r["bic"])["order"] == 2
    assert min(tab, key=lambda r: r["aic"])["order"] in (2, 3)
    assert min(tab, key=lambda r: r["fpe"])["order"] in (2, 3)


def test_errors_short_record_dead_channel_and_collinear_inputs():
    rng = np.random.default_rng(9)
    u = rng.standard_normal((30, 3))
    y = rng.standard_normal((30, 2))
    with pytest.raises(ModelError, match="too short"):
        fit_arx([(u, y)], 8)
    u = rng.standard_normal((2000, 3))
    y = rng.standard_normal((2000, 2))
    u0 = u.copy()
    u0[:, 1] = 0.0
    with pytest.raises(ModelError, match="never .*excited|not persistently"):
        fit_arx([(u0, y)], 2)
    uc = u.copy()
    uc[:, 2] = uc[:, 0]  # two inputs identical: regressor rank deficient
    for solver in ("refined", "qr"):
        with pytest.raises(ModelError, match="persistently exciting"):
            fit_arx([(uc, y)], 2, solver=solver)
    un = u.copy()
    un[5, 0] = np.nan
    with pytest.raises(ModelError, match="NaN"):
        fit_arx([(un, y)], 2)
