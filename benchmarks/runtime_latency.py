"""Step latency of the per-sample runtime, switches included (issue 13 item 2).

The loop is the demo's (``studies/scenarios/demo.toml``) design path at 5 kHz: the
20-mode m1 beam, Levine-Athans SOF library (diagonal, static) and the Beard-Jones filter
(detection eigenvalues exp(-1500 T), exp(-1800 T)), designed on the ZOH model by
``ftavc.studies.build`` exactly as a sampled-data study would. The supervisor
(``policy="follow"``, one-sample debounce) is driven by a scripted sensor stream: noise
plus short bursts on alternating sensors, so that the mode switches every few tens of
samples (thousands of switches in 1e5 steps). A few NaN / 1e300 glitches exercise the
guard.

Prints median / p99 / p99.9 / max of ``rt.step`` over 1e5 steps (target p99.9 <= 20 us),
and the same for the switching steps alone. ``--legacy FILE`` also times another
implementation of the runtime module in the same run, e.g. the pre-issue-13 one
(repacking its buffers in Python on every switch)::

    git show 56f0870:src/ftavc/runtime.py > /tmp/old_runtime.py
    python benchmarks/runtime_latency.py --legacy /tmp/old_runtime.py

Runs with one BLAS thread. Each implementation is timed with the wall clock and with the
thread CPU clock: on a loaded machine the wall-clock tail (p99.9, max) is the OS
scheduler preempting the process (about once per scheduler tick, i.e. every ~1000
steps at load > cores), not the code. The thread CPU clock excludes the time spent
descheduled (not the cold caches after it); the per-step minimum over repeats of the
same deterministic run removes preemption altogether and is the code's own latency.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import copy  # noqa: E402
import gc  # noqa: E402
import importlib.util  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

DT = 2e-4


def build_loop():
    """Controller library and monitor of the demo design path, sampled at 5 kHz."""
    from ftavc.studies import build
    from ftavc.studies.runner import Context, get_scenario

    s = copy.deepcopy(get_scenario("demo").primary["settings"])
    s["controller"]["sample_rate_hz"] = 1.0 / DT
    s["fdi"]["eigenvalues"] = [float(np.exp(-1500 * DT)), float(np.exp(-1800 * DT))]
    ctx = Context("/tmp/ftavc-runtime-latency", progress=False)
    lib, _ = build.controller_library(s, ctx, build.design_models(s, ctx, "controller"))
    mon, _ = build.residual_generator(s, ctx, build.design_models(s, ctx, "fdi"), lib)
    return lib, mon


def drive(n: int, my: int, seed: int = 0) -> np.ndarray:
    """Noise plus 30-sample 500 Hz bursts on alternating sensors every 60 samples, and
    40 NaN glitches (no huge finite ones: they poison the legacy runtime, which then
    stops switching and would be timed on an easier drive)."""
    rng = np.random.default_rng(seed)
    y = 1e-3 * rng.standard_normal((n, my))
    t = np.arange(n) * DT
    for j, k0 in enumerate(range(100, n - 30, 60)):
        y[k0:k0 + 30, j % 2] += 0.5 * np.sin(2 * np.pi * 500 * t[k0:k0 + 30])
    y[rng.integers(0, n, 20), 0] = np.nan
    y[rng.integers(0, n, 20), 1] = np.nan
    return y


def run(module, lib, mon, sup, y: np.ndarray, clock,
        repeats: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Latency of every ``rt.step`` [us] and which steps switched.

    With ``repeats > 1`` the same deterministic run (reset, same drive) is repeated and
    each step's latency is its minimum over the repeats: preemption strikes different
    steps in each repeat, the code's own cost (switches included) is the same.
    """
    rt = module.FaultTolerantRuntime(lib, mon, sup)
    for k in range(2000):  # warm-up (numba compile, caches)
        rt.step(y[k])
    n = y.shape[0]
    lat = np.full(n, np.inf)
    sw = np.zeros(n, bool)
    rows = [np.ascontiguousarray(r) for r in y]
    one = np.empty(n)
    for _ in range(repeats):
        rt.reset()
        gc.disable()
        try:
            for k in range(n):
                before = rt.n_switches
                t0 = clock()
                rt.step(rows[k])
                one[k] = clock() - t0
                sw[k] = rt.n_switches != before
        finally:
            gc.enable()
        np.minimum(lat, one, out=lat)
    return lat / 1e3, sw


def report(name: str, lat: np.ndarray, sw: np.ndarray) -> dict:
    q = {p: float(np.percentile(lat, p)) for p in (50, 99, 99.9)}
    q["max"] = float(lat.max())
    s = lat[sw]
    print(f"{name:>8}: {lat.size} steps, {int(sw.sum())} switches | median {q[50]:6.2f} us  "
          f"p99 {q[99]:6.2f}  p99.9 {q[99.9]:6.2f}  max {q['max']:8.1f}")
    if s.size:
        print(f"{'':>8}  switching steps: median {np.median(s):6.2f} us  "
              f"p99 {np.percentile(s, 99):6.2f}  max {s.max():8.1f}")
    return q


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--legacy", help="path of another runtime.py to time in the same run")
    args = ap.parse_args()
    import ftavc.runtime as current
    from ftavc.supervisor import Conditioning, Supervisor

    lib, mon = build_loop()
    y = drive(args.steps, 3)
    cond = Conditioning(dc_block_hz=None, lowpass_hz=None, rms_time=0.001)
    sup = Supervisor(threshold=0.05, debounce=0.0, clear_debounce=0.0, policy="follow",
                     conditioning=cond, fault_names=["u1", "u2"], actuators=[0, 1])
    print(f"20-mode beam at {1 / DT:.0f} Hz: monitor {mon.monitor.nstates} states, "
          f"{len(lib)} static controllers")
    clocks = (("wall", time.perf_counter_ns, 1), ("cpu", time.thread_time_ns, 1),
              (f"wall, per-step min of {args.repeats}", time.perf_counter_ns, args.repeats))
    impls = [("current", current)]
    if args.legacy:
        spec = importlib.util.spec_from_file_location("ftavc._legacy_runtime", args.legacy)
        legacy = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = legacy  # numba's cache re-imports the module by name
        spec.loader.exec_module(legacy)
        impls.append(("legacy", legacy))
    q = {}
    for cname, clock, rep in clocks:
        print(f"-- {cname} clock" + (" (thread CPU time: excludes preemption by other "
                                     "processes, includes the clock's own ~0.5 us)"
                                     if cname == "cpu" else ""))
        for name, mod in impls:
            q[name, cname] = report(name, *run(mod, lib, mon, sup, y, clock, rep))
        if args.legacy:
            a, b = q["legacy", cname], q["current", cname]
            print("   legacy / current: " + "  ".join(
                f"{k if isinstance(k, str) else 'p' + format(k, 'g')} {a[k] / b[k]:.1f}x"
                for k in (50, 99, 99.9, "max")))
    for cname, *_ in clocks:
        v = q["current", cname][99.9]
        print(f"target p99.9 <= 20 us ({cname} clock): {'met' if v <= 20 else 'NOT met'} "
              f"({v:.2f} us)")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
