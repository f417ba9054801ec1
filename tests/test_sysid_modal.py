"""Fast fixed-pole refits and modal simulation (the weak-mode step's speed path)."""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.signal as sig

from ftavc.exceptions import ModelError
from ftavc.sysid import Dataset, Experiment, h1_estimate, refine_io, run_experiment, simulate
from ftavc.sysid.modal import _tsqr_lstsq
from ftavc.sysid.simulate import real_modal_form


def _random_discrete(seed=0, n_pairs=4, n_real=2, nu=3, ny=2, dt=1e-3):
    rng = np.random.default_rng(seed)
    blocks = []
    for _ in range(n_pairs):
        r, th = rng.uniform(0.8, 0.995), rng.uniform(0.05, 2.5)
        blocks.append(r * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]))
    blocks += [np.array([[rng.uniform(-0.9, 0.95)]]) for _ in range(n_real)]
    Am = np.zeros((2 * n_pairs + n_real,) * 2)
    i = 0
    for b in blocks:
        k = b.shape[0]
        Am[i:i + k, i:i + k] = b
        i += k
    n = Am.shape[0]
    S = rng.standard_normal((n, n)) + 3 * np.eye(n)  # non-orthogonal basis change
    A = S @ Am @ np.linalg.inv(S)
    return control.ss(A, rng.standard_normal((n, nu)), rng.standard_normal((ny, n)),
                      rng.standard_normal((ny, nu)), dt, inputs=["u1", "u2", "u3"],
                      outputs=["y1", "y2"])


def test_modal_simulation_equals_loop_and_lifted():
    sys = _random_discrete()
    u = np.random.default_rng(1).standard_normal((3000, 3))
    ref = simulate(sys, u, method="loop")
    for meth in ("lifted", "modal"):
        y = simulate(sys, u, method=meth)
        np.testing.assert_allclose(y, ref, rtol=0, atol=1e-10 * np.abs(ref).max())
    form = real_modal_form(np.asarray(sys.A))
    assert form is not None and form.pair.sum() == 4 and (~form.pair).sum() == 2
    # A T = T A_r with the documented block layout
    Ar = form.Tinv @ np.asarray(sys.A) @ form.T
    c = form.cols[form.pair][0]
    lam = form.lam[form.pair][0]
    np.testing.assert_allclose(Ar[c:c + 2, c:c + 2], [[lam.real, -lam.imag],
                                                       [lam.imag, lam.real]], atol=1e-12)


def test_defective_a_has_no_modal_form_and_simulation_falls_back():
    A = np.array([[0.9, 1.0], [0.0, 0.9]])  # Jordan block
    assert real_modal_form(A) is None
    sys = control.ss(A, [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]], 1.0)
    u = np.random.default_rng(2).standard_normal((500, 1))
    np.testing.assert_allclose(simulate(sys, u, method="modal"),
                               simulate(sys, u, method="loop"), atol=1e-12)


def _dataset(sys, seed=3, N=4000, noise=0.05):
    rng = np.random.default_rng(seed)
    exps = []
    for exc, cols in (("u1", [0]), ("u2", [1]), ("u3", [2, 0])):  # last: two inputs
        u = np.zeros((N, 3))
        u[:, cols] = rng.standard_normal((N, len(cols)))
        y = simulate(sys, u)
        exps.append(Experiment(u, y + noise * y.std(axis=0) * rng.standard_normal(y.shape),
                               exc))
    return Dataset(exps, 1 / float(sys.dt), ["u1", "u2", "u3"], ["y1", "y2"])


def _sse(sys, ds):
    return sum(float(np.sum((e.y - simulate(sys, e.u)) ** 2)) for e in ds.experiments)


def test_refine_io_modal_equals_per_direction_simulation_and_reduces_error():
    true = _random_discrete(seed=4)
    ds = _dataset(true)
    rng = np.random.default_rng(5)
    A = np.asarray(true.A)
    start = control.ss(A, np.asarray(true.B) * (1 + 0.3 * rng.standard_normal(true.B.shape)),
                       np.asarray(true.C) + 0.2 * rng.standard_normal(true.C.shape),
                       0.5 * np.asarray(true.D), true.dt, inputs=list(true.input_labels),
                       outputs=list(true.output_labels))
    fast, info = refine_io(start, ds, method="modal")
    ref, info_ref = refine_io(start, ds, method="simulate")
    assert info["bd_path"] == ["modal"] * 3 and info_ref["bd_path"] == ["simulate"] * 3
    for M in ("B", "C", "D"):
        a, b = np.asarray(getattr(fast, M)), np.asarray(getattr(ref, M))
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9 * np.abs(b).max())
    np.testing.assert_array_equal(np.asarray(fast.A), A)  # poles fixed
    # each step is a least-squares solve of the simulation error: it drops from ~130x
    # the noise energy to near it (two alternating steps, not the joint optimum)
    e0, e1 = _sse(start, ds), _sse(fast, ds)
    noise = sum(float(np.sum((e.y - simulate(true, e.u)) ** 2)) for e in ds.experiments)
    assert e0 > 50 * noise and e1 < 1.2 * noise
    with pytest.raises(ModelError, match="method"):
        refine_io(start, ds, method="fast")


def test_column_block_least_squares_matches_dense_lstsq():
    rng = np.random.default_rng(6)
    p = 7
    blocks, dense_R, dense_Y = [], [], []
    for cols in ([0, 1, 2, 5], [3, 4, 5], [0, 6]):
        R = rng.standard_normal((300, len(cols)))
        Y = rng.standard_normal((300, 2))
        blocks.append((R, Y, np.array(cols)))
        Rf = np.zeros((300, p))
        Rf[:, cols] = R
        dense_R.append(Rf)
        dense_Y.append(Y)
    ref = np.linalg.lstsq(np.vstack(dense_R), np.vstack(dense_Y), rcond=None)[0]
    np.testing.assert_allclose(_tsqr_lstsq(blocks, p=p), ref, atol=1e-12)
    # ill-conditioned (cond ~ 1e9): the QR fallback still solves it
    R = rng.standard_normal((400, 3))
    R[:, 2] = R[:, 0] + 1e-9 * R[:, 2]
    Y = R @ np.array([1.0, 2.0, 3.0]) + 1e-3 * rng.standard_normal(400)
    ref = np.linalg.lstsq(R, Y, rcond=None)[0]
    got = _tsqr_lstsq([(R[:200], Y[:200]), (R[200:], Y[200:])])[:, 0]
    np.testing.assert_allclose(R @ got, R @ ref, atol=1e-9)


def test_h1_estimate_equals_scipy_welch_and_csd():
    ds = run_experiment(seed=2, duration=3.0, inputs=["u2"])
    e = ds.experiments[0]
    j = list(ds.input_labels).index("u2")
    f, H, coh = h1_estimate(e, j, ds.rate_hz, nperseg=1024)
    u = e.u[:, j]
    f2, Suu = sig.welch(u, fs=ds.rate_hz, nperseg=1024)
    _, Syy = sig.welch(e.y, fs=ds.rate_hz, nperseg=1024, axis=0)
    _, Suy = sig.csd(u[:, None], e.y, fs=ds.rate_hz, nperseg=1024, axis=0)
    np.testing.assert_array_equal(f, f2)
    band = (f > 0) & (f < 600)  # outside, S_uu is the excitation filter's stop band
    np.testing.assert_allclose(H[band], (Suy / Suu[:, None])[band], rtol=1e-10)
    np.testing.assert_allclose(coh[band], (np.abs(Suy) ** 2 / (Suu[:, None] * Syy))[band],
                               rtol=1e-9, atol=1e-12)
