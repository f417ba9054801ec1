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
and the same for the switching steps alone. ``--legacy-src DIR`` also times, in a
subprocess of the same run, the ftavc found in ``DIR`` (a ``src/`` tree), e.g. the
pre-issue-13 runtime that repacked its buffers in Python on every switch (its
``runtime.py``, ``supervisor/`` and ``simulation/`` from commit 56f0870 over the
current tree)::

    python benchmarks/runtime_latency.py --legacy-src /tmp/old/src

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
import json  # noqa: E402
import subprocess  # noqa: E402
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


def measure(label: str, repeats: int, steps: int) -> dict:
    """Time ``ftavc.runtime`` (whichever is importable) under the three clocks."""
    import ftavc.runtime as module
    from ftavc.supervisor import Conditioning, Supervisor

    lib, mon = build_loop()
    y = drive(steps, 3)
    cond = Conditioning(dc_block_hz=None, lowpass_hz=None, rms_time=0.001)
    sup = Supervisor(threshold=0.05, debounce=0.0, clear_debounce=0.0, policy="follow",
                     conditioning=cond, fault_names=["u1", "u2"], actuators=[0, 1])
    print(f"[{label}] 20-mode beam at {1 / DT:.0f} Hz: monitor {mon.monitor.nstates} states, "
          f"{len(lib)} static controllers ({module.__file__})")
    out = {}
    for cname, clock, rep in CLOCKS(repeats):
        q = report(f"{label} {cname}", *run(module, lib, mon, sup, y, clock, rep))
        out[cname] = {str(k): v for k, v in q.items()}
    return out


def CLOCKS(repeats: int):  # noqa: N802 - a table
    return (("wall", time.perf_counter_ns, 1), ("cpu", time.thread_time_ns, 1),
            (f"min{repeats}", time.perf_counter_ns, repeats))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--legacy-src", help="a src/ directory holding another ftavc (e.g. the "
                    "pre-issue-13 runtime and supervisor) to time in the same run")
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    print("clocks: wall = perf_counter; cpu = thread CPU time (excludes time descheduled, "
          "includes the clock's ~0.5 us); min{r} = per-step minimum of the wall clock over "
          "r repeats of the same deterministic run (removes preemption)")
    q = measure("legacy" if args.json else "current", args.repeats, args.steps)
    if args.json:
        print("JSON " + json.dumps(q))
        return
    if args.legacy_src:
        env = dict(os.environ, PYTHONPATH=os.path.abspath(args.legacy_src))
        out = subprocess.run([sys.executable, __file__, "--json", "--steps", str(args.steps),
                              "--repeats", str(args.repeats)], env=env, check=True,
                             capture_output=True, text=True).stdout
        print("\n".join(line for line in out.splitlines() if not line.startswith("JSON ")))
        ql = json.loads(next(line for line in out.splitlines() if line.startswith("JSON "))[5:])
        for cname in q:
            a, b = ql[cname], q[cname]
            print(f"legacy / current ({cname}): " + "  ".join(
                f"{k} {a[k] / b[k]:.1f}x" for k in ("50", "99", "99.9", "max")))
    for cname in q:
        v = q[cname]["99.9"]
        print(f"target p99.9 <= 20 us ({cname}): {'met' if v <= 20 else 'NOT met'} ({v:.2f} us)")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
