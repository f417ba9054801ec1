"""The controller end of the hardware-in-the-loop link: a runtime answering sensor packets.

:class:`ControllerEnd` says HELLO (its ``[sensors, measured disturbances, actuators]``)
to the plant until READY arrives, then, for every SENSOR packet, in sequence order:

* a packet with the next sample index ``k`` is stepped (``u = runtime.step(y, d)``) and
  answered at once with a COMMAND (``ack = k``, the mode code in force when ``u`` was
  computed, the sensor's send time echoed for the round trip);
* a **gap** (sample ``j > k`` arrives: ``k .. j-1`` were lost or are late) is filled
  first: each missing sample is stepped with a NaN sample, which the runtime's guard
  replaces (:class:`ftavc.supervisor.Guard`: the last good value with
  ``policy="hold"``, 0 with ``"zero"``; counted, and ``sensor_fault_after`` missing
  samples in a row raise the sensor-fault flag), so the runtime's sample clock (dither
  phase, debounce, dwell) stays aligned with the plant's. Those samples are not
  answered: their deadline has passed and the plant holds its previous command;
* a packet older than the next expected sample (it arrived after its gap was filled)
  is counted *out of order* and dropped; a repeated one *duplicate*.

Every command is checked finite before it is sent (a non-finite one -- which the
runtime's guard already prevents -- is replaced by 0 and counted). The end stops on the
plant's STOP, after ``idle_timeout`` seconds without a packet, or after ``max_seconds``
(bounded in every case). Undecodable datagrams are counted (``rejected``) and dropped.
"""

from __future__ import annotations

import gc
import math
import select
import socket
from dataclasses import dataclass, field

import numpy as np

from ..exceptions import ModelError
from .packets import COMMAND, HELLO, READY, SENSOR, STOP, PacketError, decode, encode
from .timing import now_ns, stats_us

__all__ = ["ControllerEnd", "ControllerRecord", "mode_code", "runtime_sizes", "safe_step"]


def mode_code(runtime) -> int:
    """Integer code of the runtime's mode in force (``FaultMode.code`` or an int)."""
    m = runtime.mode
    return int(getattr(m, "code", m))


def runtime_sizes(runtime) -> tuple[int, int, int]:
    """``(sensors, measured disturbances, actuators)`` of a runtime (Python or C)."""
    return int(runtime.my), int(getattr(runtime, "nd", 0)), int(runtime.mu)


def safe_step(runtime, payload: np.ndarray, my: int, nd: int) -> tuple[np.ndarray, int]:
    """``runtime.step(y, d)`` on a sensor payload ``[y, d]`` (float64); a non-finite
    command (never expected: the runtime guards its outputs) is replaced by 0. Returns
    ``(u, replaced)``."""
    u = np.asarray(runtime.step(payload[:my], payload[my:my + nd]) if nd
                   else runtime.step(payload[:my]))
    if math.isfinite(u @ u):  # |u| is clipped to the actuator limit: no overflow here
        return u, 0
    u = np.asarray(u, dtype=float)
    ok = np.isfinite(u)
    return np.where(ok, u, 0.0), int((~ok).sum())


@dataclass
class ControllerRecord:
    """What the controller end did, per sample and in total."""

    n: int
    stepped: np.ndarray       # (n,) bool: the runtime stepped this sample
    lost: np.ndarray          # (n,) bool: stepped with a NaN sample (packet missing)
    mode: np.ndarray          # (n,) int: mode code in force at the step (-1: not stepped)
    u: np.ndarray             # (n, mu) command computed (sent unless lost)
    oneway_ns: np.ndarray     # (n,) sensor sent -> received (NaN: none)
    compute_ns: np.ndarray    # (n,) runtime.step time
    counters: dict = field(default_factory=dict)
    stop_reason: str = ""
    guard: dict = field(default_factory=dict)

    def summary(self) -> dict:
        c = dict(self.counters)
        c["lost"] = int(self.lost.sum())
        c["not_stepped_at_end"] = int((~self.stepped).sum())
        return {"samples": self.n, "counters": c, "stop_reason": self.stop_reason,
                "guard": self.guard, "one_way_latency_us": stats_us(self.oneway_ns),
                "step_time_us": stats_us(self.compute_ns)}


class ControllerEnd:
    """Runtime answering a :class:`~ftavc.hil.plant_end.PlantEnd` (module docstring).

    Parameters
    ----------
    runtime : FaultTolerantRuntime or ftavc.export.CRuntime
        Anything with ``step(y[, d]) -> u``, ``reset()``, ``mode``, ``dt``, ``my``,
        ``mu`` (and ``nd`` when the loop measures the disturbance).
    sock : socket.socket
        A bound UDP socket.
    plant : (host, port)
        The plant end's address.
    """

    def __init__(self, runtime, sock: socket.socket, plant: tuple[str, int], *,
                 hello_timeout: float = 60.0, idle_timeout: float = 2.0,
                 max_seconds: float | None = None) -> None:
        self.rt, self.sock, self.plant = runtime, sock, tuple(plant)
        self.my, self.nd, self.mu = runtime_sizes(runtime)
        self.dt = float(runtime.dt)
        self.hello_timeout, self.idle_timeout = float(hello_timeout), float(idle_timeout)
        self.max_seconds = None if max_seconds is None else float(max_seconds)
        self._buf = bytearray(65536)
        self.sock.setblocking(False)

    def _recv(self, timeout_s: float):
        """One decoded packet from the plant, ``None`` on timeout; counts rejects."""
        if not select.select([self.sock], [], [], max(0.0, timeout_s))[0]:
            return None, 0
        try:
            nb, addr = self.sock.recvfrom_into(self._buf)
        except (BlockingIOError, InterruptedError):
            return None, 0
        t = now_ns()
        try:
            pkt = decode(memoryview(self._buf)[:nb])
        except PacketError:
            self.count["rejected"] += 1
            return False, t
        if addr != self.plant:
            self.count["foreign"] += 1
            return False, t
        return pkt, t

    def _handshake(self) -> tuple[int, float]:
        end = now_ns() + int(self.hello_timeout * 1e9)
        hello = encode(HELLO, 0, [self.my, self.nd, self.mu, self.dt], t_send=now_ns())
        while now_ns() < end:
            try:
                self.sock.sendto(hello, self.plant)
                pkt, _ = self._recv(0.02)
            except ConnectionRefusedError:  # the plant is not up yet (ICMP port unreachable)
                pkt = None
                select.select([], [], [], 0.02)
            if not pkt:
                continue
            if pkt.kind == STOP:
                raise ModelError("the plant refused the controller (its signal sizes differ)")
            if pkt.kind == READY and pkt.payload.size >= 6:
                n, dt, rate, my, nd, mu = pkt.payload[:6]
                if [int(my), int(nd), int(mu)] != [self.my, self.nd, self.mu]:
                    raise ModelError("the plant's signal sizes differ from the controller's")
                return int(n), float(rate)
        raise ModelError(f"no plant answered HELLO at {self.plant[0]}:{self.plant[1]} within "
                         f"{self.hello_timeout:g} s")

    def _step(self, k: int, payload: np.ndarray) -> np.ndarray:
        t0 = now_ns()
        code = mode_code(self.rt)
        u, bad = safe_step(self.rt, payload, self.my, self.nd)
        self._compute[k] = now_ns() - t0
        self.count["nonfinite_u_replaced"] += bad
        self._mode[k], self._u[k], self._stepped[k] = code, u, True
        return u

    def _sensor(self, pkt, t: int) -> None:
        c, k, j = self.count, self._next, pkt.seq
        if j >= self.n or pkt.payload.size != self.my + self.nd:
            c["invalid"] += 1
            return
        if j < k:
            c["duplicate" if self._got[j] else "out_of_order"] += 1
            return
        self._got[j] = True
        for i in range(k, j):  # the gap: guard-held samples, not answered
            self._lost[i] = True
            self._step(i, self._nan)
        c["received"] += 1
        self._oneway[j] = t - pkt.t_send
        u = self._step(j, pkt.payload)
        self._seq += 1
        try:
            self.sock.sendto(encode(COMMAND, self._seq, u, ack=j, t_send=now_ns(),
                                    t_echo=pkt.t_send, mode=int(self._mode[j])), self.plant)
            c["cmd_sent"] += 1
        except OSError:  # e.g. ENOBUFS, or the plant gone: the plant holds
            c["send_errors"] += 1
        self._next = j + 1

    def _loop(self, rate: float) -> str:
        limit = self.max_seconds if self.max_seconds is not None else \
            3.0 * self.n / rate + 10.0
        end = now_ns() + int(limit * 1e9)
        while True:
            left = (end - now_ns()) / 1e9
            if left <= 0:
                return "max_seconds"
            pkt, t = self._recv(min(self.idle_timeout, left))
            if pkt is None:
                if (end - now_ns()) / 1e9 <= 0:
                    return "max_seconds"
                return "idle_timeout"
            if pkt is False:
                continue
            if pkt.kind == STOP:
                return "stop"
            if pkt.kind == SENSOR:
                self._sensor(pkt, t)
            elif pkt.kind != READY:
                self.count["unexpected"] += 1

    def run(self) -> ControllerRecord:
        """Handshake, answer sensors until STOP (bounded); returns the record."""
        self.count = {k: 0 for k in ("received", "cmd_sent", "out_of_order", "duplicate",
                                     "invalid", "rejected", "foreign", "unexpected",
                                     "nonfinite_u_replaced", "send_errors")}
        self.rt.reset()
        safe_step(self.rt, np.zeros(self.my + self.nd), self.my, self.nd)  # compile, warm
        self.rt.reset()
        self.n, rate = self._handshake()
        n = self.n
        self._next, self._seq = 0, 0
        self._nan = np.full(self.my + self.nd, np.nan)
        self._got = np.zeros(n, dtype=bool)
        self._stepped = np.zeros(n, dtype=bool)
        self._lost = np.zeros(n, dtype=bool)
        self._mode = np.full(n, -1, dtype=np.int64)
        self._u = np.zeros((n, self.mu))
        self._oneway = np.full(n, np.nan)
        self._compute = np.full(n, np.nan)
        gc_was = gc.isenabled()
        gc.disable()
        try:
            reason = self._loop(rate)
        finally:
            if gc_was:
                gc.enable()
        return ControllerRecord(n=n, stepped=self._stepped, lost=self._lost, mode=self._mode,
                                u=self._u, oneway_ns=self._oneway, compute_ns=self._compute,
                                counters=dict(self.count), stop_reason=reason,
                                guard=_guard_facts(self.rt))


def _guard_facts(rt) -> dict:
    out: dict = {}
    for name in ("nonfinite_count", "n_switches"):
        v = getattr(rt, name, None)
        if v is not None:
            out[name] = int(v)
    sf = getattr(rt, "sensor_fault", None)
    if sf is not None:
        out["sensor_fault"] = [bool(v) for v in np.asarray(sf)]
    g = getattr(rt, "guard", None)
    if g is not None and hasattr(g, "policy"):
        out["policy"] = g.policy
    return out
