"""``ftavc hil plant|controller|run SCENARIO``: hardware-in-the-loop over UDP on loopback.

* ``ftavc hil plant SCENARIO --port P``: the scenario's true plant (exact ZOH at the
  control rate, its disturbance, noise and faults) at a fixed rate, serving one
  controller over UDP (``--port 0``: a free port, printed);
* ``ftavc hil controller SCENARIO --port P [--c DIR]``: the scenario's runtime (or the
  exported C loop in ``DIR``) answering the plant at ``127.0.0.1:P``;
* ``ftavc hil run SCENARIO``: both ends as two processes, then the comparison with the
  offline loop (exit 0 when it holds, 1 when it does not).

Each writes ``summary.json`` (counters, achieved rate, jitter, latency, mode sequence)
and ``hil.npz`` (per-sample records) to ``--out``. Both ends must be given the same
scenario, ``--seed`` and ``--quick`` (the plant refuses a controller of another loop).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ._common import (
    HelpFormatter,
    InputError,
    add_output_flags,
    check_int_range,
    check_number,
    report_written,
    staged_output,
)

_POLICY_HELP = ("guard replacement of a lost sensor sample by the Python runtime: 'hold' "
                "(last good value, default), 'zero', or 'deployed' (the scenario's guard); "
                "an exported C loop (--c) keeps the policy it was exported with")


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="shipped study name (ftavc study --list) or a .toml file")
    p.add_argument("--seed", type=int, default=0, help="run seed (disturbance, noise, "
                   "calibration); the same on both ends")
    p.add_argument("--quick", action="store_true", help="the scenario's --quick form "
                   "(fault times scaled); the same on both ends")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory (default results/hil-<scenario>/<end>)")


def _plant_opts(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seconds", type=float, default=5.0, help="simulated seconds (default 5)")
    p.add_argument("--rate", type=float, default=None, help="wall-clock sample rate [Hz] "
                   "(default: the control rate, real time; a lower rate slows the run down, "
                   "the samples are the same)")
    p.add_argument("--drop-every", type=int, default=0, metavar="K",
                   help="injected loss: drop every K-th sensor packet and every K-th "
                   "command (K >= 2; 0: none)")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "hil", help="hardware-in-the-loop over UDP on this machine (plant, controller, run)",
        description="Hardware-in-the-loop over UDP on 127.0.0.1: a fixed-rate simulated "
        "plant and the fault-tolerant controller exchange sensor/command packets (sequence "
        "numbers, timestamps, CRC). Late or lost commands are counted and the previous "
        "command held; lost sensor samples go through the runtime's guard. See "
        "docs/deploy.md, section 'Hardware-in-the-loop over UDP'.",
        epilog="examples:\n  ftavc hil run m2-high-order --quick --seconds 0.3\n"
        "  ftavc hil plant demo --port 47000 --seconds 5 &\n"
        "  ftavc hil controller demo --port 47000",
        formatter_class=HelpFormatter)
    hs = p.add_subparsers(dest="hil_command", metavar="END", help="which end to run")
    pp = hs.add_parser("plant", help="the simulated plant at a fixed rate (UDP server)")
    _common(pp)
    pp.add_argument("--port", type=int, required=True, help="UDP port on 127.0.0.1 "
                    "(0: any free port, printed)")
    _plant_opts(pp)
    pp.add_argument("--connect-timeout", type=float, default=60.0,
                    help="seconds to wait for the controller (default 60)")
    add_output_flags(pp)
    pp.set_defaults(func=run_plant)
    pc = hs.add_parser("controller", help="the runtime answering the plant")
    _common(pc)
    pc.add_argument("--port", type=int, required=True, help="the plant's UDP port")
    pc.add_argument("--c", type=Path, default=None, metavar="DIR",
                    help="run the exported C loop of DIR (ftavc export) instead of Python")
    pc.add_argument("--seconds", type=float, default=None,
                    help="stop after this many seconds at the latest (default: at the "
                    "plant's STOP, bounded by 3 x the plant's run + 10 s)")
    pc.add_argument("--guard-policy", choices=("hold", "zero", "deployed"), default="hold",
                    help=_POLICY_HELP)
    add_output_flags(pc)
    pc.set_defaults(func=run_controller)
    pr = hs.add_parser("run", help="both ends (two processes) and the offline comparison")
    _common(pr)
    _plant_opts(pr)
    pr.add_argument("--c", type=Path, default=None, metavar="DIR",
                    help="controller: the exported C loop of DIR")
    pr.add_argument("--guard-policy", choices=("hold", "zero", "deployed"), default="hold",
                    help=_POLICY_HELP)
    add_output_flags(pr)
    pr.set_defaults(func=run_both)
    p.set_defaults(func=lambda args: p.print_help() or 0)


# ---------------------------------------------------------------------- checks
def _check_plant_args(args) -> None:
    check_number(args.seconds, "--seconds", low=0.0, high=3600.0, low_open=True)
    if args.rate is not None:
        check_number(args.rate, "--rate", low=0.0, high=1e6, low_open=True)
    if args.drop_every != 0:
        check_int_range(args.drop_every, "--drop-every", 2, 10**9, "0 disables the loss")


def _check_common(args, port_low: int | None) -> None:
    check_int_range(args.seed, "--seed", 0, 2**63 - 1)
    if port_low is not None:
        check_int_range(args.port, "--port", port_low, 65535)
    c = getattr(args, "c", None)
    if c is not None and not c.exists():
        raise InputError(f"--c {c}: no such export directory")


def _out(args, end: str) -> Path:
    if args.out is not None:
        return args.out
    return Path("results") / f"hil-{Path(args.scenario).stem}" / end


def _runtime(dep, args):
    """The controller's runtime: the exported C loop, or the Python one (guard policy)."""
    if getattr(args, "c", None) is not None:
        from ..export import CRuntime

        rt = CRuntime(args.c)
        if (rt.my, rt.nd, rt.mu) != (dep.runtime.my, dep.runtime.nd, dep.runtime.mu) or \
                abs(rt.dt - dep.dt) > 1e-12 * dep.dt:
            raise InputError(f"--c {args.c}: the exported loop ({rt.name}) is not the loop "
                             f"of {args.scenario} (sizes or dt differ)")
        return rt, "exported C loop"
    if args.guard_policy == "deployed":
        return dep.runtime, f"Python runtime, guard policy {dep.runtime.guard.policy!r}"
    from dataclasses import replace

    from ..runtime import FaultTolerantRuntime

    g = replace(dep.guard, policy=args.guard_policy)
    rt = FaultTolerantRuntime(dep.library, dep.monitor, dep.supervisor, dt=dep.dt, guard=g)
    return rt, f"Python runtime, guard policy {args.guard_policy!r}"


def _write(args, end: str, summary: dict, arrays: dict) -> int:
    import numpy as np

    from ..studies.outputs import write_json

    staged = staged_output(_out(args, end), command=f"hil {end} {args.scenario}",
                           force=args.force)
    with staged:
        paths = [write_json(staged.path / "summary.json", summary)]
        np.savez_compressed(staged.path / "hil.npz", **arrays)
        paths.append(staged.path / "hil.npz")
        files = [staged.final_path(p) for p in paths]
    report_written(files, args.quiet)
    return 0


def _facts(dep, args, **more) -> dict:
    return {"scenario": dep.name, "seed": args.seed, "quick": bool(args.quick),
            "dt": dep.dt, "thresholds": dep.thresholds, "notes": list(dep.notes), **more}


def _plant_arrays(rec) -> dict:
    return {"y": rec.y, "u": rec.u, "hold_reason": rec.hold_reason, "mode": rec.mode,
            "late_arrival": rec.late_arrival, "target_ns": rec.target_ns,
            "sent_ns": rec.sent_ns, "rtt_ns": rec.rtt_ns}


def _ctrl_arrays(rec) -> dict:
    return {"mode": rec.mode, "u": rec.u, "stepped": rec.stepped, "lost": rec.lost,
            "oneway_ns": rec.oneway_ns, "compute_ns": rec.compute_ns}


def _print_plant(s: dict) -> None:
    c = s["counters"]
    j, r = s["period_error_us"], s["round_trip_us"]
    print(f"plant: {s['samples']} samples at {s['achieved_rate_hz']:.0f} Hz achieved "
          f"(target {s['target_rate_hz']:.0f}); held {c['held']} (late {c['cmd_late']}, "
          f"lost {c['cmd_lost']}, dropped {c['sensor_dropped']} sensor + "
          f"{c['cmd_dropped']} command); rejected {c['rejected']}")
    if j["n"]:
        print(f"  period error median {j['median']:.1f} us, p99 {j['p99']:.1f} us, max "
              f"{j['max']:.0f} us; round trip median "
              f"{(r['median'] or float('nan')):.1f} us, p99 {(r['p99'] or float('nan')):.1f} us")


# ---------------------------------------------------------------------- commands
def run_plant(args: argparse.Namespace) -> int:
    _check_plant_args(args)
    _check_common(args, 0)
    check_number(args.connect_timeout, "--connect-timeout", low=0.0, high=3600.0,
                 low_open=True)
    from ..hil import PlantEnd, PlantModel, bind_udp
    from ..studies.deploy import build_deployment

    dep = build_deployment(args.scenario, seed=args.seed, quick=args.quick)
    model = PlantModel.from_deployment(dep, args.seconds)
    sock = bind_udp(args.port)
    print(f"plant listening on 127.0.0.1:{sock.getsockname()[1]}", flush=True)
    end = PlantEnd(model, sock, rate_hz=args.rate, drop_every=args.drop_every,
                   connect_timeout=args.connect_timeout)
    try:
        rec = end.run()
    finally:
        sock.close()
    s = {**_facts(dep, args, end="plant"), "plant": rec.summary(),
         "plant_mode_sequence": _seq(rec.mode)}
    _print_plant(s["plant"])
    return _write(args, "plant", s, _plant_arrays(rec))


def _seq(mode):
    from ..hil import mode_sequence

    return mode_sequence(mode)


def run_controller(args: argparse.Namespace) -> int:
    _check_common(args, 1)
    if args.seconds is not None:
        check_number(args.seconds, "--seconds", low=0.0, high=36000.0, low_open=True)
    from ..hil import ControllerEnd, bind_udp
    from ..studies.deploy import build_deployment

    dep = build_deployment(args.scenario, seed=args.seed, quick=args.quick)
    rt, kind = _runtime(dep, args)
    sock = bind_udp(0)
    try:
        rec = ControllerEnd(rt, sock, ("127.0.0.1", args.port),
                            max_seconds=args.seconds).run()
    finally:
        sock.close()
    s = {**_facts(dep, args, end="controller", runtime=kind), "controller": rec.summary(),
         "controller_mode_sequence": _seq(rec.mode)}
    c = s["controller"]["counters"]
    print(f"controller ({kind}): {c['received']} sensor packets, {c['lost']} lost, "
          f"{c['out_of_order']} out of order, {c['rejected']} rejected; stopped by "
          f"{rec.stop_reason}; mode sequence {s['controller_mode_sequence']}")
    return _write(args, "controller", s, _ctrl_arrays(rec))


def run_both(args: argparse.Namespace) -> int:
    _check_plant_args(args)
    _check_common(args, None)
    from ..hil import PlantModel, run_loopback, summary, verify
    from ..studies.deploy import build_deployment

    dep = build_deployment(args.scenario, seed=args.seed, quick=args.quick)
    rt, kind = _runtime(dep, args)
    model = PlantModel.from_deployment(dep, args.seconds)
    run = run_loopback(model, rt, rate_hz=args.rate, drop_every=args.drop_every)
    check = verify(model, rt, run)
    ok = check["replay"]["modes_equal"] and check["replay"]["y_match"] and (
        not check["clean"] or (check["ideal"]["modes_equal"] and check["ideal"]["y_match"]))
    s = summary(run, check, **_facts(dep, args, end="both", runtime=kind), passed=bool(ok))
    _print_plant(s["plant"])
    ideal = check["ideal"]
    print(f"controller ({kind}): mode sequence {s['controller_mode_sequence']}")
    print(f"offline loop: mode sequence {ideal['offline_mode_sequence']} "
          f"({'equal' if ideal['modes_equal'] else 'differs'}; "
          f"{'no packet held or lost' if check['clean'] else 'packets held or lost'}); "
          f"replay of the held/lost samples: modes "
          f"{'equal' if check['replay']['modes_equal'] else 'DIFFER'}, max relative "
          f"y error {check['replay']['y_max_rel_err']:.1e}")
    arrays = {f"plant_{k}": v for k, v in _plant_arrays(run.plant).items()}
    arrays.update({f"controller_{k}": v for k, v in _ctrl_arrays(run.controller).items()})
    _write(args, "run", s, arrays)
    return 0 if ok else 1
