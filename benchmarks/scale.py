"""Designs at plate sizes (issue 18 item 4): seconds and ratios to the obvious alternative.

Plant: the ``plate4`` preset (0.5 x 0.4 x 2 mm aluminium plate, four collocated PZT pairs,
disturbance patch, strain-rate sensing), ``n`` modes -> ``2n`` states. Actuators u1, u2
monitored (four fault modes). Prints, with one BLAS thread:

* Beard-Jones filter design (:func:`ftavc.fdi.design_beard_jones`) at 100 / 200 / 400
  states, as seconds and as a ratio to one dense eigen-decomposition of the same ``A``
  (``scipy.linalg.eig``, the obvious O(n^3) unit);
* the SOF library (4 Levine-Athans controllers, :class:`ftavc.controllers.ControllerLibrary`)
  at ``--sof-sizes`` (default 100 / 200), as seconds and as a ratio to one
  ``scipy.linalg.solve_continuous_lyapunov`` of that size (one SOF iteration costs two of
  them plus the Hessian), with the iterations per controller; below each row the previous
  search (no cost-plateau stop: ``sof_options={"plateau_tol": None}``) and the
  eigen-coordinate Hessian option (``{"hessian": "eigen"}``) on the same plant in the same
  run up to ``--sof-old-max`` states (default 200), with their ratio to the default and the
  agreement of the converged costs; above that size the previous session's time of the old
  search is quoted (400 states: 1086.6 s wall / 912.8 s CPU; ~15 min, not rerun);
* with ``--sof-band-hz F`` the SOF rows instead compare the band-limited disturbance
  criterion (``disturbance_band_hz=F``: white noise through a 2nd-order Butterworth at F Hz
  into ``d``; the plate study's band is 600 Hz) with the white one (``X0 = B_d B_d^T``,
  rerun up to ``--sof-old-max`` states, above that the last session's 110.6 s at 400
  states is quoted), per mode: iterations, stop, seconds, ``max |K|``, fastest pole;
* with ``--sof-dt DT`` the SOF rows are the discrete library on the plate sampled at
  ``DT`` (the loop's 2e-4 s; a continuous static gain with ``C B != 0`` does not survive
  sampling, see docs/plate.md): the blocked triangular Stein solver against the column
  recursion and the whole solve against ``scipy.linalg.solve_discrete_lyapunov``, then
  the library (default: ``sensor_noise="auto"``, eigen-basis Hessian), the Schur-path
  Hessian and the noise-free criterion in the same run, the previous session's library
  quoted;
* the H2 library (4 controllers) at ``--h2-sizes`` (default 100 / 200), ratio to one
  ``scipy.linalg.solve_continuous_are`` of that size (the library needs five CAREs);
* the triangular Lyapunov stage at ``--sylvester-sizes`` (default 100 / 200 / 400): the
  recursive blocked solver :func:`ftavc.lti._sylvester.trlyap` against LAPACK ``dtrsyl``
  (scipy's ``trsyl``) on the same Schur factor, and the whole Schur-based solve against
  ``scipy.linalg.solve_continuous_lyapunov``, with the relative difference of the results;
* the simulation engine (plant + Beard-Jones filter + static library + supervisor, exact
  ZOH at 5 kHz) in us/step, ratio to a plain numpy per-step loop ``x <- Phi x + Gamma w``
  of the same closed-loop size.

The library rows also print the process CPU seconds (one BLAS thread, so about the
unloaded wall time on a shared machine). Run: ``python benchmarks/scale.py`` (``--quick``:
the smaller sizes only; ``--skip-sof``,
``--skip-h2``, ``--skip-bj``, ``--skip-engine``; e.g. ``--skip-bj --skip-engine --sof-sizes
100 200 400``). Times on a shared machine vary by 2x; quote them with the load.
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
#: previous session's SOF library (wall s, CPU s) where the old search is too long to rerun
OLD_SOF = {400: (1086.6, 912.8)}
#: previous session's white-criterion library with the plateau stop (wall s, CPU s, load ~2)
WHITE_SOF = {400: (110.6, 92.4)}
#: previous session's discrete SOF library at dt = 2e-4 (wall s, CPU s): complex zgees,
#: column-by-column Stein recursion, Hessian with 2 m p Stein solves and dense products
OLD_DISCRETE_SOF = {100: (23.3, 23.1), 200: (195.8, 82.0), 400: (464.9, 359.9)}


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


def lib_rows(sizes, method: str, old_max: int = 200) -> None:
    unit = "lyap" if method == "sof" else "care"
    print(f"{method.upper() + ' library (4 controllers)':28s} {'states':>6s} {'time (s)':>9s} "
          f"{unit + ' (s)':>8s} {'ratio':>7s} {'cpu (s)':>8s}  record")
    for n in sizes:
        P = plant(n)
        A = np.asarray(P.A)
        B = np.asarray(P.B)
        C = np.asarray(P.C)
        rep = 2 if n <= 200 else 1
        if method == "sof":
            t_u, _ = timed(lambda A=A, B=B: sla.solve_continuous_lyapunov(A, -B @ B.T), rep)
        else:
            t_u, _ = timed(lambda A=A, B=B, C=C: sla.solve_continuous_are(
                A, B[:, 1:], C.T @ C, np.eye(B.shape[1] - 1)), rep)
        t, cpu, lib = _library(P, method, None)
        recs = [lib.record(m) for m in lib.modes]
        info = [r.get("iterations", r.get("method", "")) for r in recs]
        if method == "sof":
            info = [f"{i} it/{r.get('function_evaluations')} ev/{r.get('time_s', 0):.1f} s"
                    + ("" if r.get("converged") else f" ({r.get('stop_reason')[:12]})")
                    for i, r in zip(info, recs)]
        else:
            info = [f"{r.get('time_s', 0):.1f} s" for r in recs]
        print(f"{'  ' + method + ' continuous':28s} {n:6d} {t:9.2f} {t_u:8.3f} "
              f"{t / t_u:7.1f} {cpu:8.2f}  {info}", flush=True)
        if method == "sof":
            sof_old_row(P, n, t, cpu, lib, old_max)


def _library(P, method: str, sof_options, **kw):
    """``(wall s, process CPU s, library)`` of one library design (warnings silenced:
    the unconverged modes are reported in the rows)."""
    import warnings

    from ftavc.controllers import ControllerLibrary

    c0 = time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t, lib = timed(lambda: ControllerLibrary(P, (0, 1), method, sof_options=sof_options,
                                                 **kw))
    return t, time.process_time() - c0, lib  # one BLAS thread: cpu ~ unloaded wall time


def sof_old_row(P, n: int, t: float, cpu: float, lib, old_max: int) -> None:
    """The previous search (no cost-plateau stop) and the eigen-Hessian option on the same
    plant, measured in the same run up to ``old_max`` states; above that the figure of the
    previous session is quoted (400 states: 1086.6 s wall / 912.8 s CPU under load, the
    u1-failed mode 2000 iterations). Prints the ratios to the default and the largest
    relative cost difference of the modes both report as converged."""
    if n > old_max:
        old = OLD_SOF.get(n)
        txt = (f"old path not run (> {old_max} states); last session {old[0]:.1f} s wall / "
               f"{old[1]:.1f} s cpu, ratio {old[0] / t:.1f} (wall) / {old[1] / cpu:.1f} (cpu)"
               if old else f"old path not run (> {old_max} states)")
        print(f"{'    old search':28s} {n:6d}  {txt}", flush=True)
        return
    for label, opts in (("old search (same run)", {"plateau_tol": None}),
                        ("eigen-Hessian option", {"hessian": "eigen"})):
        t_o, cpu_o, lib_o = _library(P, "sof", opts)
        diffs = [abs(lib.record(m)["cost"] - lib_o.record(m)["cost"]) / lib_o.record(m)["cost"]
                 for m in lib.modes
                 if lib.record(m).get("converged") and lib_o.record(m).get("converged")]
        its = [lib_o.record(m).get("iterations") for m in lib_o.modes]
        print(f"{'    ' + label:28s} {n:6d} {t_o:9.2f} {'':8s} {t_o / t:7.2f} "
              f"{cpu_o:8.2f}  ratio to the default; iterations {its}; converged costs "
              f"agree to {max(diffs, default=float('nan')):.1e}", flush=True)


def _mode_info(P, lib) -> list[str]:
    """Per mode: iterations, converged or the stop reason, seconds, ``max |K|`` and the
    plant loop's fastest pole ``max |s|`` (continuous) or margin ``1 - max |z|``."""
    info = []
    for m in lib.modes:
        r = lib.record(m)
        K = np.asarray(lib[m].D)
        ev = np.linalg.eigvals(np.asarray(P.A) + np.asarray(P.B)[:, 1:] @ K @ np.asarray(P.C))
        stop = "conv" if r.get("converged") else r.get("stop_reason", "")[:12]
        where = (f"1-|z| {1 - np.max(np.abs(ev)):.2e}" if P.isdtime(strict=True)
                 else f"{np.max(np.abs(ev)):.2e}")
        info.append(f"{m.name}: {r.get('iterations')} it {stop} {r.get('time_s', 0):.1f} s "
                    f"|K| {np.max(np.abs(K)):.3g} {where}")
    return info


def sof_band_rows(sizes, band_hz: float, white_max: int) -> None:
    """The SOF library with the band-limited criterion (``disturbance_band_hz``: white noise
    through a 2nd-order Butterworth at ``band_hz`` into ``d``) against the white criterion
    (``X0 = B_d B_d^T``) on the same plant in the same run up to ``white_max`` states (above:
    the last session's figure). Per mode: iterations, converged or the stop reason, seconds,
    ``max |K|`` and the fastest closed-loop pole ``max |s|`` of the plant's own loop."""
    print(f"{'SOF library, criterion':28s} {'states':>6s} {'time (s)':>9s} {'ratio':>7s} "
          f"{'cpu (s)':>8s}  per mode: it, stop, s, max|K|, fastest pole (1/s)")
    for n in sizes:
        P = plant(n)
        rows = [(f"band-limited {band_hz:g} Hz", {"disturbance_band_hz": band_hz})]
        if n <= white_max:
            rows.insert(0, ("white (X0 = B_d B_d^T)", {}))
        t_w = None
        for label, kw in rows:
            t, cpu, lib = _library(P, "sof", None, **kw)
            info = _mode_info(P, lib)
            t_w = t if t_w is None else t_w
            print(f"{'  ' + label:28s} {n:6d} {t:9.2f} {t / t_w:7.2f} {cpu:8.2f}  "
                  + "; ".join(info), flush=True)
        if n > white_max and n in WHITE_SOF:
            print(f"{'  white (last session)':28s} {n:6d} {WHITE_SOF[n][0]:9.2f} "
                  f"{WHITE_SOF[n][0] / t_w:7.2f} {WHITE_SOF[n][1]:8.2f}  not rerun; ratio "
                  "white / band-limited", flush=True)


def sof_discrete_rows(sizes, dt: float) -> None:
    """The discrete SOF library (the plate sampled at ``dt``, the design that runs at the
    loop's rate): the triangular Stein stage (blocked :func:`ftavc.lti._stein.stein_triangular`
    against the column recursion it reorders, on the same Schur factor) and the whole solve
    against ``scipy.linalg.solve_discrete_lyapunov``; then the library (default:
    ``sensor_noise="auto"``, eigen-basis Hessian), the Schur-path Hessian and the noise-free
    criterion (``sensor_noise=None``, Schur path) in the same run, per mode iterations, stop,
    ``max |K|`` and ``1 - max |z|`` of the plant's loop; the previous session's library
    (old solvers, noise-free) quoted."""
    from ftavc.lti import balance
    from ftavc.lti._schur_lyap import LyapunovPair, _stein
    from ftavc.lti._stein import stein_triangular
    from ftavc.models.signals import discretize

    print(f"{'discrete SOF, dt = ' + format(dt, 'g') + ' s':28s} {'states':>6s} {'time (s)':>9s} "
          f"{'ref (s)':>8s} {'ratio':>7s} {'cpu (s)':>8s}  details")
    for n in sizes:
        Pd = discretize(plant(n), dt)
        A = np.asarray(Pd.A)
        s = balance(A)
        A = A * s[None, :] / s[:, None]
        Bu = np.asarray(Pd.B)[:, 1:] / s[:, None]
        Ac = A - Bu @ (0.01 * np.eye(Bu.shape[1])) @ (np.asarray(Pd.C) * s[None, :])
        pair = LyapunovPair(Ac, True)
        W = pair.Z.conj().T @ Bu
        Cm = W @ W.conj().T
        t_blk, Y = timed(lambda T=pair.T, Cm=Cm: stein_triangular(T, Cm), 2)
        t_col, Y0 = timed(lambda T=pair.T, Cm=Cm: _stein(T, Cm), 1)
        Q = Bu @ Bu.T
        t_pair, X = timed(lambda Ac=Ac, Q=Q: LyapunovPair(Ac, True).covariance(Q), 2)
        t_sp, X0 = timed(lambda Ac=Ac, Q=Q: sla.solve_discrete_lyapunov(Ac, Q), 2)
        print(f"{'  T Y T^H - Y + C = 0':28s} {n:6d} {t_blk:9.4f} {t_col:8.4f} "
              f"{t_blk / t_col:7.2f} {'':8s}  blocked vs column recursion, rel. diff "
              f"{np.linalg.norm(Y - Y0) / np.linalg.norm(Y0):.1e}; whole solve {t_pair:.4f} s "
              f"vs scipy {t_sp:.4f} s ({t_pair / t_sp:.2f}), rel. diff "
              f"{np.linalg.norm(X - X0) / np.linalg.norm(X0):.1e}", flush=True)
        t_d = None
        for label, opts, kw in (("library (default)", None, {}),
                                ("Schur-path Hessian", {"hessian": "schur"}, {}),
                                ("noise-free criterion", None, {"sensor_noise": None})):
            t, cpu, lib = _library(Pd, "sof", opts, **kw)
            t_d = t if t_d is None else t_d
            info = _mode_info(Pd, lib)
            print(f"{'  ' + label:28s} {n:6d} {t:9.2f} {t_d:8.2f} {t / t_d:7.2f} {cpu:8.2f}  "
                  + "; ".join(info), flush=True)
        if n in OLD_DISCRETE_SOF:
            w, c = OLD_DISCRETE_SOF[n]
            print(f"{'    old solvers':28s} {n:6d} {w:9.2f} {t_d:8.2f} {w / t_d:7.2f} {c:8.2f}  "
                  "last session (zgees, column recursion, dense Hessian), not rerun", flush=True)


def sylvester_rows(sizes) -> None:
    from scipy.linalg.lapack import dtrsyl

    from ftavc.lti import balance
    from ftavc.lti._schur_lyap import LyapunovPair
    from ftavc.lti._sylvester import trlyap

    print(f"{'triangular Lyapunov stage':28s} {'states':>6s} {'trlyap':>9s} {'dtrsyl':>8s} "
          f"{'ratio':>7s}  full solve vs scipy (s), ratio, rel. diff")
    for n in sizes:
        P = plant(n)
        A = np.asarray(P.A)
        s = balance(A)
        A = A * s[None, :] / s[:, None]
        Bu = np.asarray(P.B)[:, 1:] / s[:, None]
        Ac = A - Bu @ (0.01 * np.eye(Bu.shape[1])) @ (np.asarray(P.C) * s[None, :])
        T, Z = sla.schur(Ac, output="real")
        W = Z.T @ Bu
        Cm = W @ W.T
        t_rec, Y = timed(lambda T=T, Cm=Cm: trlyap(T, Cm), 3)
        t_lap, (Y0, sc, _) = timed(lambda T=T, Cm=Cm: dtrsyl(T, T, Cm, trana="N", tranb="T"), 3)
        Q = Bu @ Bu.T
        t_pair, X = timed(lambda Ac=Ac, Q=Q: LyapunovPair(Ac, False).covariance(Q), 2)
        t_sp, X0 = timed(lambda Ac=Ac, Q=Q: sla.solve_continuous_lyapunov(Ac, -Q), 2)
        d_tri = np.linalg.norm(Y - Y0 / sc) / np.linalg.norm(Y0 / sc)
        d_full = np.linalg.norm(X - X0) / np.linalg.norm(X0)
        print(f"{'  T Y + Y T^T = C':28s} {n:6d} {t_rec:9.4f} {t_lap:8.4f} "
              f"{t_rec / t_lap:7.2f}  {t_pair:.4f} vs {t_sp:.4f}, {t_pair / t_sp:.2f}, "
              f"{d_tri:.1e} / {d_full:.1e}", flush=True)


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
    ap.add_argument("--skip-engine", action="store_true", help="skip the engine rows")
    ap.add_argument("--skip-sylvester", action="store_true",
                    help="skip the triangular Lyapunov rows")
    ap.add_argument("--sof-sizes", type=int, nargs="+", default=None, metavar="N",
                    help="state counts of the SOF library rows (default 100 200)")
    ap.add_argument("--h2-sizes", type=int, nargs="+", default=None, metavar="N",
                    help="state counts of the H2 library rows (default 100 200)")
    ap.add_argument("--sylvester-sizes", type=int, nargs="+", default=None, metavar="N",
                    help="state counts of the triangular Lyapunov rows (default 100 200 400)")
    ap.add_argument("--sof-old-max", type=int, default=200, metavar="N",
                    help="largest size at which the previous SOF search is rerun (default "
                    "200; above it the last session's time is quoted)")
    ap.add_argument("--sof-dt", type=float, default=None, metavar="DT",
                    help="discrete SOF rows: the plate sampled at DT s (the loop's 2e-4), "
                    "instead of the continuous SOF rows")
    ap.add_argument("--sof-band-hz", type=float, default=None, metavar="F",
                    help="SOF rows with the band-limited disturbance criterion at F Hz "
                    "(the plate study's band: 600) beside the white one, instead of the "
                    "default SOF rows; the white one rerun up to --sof-old-max states")
    args = ap.parse_args()
    print(f"plate4, strain-rate sensing; OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}"
          f"; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    small = args.quick
    if not args.skip_bj:
        bj_rows((100, 200) if small else (100, 200, 400))
    if not args.skip_sylvester:
        sylvester_rows(args.sylvester_sizes or ((100, 200) if small else (100, 200, 400)))
    if not args.skip_sof and args.sof_dt:
        sof_discrete_rows(args.sof_sizes or ((60,) if small else (100, 200)), args.sof_dt)
    elif not args.skip_sof and args.sof_band_hz:
        sof_band_rows(args.sof_sizes or (100, 200), args.sof_band_hz, args.sof_old_max)
    elif not args.skip_sof:
        lib_rows(args.sof_sizes or ((60,) if small else (100, 200)), "sof", args.sof_old_max)
    if not args.skip_h2:
        lib_rows(args.h2_sizes or ((60,) if small else (100, 200)), "h2")
    if not args.skip_engine:
        engine_rows((40, 100) if small else (100, 200))
    print(f"load average at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
