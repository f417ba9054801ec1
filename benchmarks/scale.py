"""Baseline of the designs at plate sizes (issue 18 item 4: measured, not yet improved).

Plant: the ``plate4`` preset (0.5 x 0.4 x 2 mm aluminium plate, four collocated PZT pairs,
disturbance patch, strain-rate sensing), ``n`` modes -> ``2n`` states. Actuators u1, u2
monitored (four fault modes). Prints, with one BLAS thread:

* Beard-Jones filter design (:func:`ftavc.fdi.design_beard_jones`) at 100 / 200 / 400
  states, as seconds and as a ratio to one dense eigen-decomposition of the same ``A``
  (``scipy.linalg.eig``, the obvious O(n^3) unit);
* the SOF library (4 Levine-Athans controllers, :class:`ftavc.controllers.ControllerLibrary`)
  at 100 / 200 states, as seconds and as a ratio to one ``scipy.linalg.solve_continuous_
  lyapunov`` of that size (the cost unit of one SOF iteration is two of them);
* the H2 library (4 controllers) at 100 / 200 states, ratio to one ``scipy.linalg.solve_
  continuous_are`` of that size;
* the simulation engine (plant + Beard-Jones filter + static library + supervisor, exact
  ZOH at 5 kHz) in us/step, ratio to a plain numpy per-step loop ``x <- Phi x + Gamma w``
  of the same closed-loop size.

Run: ``python benchmarks/scale.py`` (``--quick``: the smaller sizes only; ``--skip-sof``).
Times on a shared machine vary by 2x; quote them with the load.
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import scipy.linalg as sla  # noqa: E402

from ftavc.models import plate_preset  # noqa: E402

DT = 2e-4


def timed(fn, repeat: int = 1):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def plant(states: int):
    return plate_preset("plate4", n_modes=states // 2).statespace()


def bj_rows(sizes) -> None:
    from ftavc.fdi import design_beard_jones

    print(f"{'Beard-Jones design':28s} {'states':>6s} {'time (s)':>9s} {'eig (s)':>8s} "
          f"{'ratio':>7s}")
    for n in sizes:
        P = plant(n)
        t_eig, _ = timed(lambda P=P: sla.eig(np.asarray(P.A)), 2)
        t, F = timed(lambda P=P: design_beard_jones(P, ["u1", "u2"], detection_hz=100.0))
        print(f"{'  BJ (u1, u2), continuous':28s} {n:6d} {t:9.2f} {t_eig:8.3f} "
              f"{t / t_eig:7.1f}", flush=True)


def lib_rows(sizes, method: str) -> None:
    from ftavc.controllers import ControllerLibrary

    unit = "lyap" if method == "sof" else "care"
    print(f"{method.upper() + ' library (4 controllers)':28s} {'states':>6s} {'time (s)':>9s} "
          f"{unit + ' (s)':>8s} {'ratio':>7s}  record")
    for n in sizes:
        P = plant(n)
        A = np.asarray(P.A)
        B = np.asarray(P.B)
        C = np.asarray(P.C)
        if method == "sof":
            t_u, _ = timed(lambda A=A, B=B: sla.solve_continuous_lyapunov(A, -B @ B.T), 2)
        else:
            t_u, _ = timed(lambda A=A, B=B, C=C: sla.solve_continuous_are(
                A, B[:, 1:], C.T @ C, np.eye(B.shape[1] - 1)), 2)
        t, lib = timed(lambda P=P: ControllerLibrary(P, (0, 1), method))
        recs = [lib.record(m) for m in lib.modes]
        info = [r.get("iterations", r.get("method", "")) for r in recs]
        print(f"{'  ' + method + ' continuous':28s} {n:6d} {t:9.2f} {t_u:8.3f} "
              f"{t / t_u:7.1f}  {info}", flush=True)


def engine_rows(sizes) -> None:
    from ftavc.controllers import static_library
    from ftavc.fdi import design_beard_jones
    from ftavc.simulation import AdditiveFault, Disturbance, Simulator
    from ftavc.supervisor import Supervisor

    print(f"{'engine (plant + BJ + sup.)':28s} {'states':>6s} {'us/step':>9s} "
          f"{'numpy us':>8s} {'ratio':>7s}")
    T = 1.0
    steps = int(round(T / DT))
    for n in sizes:
        P = plant(n)
        F = design_beard_jones(P, ["u1", "u2"], detection_hz=100.0)
        lib = static_library(0.01 * np.eye(4), (0, 1), None)
        sim = Simulator(P, lib, F, Supervisor(threshold=[1e3, 1e3]), dt=DT)
        faults = [AdditiveFault(actuator=0, start=0.5)]
        kw = dict(disturbance=Disturbance(rms=1.0), seed=1)
        sim.run(0.05, faults, **kw)  # configurations and compile cache
        t, _ = timed(lambda sim=sim, faults=faults, kw=kw: sim.run(T, faults, **kw), 2)
        ncl = P.nstates + F.monitor.nstates
        rng = np.random.default_rng(0)
        Phi = rng.standard_normal((ncl, ncl)) / ncl
        Gam = rng.standard_normal((ncl, 8))
        W = rng.standard_normal((2000, 8))

        def loop(Phi=Phi, Gam=Gam, W=W, ncl=ncl):
            x = np.zeros(ncl)
            for w in W:
                x = Phi @ x + Gam @ w
            return x

        t_np, _ = timed(loop, 2)
        us, us_np = t / steps * 1e6, t_np / W.shape[0] * 1e6
        print(f"{'  5 kHz, 1 s':28s} {ncl:6d} {us:9.2f} {us_np:8.2f} {us / us_np:7.2f}",
              flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller sizes only")
    ap.add_argument("--skip-sof", action="store_true", help="skip the SOF library rows")
    ap.add_argument("--skip-h2", action="store_true", help="skip the H2 library rows")
    ap.add_argument("--skip-bj", action="store_true", help="skip the Beard-Jones rows")
    args = ap.parse_args()
    print(f"plate4, strain-rate sensing; OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}"
          f"; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    if not args.skip_bj:
        bj_rows((100, 200) if args.quick else (100, 200, 400))
    if not args.skip_sof:
        lib_rows((60,) if args.quick else (100, 200), "sof")
    if not args.skip_h2:
        lib_rows((60,) if args.quick else (100, 200), "h2")
    engine_rows((40, 100) if args.quick else (100, 200))


if __name__ == "__main__":
    main()
