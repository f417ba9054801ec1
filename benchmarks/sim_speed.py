"""Speed of the fault-tolerant closed-loop simulator (issue 6).

Scenario: three-pair 20-mode beam (40 states), 40-state Beard-Jones filter, static
velocity-feedback library, supervisor; 20 s at 5 kHz (1e5 steps), band-limited
disturbance + sensor noise, actuator 1 fails at 0.2 s and actuator 2 at 0.4 s.

Prints, in the same run:
  * the block engine (warm: configurations cached; cold: including their construction),
  * a straightforward per-step numpy loop of the same closed loop (same exact discrete
    matrices, supervisor in plain Python) -- checked to give the same mode sequence,
  * scipy.signal.dlsim of the nominal 80-state LTI loop (no switching, reference),
  * the per-sample runtime ``FaultTolerantRuntime.step`` (discrete filter + supervisor +
    controller, one call per sample).

Scaling (issue 18 item 4): the same loop on the ``plate4`` plate preset (four collocated
pairs, Beard-Jones filter of the plant's size, static library, supervisor) at 80 / 200 /
400 / 640 closed-loop states, 10 s at 5 kHz: the engine in us/step (warm: configurations
cached; and a one-shot ``simulate`` call that builds them), minor page faults per run, and
the ratio to a plain numpy per-step loop ``x <- Phi x + Gamma w`` of the same size measured
in the same run (targets: <= 0.4 us/step at 80 states, <= 2 us/step at 640). Times are CPU
seconds of this process (``time.process_time``) and wall seconds: on a shared machine the
CPU time is the steadier one.

Run: ``python benchmarks/sim_speed.py`` (``--scale-only``: only the plate rows;
``--sizes 80 640``: chosen closed-loop sizes).
"""

from __future__ import annotations

import os

# one BLAS thread (the engine itself also switches OpenBLAS to one thread for a run)
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import math  # noqa: E402
import resource  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import scipy.signal as sig  # noqa: E402

from ftavc.controllers import static_library  # noqa: E402
from ftavc.fdi import design_beard_jones  # noqa: E402
from ftavc.models import discretize, preset  # noqa: E402
from ftavc.modes import FaultMode  # noqa: E402
from ftavc.runtime import FaultTolerantRuntime  # noqa: E402
from ftavc.simulation import AdditiveFault, Disturbance, SensorNoise, Simulator  # noqa: E402
from ftavc.simulation._blas import single_thread_blas  # noqa: E402
from ftavc.supervisor import Supervisor  # noqa: E402

DT = 2e-4
T_END = 20.0


def library(m: int, gain: float, dt=None) -> dict:
    """Collocated velocity feedback per fault mode of u1, u2 (failed rows zeroed)."""
    return static_library(gain * np.eye(m), (0, 1), dt)


def best_of(fn, n=3):
    best = math.inf
    out = None
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def numpy_loop(sim: Simulator, W: np.ndarray, cols, sup: Supervisor, n: int):
    """Per-step loop: x <- Phi x + Gamma w, z = H x + J w, Python supervisor."""
    b = sim.bound
    k = b.n_faults
    c = sup.conditioning
    a_dc = 1 - math.exp(-2 * math.pi * c.dc_block_hz * DT)
    a_lp = 1 - math.exp(-2 * math.pi * c.lowpass_hz * DT)
    a_ms = 1 - math.exp(-DT / c.rms_time)
    n_on = max(1, round(sup.debounce / DT))
    n_off = max(1, round(sup.clear_debounce / DT))
    th_on, th_off = b.threshold_on.tolist(), b.threshold_off.tolist()
    base, lp, ms = [0.0] * k, [0.0] * k, [0.0] * k
    bit, con, coff = [0] * k, [0] * k, [0] * k
    ones = np.ones(sim.mu)
    smask = np.ones(sim.my)
    mode = FaultMode()
    cfg = sim.config(mode, 0, tuple(ones), tuple(smask), (0.0,) * sim.mu, tuple(cols))
    Phi, Gam, H, J = cfg.Phi, cfg.Gam, cfg.H, cfg.J
    x = np.zeros(Phi.shape[0])
    modes = np.zeros(n, dtype=np.int64)
    for i in range(n):
        w = W[i]
        z = H @ x + J @ w
        x = Phi @ x + Gam @ w
        code = 0
        for j in range(k):
            r = float(z[j])
            v = r - base[j]
            if not bit[j]:
                base[j] += a_dc * v
            lp[j] += a_lp * (v - lp[j])
            ms[j] += a_ms * (lp[j] * lp[j] - ms[j])
            e = math.sqrt(ms[j])
            if not bit[j]:
                con[j] = con[j] + 1 if e > th_on[j] else 0
                if con[j] >= n_on:
                    bit[j], con[j], coff[j] = 1, 0, 0
            else:
                coff[j] = coff[j] + 1 if e < th_off[j] else 0
                if coff[j] >= n_off:
                    bit[j], coff[j], con[j] = 0, 0, 0
            if bit[j]:
                code |= 1 << b.actuators[j]
        modes[i] = mode.code
        if code != mode.code:
            old = cfg
            mode = FaultMode(tuple(a for a in range(sim.mu) if code >> a & 1))
            cfg = sim.config(mode, 0, tuple(ones), tuple(smask), (0.0,) * sim.mu, tuple(cols))
            assert cfg.sizes == old.sizes
            Phi, Gam, H, J = cfg.Phi, cfg.Gam, cfg.H, cfg.J
    return modes


def _plain_loop(ncl: int, steps: int, nw: int) -> float:
    """CPU seconds of the obvious alternative: ``x <- Phi x + Gamma w`` per step."""
    rng = np.random.default_rng(0)
    Phi = rng.standard_normal((ncl, ncl)) / ncl
    Gam = rng.standard_normal((ncl, nw))
    W = rng.standard_normal((steps, nw))
    with single_thread_blas():
        t0 = time.process_time()
        x = np.zeros(ncl)
        for w in W:
            x = Phi @ x + Gam @ w
        return time.process_time() - t0


def _faults() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def scale_rows(sizes, T: float = 10.0) -> None:
    """Engine at plate sizes (issue 18 item 4), ratio to the plain per-step loop."""
    from ftavc.models import plate_preset
    from ftavc.simulation import simulate

    steps = int(round(T / DT))
    print(f"plate4 loop, {T:g} s at {1 / DT:.0f} Hz ({steps} steps), actuator 1 fault at 0.5 s; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"{'states':>6} {'block':>5} {'us/step cpu':>11} {'wall':>7} {'one-shot':>9} "
          f"{'faults/run':>10} {'numpy loop':>10} {'ratio':>6}")
    for ncl in sizes:
        P = plate_preset("plate4", n_modes=max(ncl // 4, 1)).statespace()
        F = design_beard_jones(P, ["u1", "u2"], detection_hz=100.0)
        lib = static_library(0.01 * np.eye(4), (0, 1), None)
        sup = Supervisor(threshold=[1e3, 1e3])
        sim = Simulator(P, lib, F, sup, dt=DT)
        faults = [AdditiveFault(actuator=0, start=0.5)]
        kw = dict(disturbance=Disturbance(rms=1.0), seed=1)
        sim.run(T, faults, **kw)  # configurations and compile cache
        cpu = wall = math.inf
        flt = 0
        for _ in range(3):
            f0, c0, w0 = _faults(), time.process_time(), time.perf_counter()
            sim.run(T, faults, **kw)
            cpu = min(cpu, time.process_time() - c0)
            wall = min(wall, time.perf_counter() - w0)
            flt = _faults() - f0
        c0 = time.process_time()
        simulate(P, lib, F, sup, duration=T, dt=DT, faults=faults, **kw)
        one = time.process_time() - c0
        t_np = _plain_loop(P.nstates + F.monitor.nstates, min(steps, 10_000), 2)
        us = cpu / steps * 1e6
        us_np = t_np / min(steps, 10_000) * 1e6
        blocks = sorted({c.block or sim.block for c in sim._cache.values()})
        print(f"{P.nstates + F.monitor.nstates:>6} {'/'.join(map(str, blocks)):>5} {us:>11.3f} "
              f"{wall / steps * 1e6:>7.3f} {one / steps * 1e6:>9.3f} {flt:>10d} "
              f"{us_np:>10.3f} {us_np / us:>6.1f}", flush=True)
    print("targets: <= 0.4 us/step at 80 states, <= 2 us/step at 640 (us/step cpu); "
          "one-shot = simulate() building its configurations, per step")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale-only", action="store_true", help="only the plate scaling rows")
    ap.add_argument("--sizes", type=int, nargs="+", default=[80, 200, 400, 640])
    ap.add_argument("--keep-memory", action="store_true",
                    help="then repeat the scaling rows with glibc keeping freed memory "
                    "(ftavc.simulation._alloc.keep_freed_memory, as the campaign workers do)")
    args = ap.parse_args()
    scale_rows(args.sizes)
    if args.keep_memory:
        from ftavc.simulation._alloc import keep_freed_memory

        print(f"\nsame rows with the allocator keeping freed memory "
              f"(applied: {keep_freed_memory()}):")
        scale_rows(args.sizes)
    if args.scale_only:
        return
    beam_rows()


def beam_rows() -> None:
    P = preset("m1", n_modes=20).statespace()
    F = design_beard_jones(P, ["u1", "u2"], detection_hz=100.0)
    lib = library(3, 3.0)
    sup = Supervisor(threshold=[0.42, 0.46])
    sim = Simulator(P, lib, F, sup, dt=DT)
    faults = [AdditiveFault(actuator=0, start=0.2), AdditiveFault(actuator=1, start=0.4)]
    kw = dict(disturbance=Disturbance(rms=2.0), sensor_noise=SensorNoise(0.01), seed=1)
    n = int(round(T_END / DT)) + 1
    t0 = time.perf_counter()
    r = sim.run(T_END, faults, **kw)
    cold = time.perf_counter() - t0
    warm, r = best_of(lambda: sim.run(T_END, faults, **kw), n=5)
    print(f"scenario: plant {P.nstates} states + BJ filter {F.monitor.nstates} states + static "
          f"gain + supervisor, {n - 1} steps at {1 / DT:.0f} Hz")
    print(f"  mode sequence {r.mode_sequence()}, switches at {np.round(r.switch_times, 4)}")
    us_warm = warm / (n - 1) * 1e6
    print(f"block engine (warm, cached configs) : {us_warm:8.3f} us/step  ({warm:.3f} s)")
    print(f"block engine (first run in process)  : {cold / (n - 1) * 1e6:8.3f} us/step  "
          f"({cold:.3f} s: numba cache load + 3 configurations built)")
    # same exogenous inputs for the reference loops
    nd, my, mu = len(sim.d_idx), sim.my, sim.mu
    ss = np.random.SeedSequence(1)
    s_dist, s_noise = ss.spawn(2)
    from ftavc.simulation.faults import band_limited_noise

    d = band_limited_noise(n, DT, (5.0, 500.0), 2.0, s_dist, 4, nd)
    noise = np.random.default_rng(s_noise).standard_normal((n, my)) * 0.01
    p = np.zeros((n, mu))
    p[int(round(0.2 / DT)):, 0] = 1.0
    p[int(round(0.4 / DT)):, 1] = 1.0
    W = np.ascontiguousarray(np.hstack([d, noise, p]))
    cols = tuple(range(nd + my + mu))
    with single_thread_blas():
        t_np, modes = best_of(lambda: numpy_loop(sim, W, cols, sup, n), n=1)
    us_np = t_np / (n - 1) * 1e6
    same = np.array_equal(modes, r.mode)
    print(f"per-step numpy loop (same matrices) : {us_np:8.3f} us/step  ({t_np:.3f} s)  "
          f"same modes as engine: {same}")
    cfg = sim.config(FaultMode(), 0, (1.0,) * mu, (1.0,) * my, (0.0,) * mu, cols)
    dsys = (cfg.Phi, cfg.Gam, cfg.H, cfg.J, DT)
    with single_thread_blas():
        t_dl, _ = best_of(lambda: sig.dlsim(dsys, W, t=np.arange(n) * DT), n=1)
    print(f"scipy.signal.dlsim ({cfg.Phi.shape[0]}-state LTI loop)  : "
          f"{t_dl / (n - 1) * 1e6:8.3f} us/step  (no switching, reference)")
    print(f"ratio numpy loop / engine = {us_np / us_warm:6.1f}x   (target >= 10x; engine "
          f"target <= 1 us/step: {'met' if us_warm <= 1.0 else 'NOT met'})")
    us_dl = t_dl / (n - 1) * 1e6
    print(f"ratio dlsim / engine      = {us_dl / us_warm:6.1f}x")
    print(f"machine load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; engine "
          f"scaled to the issue's unloaded dlsim reference (14 us/step): "
          f"{us_warm * 14.0 / us_dl:.3f} us/step")
    # per-sample runtime (discrete filter at 5 kHz)
    Pd = discretize(P, DT)
    Fd = design_beard_jones(Pd, ["u1", "u2"], detection_hz=100.0)
    rt = FaultTolerantRuntime(library(3, 0.02, dt=DT), Fd, Supervisor(threshold=[0.42, 0.46]))
    y = np.random.default_rng(0).standard_normal((20_000, 3)) * 0.1
    dd = np.zeros(len(rt.d_labels))
    for k in range(100):
        rt.step(y[k], dd)
    t0 = time.perf_counter()
    for k in range(y.shape[0]):
        rt.step(y[k], dd)
    t_rt = time.perf_counter() - t0
    print(f"runtime.step (40-state filter + supervisor + gain, signal guard): "
          f"{t_rt / y.shape[0] * 1e6:8.3f} us/sample")


if __name__ == "__main__":
    main()
