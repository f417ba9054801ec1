"""Output-error refinement of the low-band poles (``ftavc.sysid.oe``, issue 19 item 3).

References are independent of the code under test: a plant with known poles built here
(the refined pole is compared with the true one), central finite differences of the
criterion (for the analytic Jacobian), and the virtual laboratory's true resonances.
"""

from __future__ import annotations

import control
import numpy as np
import pytest
from scipy.linalg import block_diag

from ftavc.exceptions import ModelError
from ftavc.sysid import (
    Dataset,
    Experiment,
    LabSetup,
    compare_resonances,
    identify,
    oe,
    resonances,
    run_experiment,
    true_plant,
)

FS = 1000.0
TRUE = ((5.0, 0.03), (20.0, 0.02), (150.0, 0.02))  # (Hz, zeta): two weak low, one strong


def _mode(f, zeta, dt):
    w = 2 * np.pi * f
    s = -zeta * w + 1j * w * np.sqrt(1 - zeta ** 2)
    z = np.exp(s * dt)
    return np.array([[z.real, -z.imag], [z.imag, z.real]])


def _plant(modes, dt=1 / FS, seed=3, nu=2, ny=2):
    rng = np.random.default_rng(seed)
    A = block_diag(*[_mode(f, z, dt) for f, z in modes])
    n = A.shape[0]
    B = rng.standard_normal((n, nu))
    C = rng.standard_normal((ny, n))
    C[:, -2:] *= 30.0  # the strong mode dominates the output (as on the beam)
    return control.ss(A, B, C, np.zeros((ny, nu)), dt)


def _data(sys, seconds=60.0, noise=0.01, seed=0, simultaneous=True) -> Dataset:
    rng = np.random.default_rng(seed)
    from ftavc.sysid import simulate

    N = int(seconds * FS)
    exps = []
    cases = [None] if simultaneous else list(range(sys.ninputs))
    for j in cases:
        u = rng.standard_normal((N, sys.ninputs))
        if j is not None:
            u[:, np.arange(sys.ninputs) != j] = 0.0
        y = simulate(sys, u)
        y = y + noise * y.std(axis=0) * rng.standard_normal(y.shape)
        exps.append(Experiment(u, y, "all" if j is None else f"u{j + 1}"))
    return Dataset(tuple(exps), FS, tuple(f"u{i + 1}" for i in range(sys.ninputs)),
                   tuple(f"y{i + 1}" for i in range(sys.noutputs)))


def _starts(ds, frac=0.7):
    return [int(frac * e.n_samples) for e in ds.experiments]


def _freq_errors(model, true_hz):
    f, _ = resonances(model, zeta_max=0.3)
    return [100 * (f[np.argmin(abs(f - t))] / t - 1) for t in true_hz]


@pytest.mark.parametrize("simultaneous", [True, False])
def test_displaced_low_poles_return_to_the_true_ones(simultaneous):
    true = _plant(TRUE)
    ds = _data(true, simultaneous=simultaneous)
    start = _plant(((5.0 * 0.97, 0.045), (20.0 * 1.025, 0.03), TRUE[2]))  # 3 % / 2.5 % off
    start = control.ss(start.A, true.B, true.C, true.D, true.dt)
    out, info = oe.refine_low_poles(start, ds, _starts(ds), band=(3.0, 40.0))
    err = _freq_errors(out, [5.0, 20.0, 150.0])
    assert abs(err[0]) < 0.3 and abs(err[1]) < 0.3, (err, info)
    assert abs(err[2]) < 1e-9  # outside the band: untouched
    assert not info["spurious_hz"]
    # sabotage: the starting model is off by more than the tolerance used above
    err0 = _freq_errors(start, [5.0, 20.0])
    assert abs(err0[0]) > 2.5 and abs(err0[1]) > 2.0


def test_a_mode_the_data_do_not_hold_is_reported_spurious():
    true = _plant(TRUE)
    ds = _data(true)
    fake = _plant((TRUE[0], (9.0, 0.01), TRUE[1], TRUE[2]))  # an extra 9 Hz mode
    C = np.hstack([true.C[:, :2], 1e-3 * np.ones((2, 2)), true.C[:, 2:]])
    B = np.vstack([true.B[:2], np.ones((2, 2)), true.B[2:]])
    model = control.ss(fake.A, B, C, true.D, true.dt)
    _, info = oe.refine_low_poles(model, ds, _starts(ds), band=(3.0, 40.0))
    gains = {round(m["f0_hz"]): m["held_out_gain"] for m in info["modes"]}
    assert info["spurious_hz"] and abs(info["spurious_hz"][0] - 9.0) < 0.5, info
    assert gains[5] > 0.05 and gains[20] > 0.05, gains  # the true modes are kept


def test_jacobian_against_central_differences():
    true = _plant(TRUE)
    ds = _data(true, seconds=20.0)
    start = _plant(((4.9, 0.04), (20.3, 0.03), TRUE[2]))
    start = control.ss(start.A, true.B, true.C, true.D, true.dt)
    form = oe.real_modal_form(np.asarray(start.A))
    low = oe._low_blocks(form, 1 / FS, (3.0, 40.0))
    rest, *_ = oe._split(start, form, low)
    recs = oe._records(start, rest, ds, _starts(ds))
    s0 = np.log(form.lam[low]) * FS
    w0 = np.abs(s0)
    x = np.column_stack([s0.real / w0, s0.imag / w0]).ravel()
    for m in range(len(low)):
        vp = oe._VarPro(oe._lowpassed(recs, FS, 30.0, 4), 2, 2, x, m, 4 / FS, w0)
        xm = x[2 * m:2 * m + 2]
        J = vp.jac(xm)
        for q in range(2):
            h = np.zeros(2)
            h[q] = 1e-6
            fd = (vp.fun(xm + h) - vp.fun(xm - h)) / 2e-6
            assert np.linalg.norm(J[:, q] - fd) <= 1e-5 * np.linalg.norm(fd)


def test_bad_lowpass_is_a_named_error():
    true = _plant(TRUE)
    ds = _data(true, seconds=5.0)
    with pytest.raises(ModelError, match="lowpass_hz"):
        oe.refine_low_poles(true, ds, _starts(ds), lowpass_hz=-1.0)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_5khz_simultaneous_first_mode_within_2_percent_on_the_seeds_that_missed(seed):
    """Seeds 1 and 2 placed the 6.5 Hz mode -2.5 % / -1.7 % off with fixed poles."""
    setup = LabSetup(rate_hz=5000.0)
    ds = run_experiment(seed=seed, duration=60.0, setup=setup, simultaneous=True)
    res = identify(ds, order=36)
    f_true, _ = resonances(true_plant(setup), fmax=600.0)
    err = np.array([r["error_pct"] for r in compare_resonances(res.model, f_true, fmax=600.0)])
    assert np.all(np.abs(err) < 1.0), err
    assert res.info["oe"]["modes"], res.info["oe"]


@pytest.mark.slow
def test_fixed_poles_miss_the_first_mode_sabotage():
    """Sabotage of the test above: with ``oe=False`` seed 1 misses the 2 % bound."""
    setup = LabSetup(rate_hz=5000.0)
    ds = run_experiment(seed=1, duration=60.0, setup=setup, simultaneous=True)
    res = identify(ds, order=36, oe=False)
    f_true, _ = resonances(true_plant(setup), fmax=600.0)
    err = compare_resonances(res.model, f_true, fmax=600.0)[0]["error_pct"]
    assert abs(err) > 2.0, err


@pytest.mark.slow
def test_spurious_low_mode_is_dropped_by_held_out_fit():
    """The study's derived seed at 2.5 kHz (one input at a time): the H1 search finds a
    spurious 8.3 Hz mode, the held-out low band drops it, all nine peaks within 1 %."""
    setup = LabSetup(rate_hz=2500.0)
    ds = run_experiment(seed=86795627, duration=60.0, setup=setup)
    res = identify(ds, order=36, feedthrough="free")
    assert any(abs(f - 8.3) < 0.3 for f in res.info["oe"].get("dropped_hz", [])), res.info["oe"]
    f_true, _ = resonances(true_plant(setup), fmax=600.0)
    err = np.array([r["error_pct"] for r in compare_resonances(res.model, f_true, fmax=600.0)])
    assert np.all(np.abs(err) < 1.0), err
    f_id, _ = resonances(res.model, fmax=600.0)
    assert not np.any(np.abs(f_id - 8.3) < 0.3)  # the spurious mode is not in the model


def test_low_modes_taking_every_state_leave_a_feedthrough_rest():
    """A one-mode model whose only mode is in the low band: the rest has 0 states (D only).

    Reference: the true 8 Hz pole of the plant built here (the refinement from a 3 % off
    start must move to it); before the fix this raised ``sys has no states``.
    """
    fs = 100.0
    true = _plant(((8.0, 0.03),), dt=1 / fs, nu=1, ny=1)
    rng = np.random.default_rng(0)
    from ftavc.sysid import simulate

    u = rng.standard_normal((6000, 1))
    y = simulate(true, u)
    y = y + 0.01 * y.std() * rng.standard_normal(y.shape)
    ds = Dataset((Experiment(u, y, "all"),), fs, ("u1",), ("y1",))
    start = _plant(((8.0 * 0.97, 0.045),), dt=1 / fs, nu=1, ny=1)
    out, info = oe.refine_low_poles(start, ds, _starts(ds), band=(3.0, 40.0))
    assert out.nstates == 2
    f, _ = resonances(out, zeta_max=0.3)
    assert abs(f[0] / 8.0 - 1) < 0.005, info
