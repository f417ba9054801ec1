"""Identification speed: 6 inputs x 6 outputs, 1e6 samples, 36-state model.

Run: ``python benchmarks/sysid_speed.py [--samples 1000000] [--arx-order 12]``.

Data: the virtual laboratory with the six actuators excited in turn (``u1..u6``,
1e6 samples in all at 2.5 kHz, 1 % sensor noise). Timed:

* ``fit_arx`` (default solver: lag-correlation Gram + iterative refinement), and the
  QR solver (chunked CholeskyQR2 of the explicit regressor);
* the whole ``identify`` chain (ARX, realisation, weighted reduction to 36 states,
  validation simulation of every experiment), without and with the low-band mode
  search + refit (the default);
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

from ftavc.sysid import arx_regressor, fit_arx, identify, run_experiment


def loop_regressor(u, y, n):
    rows = []
    for t in range(n, u.shape[0]):
        phi = [u[t]]
        for i in range(1, n + 1):
            phi.append(-y[t - i])
            phi.append(u[t - i])
        rows.append(np.concatenate(phi))
    return np.array(rows)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--arx-order", type=int, default=12)
    ap.add_argument("--skip-qr", action="store_true")
    args = ap.parse_args()
    n = args.arx_order
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', '(unset)')}, "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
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

    for low in (None, (3.0, 70.0)):
        t = time.perf_counter()
        res = identify(ds, order=36, arx_orders=(n,), low_band=low)
        t_run = time.perf_counter() - t
        if low is None:
            t_id = t_run
        peaks = res.info.get("identified_resonances_hz", [])
        print(f"identify (ARX {n} -> 36 states, weighted BT, validation, low_band={low}): "
              f"{t_run:.2f} s; mean validation fit {np.mean(res.validation['fit']):.1f} %, "
              f"min {np.min(res.validation['fit']):.1f} %; lowest peaks "
              f"{', '.join(f'{f:.2f}' for f in peaks[:3])} Hz")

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
    print(f"target <= {target:g} s for the identification: fit_arx {t_fit:.1f} s, "
          f"identify (no low-band search) {t_id:.1f} s -> "
          f"{'met' if t_id <= target else 'NOT met'}")


if __name__ == "__main__":
    main()
