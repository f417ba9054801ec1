"""Identification speed: 6 inputs x 6 outputs, 1e6 samples, 36-state model; and 7 x 6 at 5 kHz.

Run: ``python benchmarks/sysid_speed.py [--samples 1000000] [--arx-order 12]``;
``--only-5k`` runs just the simultaneous-excitation case below.

**5 kHz, simultaneous excitation** (issue 19): the virtual laboratory with all seven
inputs (``d, u1..u6``) excited at once by independent band-limited noise, six outputs,
5 kHz, 1e5 and 1e6 samples. Timed: the whole default ``identify(ds, order=36)``
(figures excluded: decimation to 2.5 kHz, ARX 12/16/20, reduction, MIMO-H1 low-band
mode search, modes added, output-error refinement of the low-band poles, refit, mapping
back to 5 kHz, feed-through decision), wall
and process CPU time (the CPU time is what an unloaded machine would take, the machine
being shared), against the obvious alternative measured in the same run: the same
chain at the recording's rate (``decimate=1``), with its fit, and the chain without the
output-error pole refinement (``oe=False``), with its fit and worst resonance error.

Data: the virtual laboratory with the six actuators excited in turn (``u1..u6``,
1e6 samples in all at 2.5 kHz, 1 % sensor noise). Timed:

* ``fit_arx`` (default solver: lag-correlation Gram + iterative refinement), and the
  QR solver (chunked CholeskyQR2 of the explicit regressor);
* the **full default** ``identify(ds, order=36)`` (ARX orders 12/16/20 from one
  factorisation, realisation, weighted reduction to 36 states, low-band mode search,
  modal blocks added, fixed-pole refit of ``B, D`` and ``C, D``, validation simulation
  of every experiment for every candidate) - the number the <= 10 s target is about;
* ``identify`` with one ARX order (12), with and without the low-band search + refit;
* the fixed-pole refit ``refine_io`` as a filtering problem (default: modal
  recursions, normal equations from small correlations) against the previous
  implementation (one simulation per state direction, explicit ``N ny x (n + ny)``
  regressor), on the same model;
* the obvious alternatives, measured on a slice and extrapolated linearly in the number
  of samples (both are O(N)): a per-sample Python loop building the regressor followed
  by ``np.linalg.lstsq`` (what a popular ARX implementation does), and
  ``np.linalg.lstsq`` (SVD) on the explicit vectorised regressor.

BLAS threads: on a shared 2-core machine OpenBLAS threading can be several times
slower than one thread; the script reports ``OPENBLAS_NUM_THREADS`` and the load.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from ftavc.sysid import LabSetup, arx_regressor, fit_arx, identify, refine_io, run_experiment


def loop_regressor(u, y, n):
    rows = []
    for t in range(n, u.shape[0]):
        phi = [u[t]]
        for i in range(1, n + 1):
            phi.append(-y[t - i])
            phi.append(u[t - i])
        rows.append(np.concatenate(phi))
    return np.array(rows)


def _timed(fn):
    t, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t, time.process_time() - c


def simultaneous_5k(samples: int) -> float:
    """The 7-input, 6-output, 5 kHz, all-inputs-at-once case; returns the identify wall time."""
    setup = LabSetup(rate_hz=5000.0)
    ds, t_lab, _ = _timed(lambda: run_experiment(seed=0, duration=samples / 5000.0,
                                                  setup=setup, simultaneous=True))
    res, wall, cpu = _timed(lambda: identify(ds, order=36))
    fit = float(np.median(res.validation["fit"]))
    line = (f"5 kHz simultaneous, {ds.n_inputs} in x {ds.n_outputs} out, {ds.n_samples:.0e} "
            f"samples (lab {t_lab:.1f} s): identify {wall:.2f} s wall, {cpu:.2f} s CPU; "
            f"median held-out fit {fit:.1f} %, ||D|| {res.info['D_norm']:.3g} "
            f"(kept: {res.info['feedthrough']['kept']})")
    print(line)
    alt, wall1, cpu1 = _timed(lambda: identify(ds, order=36, decimate=1))
    print(f"  alternative, no decimation (ARX at 5 kHz): {wall1:.2f} s wall, {cpu1:.2f} s CPU "
          f"(x{cpu1 / cpu:.2f} of the default), median fit "
          f"{np.median(alt.validation['fit']):.1f} %, ||D|| {alt.info['D_norm']:.3g}")
    fixed, wall2, cpu2 = _timed(lambda: identify(ds, order=36, oe=False))
    print(f"  alternative, fixed low-band poles (oe=False): {wall2:.2f} s wall, {cpu2:.2f} s "
          f"CPU (x{cpu2 / cpu:.2f} of the default), median fit "
          f"{np.median(fixed.validation['fit']):.1f} %; worst peak error below the band edge "
          f"{_worst_peak(fixed):.2f} % against {_worst_peak(res):.2f} % with the OE step "
          f"({res.info.get('oe', {}).get('time_s', 0.0):.2f} s wall of the default)")
    return wall


def _worst_peak(res) -> float:
    errs = [abs(r["error_pct"]) if r.get("error_pct") is not None else np.inf
            for r in res.info.get("resonances", [])]
    return float(max(errs)) if errs else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--arx-order", type=int, default=12)
    ap.add_argument("--skip-qr", action="store_true")
    ap.add_argument("--only-5k", action="store_true")
    args = ap.parse_args()
    n = args.arx_order
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', '(unset)')}, "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    # warm the numba kernels (compiled or loaded from the cache once per process)
    identify(run_experiment(seed=1, duration=1.0, simultaneous=True), order=36,
             arx_orders=(6,))
    walls = {k: simultaneous_5k(k) for k in (100_000, 1_000_000)}
    print(f"target <= 10 s at 1e6 (5 kHz simultaneous): {walls[1_000_000]:.1f} s wall -> "
          f"{'met' if walls[1_000_000] <= 10 else 'NOT met'} at load "
          f"{os.getloadavg()[0]:.1f} (compare the CPU time above on a shared machine)")
    if args.only_5k:
        return
    inputs = [f"u{i}" for i in range(1, 7)]
    t = time.perf_counter()
    full = run_experiment(seed=0, duration=args.samples / 6 / 2500.0, inputs=inputs)
    ds = full.select(inputs=inputs)  # 6 inputs x 6 outputs
    print(f"virtual lab: {ds.n_samples} samples, {ds.n_inputs} in x {ds.n_outputs} out: "
          f"{time.perf_counter() - t:.1f} s")
    p = ds.n_inputs + n * (ds.n_inputs + ds.n_outputs)
    print(f"ARX order {n}: {p} regressors per output, {p * ds.n_outputs} parameters")

    t = time.perf_counter()
    fit = fit_arx(ds, n)
    t_fit = time.perf_counter() - t
    print(f"fit_arx (solver={fit.info['solver']}, cond {fit.info['cond']:.3g}): {t_fit:.2f} s")
    if not args.skip_qr:
        t = time.perf_counter()
        fq = fit_arx(ds, n, solver="qr")
        t_qr = time.perf_counter() - t
        dif = np.abs(fq.model.theta - fit.model.theta).max() / np.abs(fq.model.theta).max()
        print(f"fit_arx (solver=qr, CholeskyQR2): {t_qr:.2f} s "
              f"(x{t_qr / t_fit:.1f}); max relative parameter difference {dif:.1e}")

    t = time.perf_counter()
    res = identify(ds, order=36)
    t_full = time.perf_counter() - t
    peaks = res.info.get("identified_resonances_hz", [])
    print(f"identify(ds, order=36) FULL DEFAULT (ARX {'/'.join(map(str, (12, 16, 20)))}, "
          f"low band + refit, ARX {res.info['arx_order']} chosen): {t_full:.2f} s "
          f"(ARX fit {res.info['time_arx_s']:.2f} s); mean validation fit "
          f"{np.mean(res.validation['fit']):.1f} %, min {np.min(res.validation['fit']):.1f} %; "
          f"lowest peaks {', '.join(f'{f:.2f}' for f in peaks[:3])} Hz")
    times = {}
    for low in (None, (3.0, 70.0)):
        t = time.perf_counter()
        r1 = identify(ds, order=36, arx_orders=(n,), low_band=low)
        times[low] = time.perf_counter() - t
        peaks = r1.info.get("identified_resonances_hz", [])
        print(f"identify (ARX {n} only, low_band={low}): {times[low]:.2f} s "
              f"(x{times[low] / t_full:.2f} of the full default); mean validation fit "
              f"{np.mean(r1.validation['fit']):.1f} %, min {np.min(r1.validation['fit']):.1f} %;"
              f" lowest peaks {', '.join(f'{f:.2f}' for f in peaks[:3])} Hz")
    t_id = times[None]

    # the refit step: filtering formulation vs one simulation per state direction
    pre = identify(ds, order=36, arx_orders=(n,), refine=False)
    est, _ = ds.split(0.7)
    t = time.perf_counter()
    fast, finfo = refine_io(pre.model, est)
    t_fast = time.perf_counter() - t
    t = time.perf_counter()
    slow, _ = refine_io(pre.model, est, method="simulate")
    t_slow = time.perf_counter() - t
    dif = max(float(np.abs(np.asarray(getattr(fast, M)) - np.asarray(getattr(slow, M))).max()
                    / np.abs(np.asarray(getattr(slow, M))).max()) for M in "BCD")
    print(f"refine_io (36 states, {est.n_samples} estimation samples): modal/filtering "
          f"{t_fast:.2f} s vs per-direction simulation {t_slow:.2f} s (x{t_slow / t_fast:.1f}); "
          f"max relative difference of B, C, D {dif:.1e}; path {finfo['bd_path'][0]}, "
          f"eigenvector basis cond {finfo['modal_cond']:.3g}")

    # alternatives on a slice, extrapolated
    e = ds.experiments[0]
    m = 20000
    u, y = e.u[:m], e.y[:m]
    t = time.perf_counter()
    Phi = loop_regressor(u, y, n)
    np.linalg.lstsq(Phi, y[n:], rcond=None)
    t_loop = (time.perf_counter() - t) * ds.n_samples / m
    t = time.perf_counter()
    Phi = arx_regressor(u, y, n, n)
    np.linalg.lstsq(Phi, y[n:], rcond=None)
    t_lstsq = (time.perf_counter() - t) * ds.n_samples / m
    print(f"alternative: per-sample Python-loop regressor + np.linalg.lstsq: ~{t_loop:.0f} s "
          f"(extrapolated from {m} samples) -> fit_arx is x{t_loop / t_fit:.0f} faster")
    print(f"alternative: vectorised regressor + np.linalg.lstsq (SVD) on all rows: "
          f"~{t_lstsq:.1f} s (extrapolated; needs {ds.n_samples * p * 8 / 1e9:.1f} GB) -> "
          f"x{t_lstsq / t_fit:.1f}")
    target = 10.0
    print(f"target <= {target:g} s for the identification: full default identify "
          f"{t_full:.1f} s -> {'met' if t_full <= target else 'NOT met'} "
          f"(fit_arx {t_fit:.1f} s, identify without the low-band search {t_id:.1f} s); "
          f"load average now {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
