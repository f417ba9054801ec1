"""Both ends of a hardware-in-the-loop run on loopback, as two processes, and its check.

:func:`run_loopback` forks the plant end and the controller end (the plant model and
the runtime are built once, in the caller, and inherited), binds the plant to a free
port (port 0: the kernel picks one, so parallel runs never collide), waits for both
with a bounded timeout (a process still running after it is terminated) and returns
both records. :func:`verify` compares the run with the offline reference
(:mod:`ftavc.hil.offline`): the ideal loop, and the replay of the run's held/lost
samples. :func:`summary` is the JSON summary both the CLI and the tests use.
"""

from __future__ import annotations

import multiprocessing as mp
import socket
from dataclasses import dataclass

import numpy as np

from ..exceptions import FtavcError, ModelError
from .controller_end import ControllerEnd, ControllerRecord
from .offline import compare, mode_sequence, offline_run
from .plant import PlantModel
from .plant_end import HOLD_REASONS, PlantEnd, PlantRecord

__all__ = ["HilRun", "bind_udp", "run_loopback", "summary", "verify"]

LOOPBACK = "127.0.0.1"


def bind_udp(port: int = 0, host: str = LOOPBACK) -> socket.socket:
    """A UDP socket bound to ``host:port`` (0: a free port chosen by the kernel), with
    1 MiB buffers (a few thousand packets queue while a process is descheduled)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for opt in (socket.SO_RCVBUF, socket.SO_SNDBUF):
        try:
            s.setsockopt(socket.SOL_SOCKET, opt, 1 << 20)
        except OSError:  # pragma: no cover - a kernel limit
            pass
    s.bind((host, int(port)))
    return s


@dataclass
class HilRun:
    """Records of both ends of one run."""

    plant: PlantRecord
    controller: ControllerRecord


def _child(conn, fn) -> None:  # pragma: no cover - runs in the forked process
    try:
        conn.send(("ok", fn()))
    except FtavcError as exc:
        conn.send(("error", f"{exc}"))
    except BaseException as exc:  # noqa: BLE001 - reported to the parent
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        conn.close()


def run_loopback(model: PlantModel, runtime, *, rate_hz: float | None = None,
                 drop_every: int = 0, connect_timeout: float = 30.0,
                 timeout: float | None = None, sock: socket.socket | None = None,
                 **plant_kw) -> HilRun:
    """Run the plant end and the controller end as two forked processes on loopback.

    ``timeout`` (default: 3 x the run's wall time + 30 s) bounds the whole run; a
    process still alive then is terminated and :class:`ModelError` raised. ``sock``: the
    plant's bound socket (default: a free port); it is closed here. Other keywords go
    to :class:`~ftavc.hil.plant_end.PlantEnd`.
    """
    ctx = mp.get_context("fork")
    psock = bind_udp(0) if sock is None else sock
    port = psock.getsockname()[1]
    wall = model.n / (rate_hz or 1.0 / model.dt)
    limit = timeout if timeout is not None else 3.0 * wall + 30.0

    def plant_fn():
        return PlantEnd(model, psock, rate_hz=rate_hz, drop_every=drop_every,
                        connect_timeout=connect_timeout, **plant_kw).run()

    def ctrl_fn():
        csock = bind_udp(0)
        return ControllerEnd(runtime, csock, (LOOPBACK, port), hello_timeout=connect_timeout,
                             max_seconds=limit).run()

    procs, pipes = [], []
    for fn in (plant_fn, ctrl_fn):
        rx, tx = ctx.Pipe(duplex=False)
        p = ctx.Process(target=_child, args=(tx, fn), daemon=True)
        p.start()
        tx.close()
        procs.append(p)
        pipes.append(rx)
    psock.close()
    out = []
    try:
        for rx, name in zip(pipes, ("plant", "controller")):
            if not rx.poll(limit):
                raise ModelError(f"the {name} end did not finish within {limit:.0f} s")
            status, value = rx.recv()
            if status != "ok":
                raise ModelError(f"the {name} end failed: {value}")
            out.append(value)
    finally:
        for p in procs:
            p.join(timeout=5)
            if p.is_alive():
                p.terminate()
                p.join(timeout=5)
    return HilRun(out[0], out[1])


def verify(model: PlantModel, runtime, run: HilRun, rtol: float = 1e-9) -> dict:
    """The run against the ideal offline loop and against the replay of its held/lost
    samples (see :mod:`ftavc.hil.offline`)."""
    held = np.flatnonzero(run.plant.held)
    lost = np.flatnonzero(run.controller.lost)
    ideal = compare(run.plant, run.controller, offline_run(model, runtime), rtol)
    replay = compare(run.plant, run.controller,
                     offline_run(model, runtime, held=held, lost=lost), rtol)
    applied = ~run.plant.held
    consistent = bool(np.array_equal(run.plant.mode[applied], run.controller.mode[applied]))
    return {"clean": bool(held.size == 0 and lost.size == 0), "ideal": ideal,
            "replay": replay, "plant_sees_controller_modes": consistent}


def summary(run: HilRun, check: dict | None = None, **facts) -> dict:
    """JSON summary of a run: both ends' counters and timing, mode sequences, check."""
    reasons = {HOLD_REASONS[r]: int(np.sum(run.plant.hold_reason == r))
               for r in HOLD_REASONS if r}
    out = {**facts, "plant": run.plant.summary(), "controller": run.controller.summary(),
           "hold_reasons": reasons,
           "controller_mode_sequence": mode_sequence(run.controller.mode),
           "plant_mode_sequence": mode_sequence(run.plant.mode)}
    if check is not None:
        out["check"] = check
    return out
