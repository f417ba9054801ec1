"""The numba debounce kernel of the residual-level evaluation against its pure references.

:func:`ftavc.evaluation._kernels.held_levels` (trailing running minimum of ``|r|``, the
debounce of the ROC sweep) must equal, bit for bit, the numpy/scipy reference
:func:`ftavc.evaluation.performance._held_reference` and give exactly the alarm states
and integer alarm onsets of the one definition (:func:`ftavc.simulation.detection.
held_alarm` / :func:`~ftavc.simulation.detection.onsets`) on many random runs; a
sabotaged kernel (one sample too short a hold) must be caught by the same comparisons.
The up-step kernel of the onset counts (:func:`~ftavc.evaluation._kernels.up_steps`) is
checked the same way against its numpy reference. The kernels are compiled with
``cache=True`` and once per process, not per run.
"""

from __future__ import annotations

import numpy as np
import pytest

from ftavc.evaluation import _kernels
from ftavc.evaluation import performance as perf
from ftavc.evaluation.runs import Run
from ftavc.simulation.detection import held_alarm, onsets


def _random_run(rng: np.random.Generator) -> tuple[np.ndarray, int]:
    """Residuals ``(N, k)`` with ties (quantised values), bursts and signed zeros."""
    n = int(rng.integers(2, 400))
    k = int(rng.integers(1, 4))
    r = rng.standard_normal((n, k))
    if rng.random() < 0.5:
        r = np.round(r * 2) / 2  # many exact ties and zeros (incl. -0.0)
    burst = rng.integers(0, n, size=3)
    r[burst] *= 5.0
    n_hold = int(rng.choice([1, 2, 3, 5, 25, n, n + 3]))
    return r, n_hold


def _onset_indices(alarm: np.ndarray) -> list[np.ndarray]:
    on = onsets(alarm)
    return [np.flatnonzero(on[:, j]) for j in range(on.shape[1])]


def _check_against_definition(held_fn, seeds: range) -> int:
    """Number of runs on which ``held_fn`` disagrees with the references."""
    bad = 0
    for seed in seeds:
        rng = np.random.default_rng(seed)
        r, n = _random_run(rng)
        h = held_fn(r, n)
        ref = perf._held_reference(r, n)
        same = h.shape == ref.shape and np.array_equal(h, ref)
        for c in rng.uniform(0.05, 3.0, size=(3, r.shape[1])):
            alarm = h.T > c[None, :]
            definition = held_alarm(r, c, n)
            same &= np.array_equal(alarm, definition)
            same &= all(np.array_equal(a, b) for a, b in
                        zip(_onset_indices(alarm), _onset_indices(definition)))
        bad += not same
    return bad


def test_kernel_is_bit_identical_to_the_reference_and_the_definition():
    assert _check_against_definition(_kernels.held_levels, range(400)) == 0


def test_sabotaged_kernel_is_caught():
    def short_hold(r, n):  # one sample too short a debounce
        return _kernels.held_levels(r, max(1, n - 1))

    assert _check_against_definition(short_hold, range(400)) > 50


def _run_with_faults(seed: int) -> Run:
    rng = np.random.default_rng(seed)
    n, k = 3000, 2
    t = np.arange(n) * 2e-4
    fa = np.zeros((n, k), bool)
    for j in range(k):
        a = int(rng.integers(200, 2500))
        fa[a:a + int(rng.integers(50, 400)), j] = True
    r = rng.standard_normal((n, k)) + 4.0 * fa
    return Run(t, r, fa)


def _sweep(run: Run):
    return perf.threshold_sweep(run, [2.5, 3.0], np.geomspace(0.3, 3.0, 15),
                                min_duration=0.002, isolation_window=0.01, settle=0.01)


def _same(a, b) -> bool:
    return (np.array_equal(a.n_detected, b.n_detected) and np.array_equal(a.n_isolated,
            b.n_isolated) and np.array_equal(a.false_alarms, b.false_alarms)
            and np.array_equal(a.cross_alarms, b.cross_alarms)
            and all(np.array_equal(x, y, equal_nan=True) for x, y in zip(a.delays, b.delays)))


def test_sweep_counts_identical_with_kernel_and_reference(monkeypatch):
    runs = [_run_with_faults(s) for s in range(30)]
    fast = [_sweep(r) for r in runs]
    monkeypatch.setattr(perf, "_held", perf._held_reference)
    monkeypatch.setattr(_kernels, "up_steps", perf._up_steps_reference)  # pure numpy path
    slow = [_sweep(r) for r in runs]
    assert all(_same(a, b) for a, b in zip(fast, slow))
    # sabotage: a one-sample-short debounce changes the counts of some run
    monkeypatch.setattr(perf, "_held", lambda r, n: _kernels.held_levels(r, n - 1))
    bad = [_sweep(r) for r in runs]
    assert not all(_same(a, b) for a, b in zip(bad, slow))


def test_kernel_cached_and_compiled_once():
    disp = _kernels._held_kernel
    assert disp._cache.__class__.__name__ != "NullCache"  # cache=True: compiled once on disk
    rng = np.random.default_rng(0)
    for n in (10, 1000, 50001):
        _kernels.held_levels(rng.standard_normal((n, 2)), 25)
        _kernels.held_levels(rng.standard_normal((n, 3)).T.T[:, :2], 7)  # a strided view
        _kernels.held_levels(rng.standard_normal(n), 1)
    assert len(disp.signatures) == 1  # one signature: no recompilation per run


@pytest.mark.parametrize("n_hold", [1, 4])
def test_kernel_edges(n_hold):
    r = np.array([[-0.0, 1.0], [2.0, -3.0], [1.0, 0.5]])
    h = _kernels.held_levels(r, n_hold)
    assert np.array_equal(h, perf._held_reference(r, n_hold))
    if n_hold > r.shape[0]:
        assert np.all(h == -np.inf)


def _up_steps_disagreements(fn, seeds: range) -> int:
    bad = 0
    for seed in seeds:
        rng = np.random.default_rng(seed)
        r, n = _random_run(rng)
        h = _kernels.held_levels(r, n)[0]
        mask = rng.random(h.size) < rng.uniform(0.2, 1.0)
        floor = float(rng.uniform(-0.5, 2.0))
        got = fn(h, mask, floor)
        ref = perf._up_steps_reference(h, mask, floor)
        bad += not (np.array_equal(got[0], ref[0]) and np.array_equal(got[1], ref[1]))
    return bad


def test_up_steps_kernel_equals_reference_and_sabotage_is_caught():
    assert _up_steps_disagreements(_kernels.up_steps, range(400)) == 0

    def shifted(h, mask, floor):  # sabotage: the mask one sample late
        return _kernels.up_steps(h, np.r_[False, mask[:-1]], floor)

    assert _up_steps_disagreements(shifted, range(400)) > 50
    disp = _kernels._up_steps_kernel
    assert disp._cache.__class__.__name__ != "NullCache"
    assert len(disp.signatures) == 1
