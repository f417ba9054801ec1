"""Step latency of the exported C loop (issue 20 item 3), against the Python runtime.

Two loops, each exported with :func:`ftavc.export.generate` and compiled with
``gcc -O2 -std=c99`` (no ``-march``: portable x86-64 code):

* **demo**: the demo's design path sampled at 5 kHz (``ftavc.studies.deploy``): 20-mode
  beam, 40-state Beard-Jones filter, 4 static SOF controllers; the supervisor of
  ``benchmarks/runtime_latency.py`` (``policy="follow"``, no debounce) and its drive
  (noise plus bursts on alternating sensors: thousands of switches in 1e5 steps, NaN
  glitches for the guard);
* **plate**: a ~200-state loop: the ``plate-ftc`` scenario's 100-mode plate (200
  states) at 5 kHz, a full-order discrete Beard-Jones filter for actuators 1 and 2, a
  static decentralised library (the latency depends on the dimensions only).

Each loop is timed three ways in the same run: inside C (``clock_gettime`` around every
``ftavc_step``, per-step minimum over ``--repeats`` runs of the same deterministic
drive: removes preemption; and the raw first run), through ctypes
(:class:`ftavc.export.CRuntime`), and the Python :class:`FaultTolerantRuntime.step`.
Prints median / p99 / max for all steps and for the switching steps alone, and the
ratios Python / C. Target: p99 <= 2 us at 40 states, switching steps included.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import ctypes  # noqa: E402
import gc  # noqa: E402
import subprocess  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from runtime_latency import drive  # noqa: E402  (the same drive, same directory)

DT = 2e-4

BENCH_C = r"""
#define _POSIX_C_SOURCE 199309L
#include <time.h>
#include "ftavc_loop.h"
static double now_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e9 + (double)t.tv_nsec;
}
/* per-step latency [ns] (minimum over reps), switch flags, raw first-run latency */
double ftavc_bench(const double *Y, const double *D, long n, int reps, double *lat,
                   double *first, int *sw)
{
    static ftavc_state s;
    double u[FTAVC_NU], t_all = 0.0, c0, c1;
    long k;
    int r;
    for (r = 0; r < reps; ++r) {
        double ta = now_ns();
        ftavc_init(&s);
        for (k = 0; k < n; ++k) {
            const double t0 = now_ns();
            const int w = ftavc_step(&s, Y + k * FTAVC_NY, FTAVC_ND ? D + k * FTAVC_ND : 0, u);
            const double t1 = now_ns();
            if (r == 0) {
                lat[k] = t1 - t0;
                first[k] = t1 - t0;
            } else if (t1 - t0 < lat[k]) {
                lat[k] = t1 - t0;
            }
            sw[k] = w;
        }
        t_all = now_ns() - ta;
    }
    c0 = now_ns();
    for (k = 0; k < 1000; ++k)
        (void)now_ns();
    c1 = now_ns();
    return (c1 - c0) / 1000.0 + 0.0 * t_all;  /* cost of one clock read [ns] */
}
"""


def demo_loop():
    """The demo loop at 5 kHz with the runtime_latency supervisor."""
    from ftavc.runtime import FaultTolerantRuntime
    from ftavc.studies.deploy import build_deployment
    from ftavc.supervisor import Conditioning, Supervisor

    dep = build_deployment("demo", quick=True)
    cond = Conditioning(dc_block_hz=None, lowpass_hz=None, rms_time=0.001)
    sup = Supervisor(threshold=0.05, debounce=0.0, clear_debounce=0.0, policy="follow",
                     conditioning=cond, fault_names=["u1", "u2"], actuators=[0, 1])
    return FaultTolerantRuntime(dep.library, dep.monitor, sup)


def plate_loop():
    """plate-ftc's 100-mode plate at 5 kHz: full-order discrete Beard-Jones filter,
    static decentralised library, the same supervisor."""
    from ftavc import controllers
    from ftavc.fdi.beard_jones import design_beard_jones
    from ftavc.models import discretize, input_indices
    from ftavc.runtime import FaultTolerantRuntime
    from ftavc.studies import build
    from ftavc.studies.runner import Context, get_scenario
    from ftavc.supervisor import Conditioning, Supervisor

    s = get_scenario("plate-ftc").primary["settings"]
    ctx = Context(Path(tempfile.gettempdir()) / "ftavc-bench", progress=False)
    plant, _ = build.simulated_plant(s, ctx)
    pd = discretize(plant, DT)
    keep = [pd.input_labels[i] for i in input_indices(pd, "d") + input_indices(pd, "u")]
    pd = build.select_io(pd, keep)
    bj = design_beard_jones(pd, [0, 1], None, disturbance="known")
    ul = [pd.input_labels[i] for i in input_indices(pd, "u")]
    yl = list(pd.output_labels)
    lib = controllers.static_library(-0.01 * np.eye(len(ul), len(yl)), [0, 1], DT, yl, ul)
    cond = Conditioning(dc_block_hz=None, lowpass_hz=None, rms_time=0.001)
    sup = Supervisor(threshold=0.05, debounce=0.0, clear_debounce=0.0, policy="follow",
                     conditioning=cond, fault_names=["u1", "u2"], actuators=[0, 1])
    return FaultTolerantRuntime(lib, bj, sup)


def build_c(rt, where: Path, precision: str = "double") -> Path:
    from ftavc.export import generate

    generate(rt, where, name="bench", precision=precision)
    (where / "bench.c").write_text(BENCH_C)
    so = where / "libbench.so"
    subprocess.run(["gcc", "-O2", "-std=c99", "-Wall", "-Werror", "-fPIC", "-shared",
                    *(str(where / f) for f in ("ftavc_loop.c", "ftavc_data.c", "bench.c")),
                    "-lm", "-o", str(so)], check=True)
    return so


def stats(lat_us: np.ndarray, sw: np.ndarray) -> dict:
    out = {"median": np.median(lat_us), "p99": np.percentile(lat_us, 99), "max": lat_us.max()}
    s = lat_us[sw]
    if s.size:
        out.update(sw_median=np.median(s), sw_p99=np.percentile(s, 99), sw_max=s.max())
    return {k: float(v) for k, v in out.items()}


def line(name: str, q: dict, nsw: int) -> None:
    sw = (f" | switching ({nsw}): median {q['sw_median']:6.3f}  p99 {q['sw_p99']:6.3f}  max "
          f"{q['sw_max']:8.2f}") if "sw_median" in q else ""
    print(f"  {name:<22} median {q['median']:6.3f} us  p99 {q['p99']:6.3f}  max "
          f"{q['max']:8.2f}{sw}")


def time_steps(step, rows, drows) -> np.ndarray:
    n = len(rows)
    lat = np.empty(n)
    clock = time.perf_counter_ns
    gc.disable()
    try:
        for k in range(n):
            t0 = clock()
            step(rows[k], drows[k])
            lat[k] = clock() - t0
    finally:
        gc.enable()
    return lat / 1e3


def bench(label: str, rt, steps: int, repeats: int, precision: str = "double") -> dict:
    from ftavc.export import CRuntime

    nx = rt._M3.shape[1] - rt.mu - rt.kz
    print(f"[{label}] {nx} states ({rt._F.nstates} monitor), {rt.my} sensors, {rt.mu} "
          f"actuators, {len(rt._modes)} modes, matrix {rt._M3.shape[1]} x {rt._M3.shape[2]}")
    y = drive(steps, rt.my)
    d = np.zeros((steps, max(rt.nd, 1)))
    with tempfile.TemporaryDirectory(prefix="ftavc-bench-") as tmp:
        so = build_c(rt, Path(tmp), precision)
        lib = ctypes.CDLL(str(so))
        lib.ftavc_bench.restype = ctypes.c_double
        lat = np.zeros(steps)
        first = np.zeros(steps)
        sw = np.zeros(steps, np.int32)
        p = [a.ctypes.data_as(ctypes.c_void_p) for a in (np.ascontiguousarray(y),
                                                         np.ascontiguousarray(d))]
        clk = lib.ftavc_bench(p[0], p[1], ctypes.c_long(steps), ctypes.c_int(repeats),
                              lat.ctypes.data_as(ctypes.c_void_p),
                              first.ctypes.data_as(ctypes.c_void_p),
                              sw.ctypes.data_as(ctypes.c_void_p))
        swb = sw.astype(bool)
        res = {"c_min": stats(lat / 1e3, swb), "c_raw": stats(first / 1e3, swb)}
        c = CRuntime(so)
        rows = [np.ascontiguousarray(r) for r in y]
        drows = [np.ascontiguousarray(r[:rt.nd]) if rt.nd else None for r in d]
        c.reset()
        res["ctypes"] = stats(time_steps(c.step, rows, drows), swb)
        for k in range(2000):
            rt.step(rows[k], drows[k])
        rt.reset()
        res["python"] = stats(time_steps(rt.step, rows, drows), swb)
        if rt.n_switches != int(swb.sum()) or int(swb.sum()) != c.n_switches:
            msg = f"C ({precision}) and Python switched {c.n_switches} / {rt.n_switches} times"
            if precision != "single":  # all-float may drift (docs/deploy.md)
                raise AssertionError(msg)
            print("  note: " + msg)
    nsw = int(swb.sum())
    print(f"  {steps} steps, {nsw} switches; clock_gettime itself {clk:.0f} ns (included "
          "in the C numbers)")
    for name, key in ((f"C, min of {repeats} runs", "c_min"), ("C, single run", "c_raw"),
                      ("C via ctypes", "ctypes"), ("Python runtime.step", "python")):
        line(name, res[key], nsw)
    a, b = res["python"], res["c_min"]
    print("  Python / C: " + "  ".join(f"{k} {a[k] / b[k]:.1f}x" for k in a if k in b))
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-plate", action="store_true", help="only the demo loop")
    ap.add_argument("--float", dest="precision", default="double",
                    choices=("double", "single", "mixed"), help="precision of the C loop")
    args = ap.parse_args()
    print(f"C loop precision: {args.precision}")
    res = {"demo": bench("demo", demo_loop(), args.steps, args.repeats, args.precision)}
    if not args.no_plate:
        res["plate"] = bench("plate", plate_loop(), args.steps, args.repeats, args.precision)
    q = res["demo"]["c_min"]
    worst = max(q["p99"], q.get("sw_p99", 0.0))
    print(f"target p99 <= 2 us at 40 states (switching steps included): "
          f"{'met' if worst <= 2 else 'NOT met'} ({worst:.3f} us, min-of-runs C clock; "
          f"single run p99 {res['demo']['c_raw']['p99']:.3f} us)")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
