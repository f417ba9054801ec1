"""The plant end of the hardware-in-the-loop link: a fixed-rate simulated plant on UDP.

:class:`PlantEnd` waits for a controller's HELLO, answers READY (run length, period,
signal sizes), then for every sample ``k = 0 .. n-1``:

1. waits for the sample's deadline ``t_k = t_0 + k T`` (:func:`~.timing.wait_until`:
   sleep, then busy-poll the last ``spin_ns``), draining late packets meanwhile;
2. sends the SENSOR packet ``k`` (``y_k``, and ``d_k`` when the loop measures the
   disturbance) -- or drops it (``drop_every``: injected loss);
3. waits (in ``select``: woken by the arrival) for the COMMAND answering ``k`` until the
   next deadline
   ``max(t_{k+1}, s_k + T)`` (``s_k``: the actual send time; lock-step, so a slow
   controller shows as *late* commands, never as a shifted loop);
4. applies the command (finite, right size, answering ``k``) over the sample, or --
   when it is late, lost, dropped or invalid -- **holds the previous command** (never a
   NaN to the plant), and steps the plant (:class:`~.plant.PlantModel`).

Nothing stops the schedule: a plant that falls behind sends the next samples at once
until it catches up (so the simulated time is never stretched); if it falls more than
``max_behind`` behind, the schedule is re-anchored (counted as ``rebases``). After the
last sample it sends STOP and drains for ``drain_s`` to count late arrivals. Every wait
is bounded (``connect_timeout`` for the HELLO), so the end always stops by itself.

Counters (:meth:`PlantRecord.summary`): sensors sent / dropped, commands accepted, late
(arrived after their deadline), lost (never arrived), dropped (injected), invalid
(non-finite, wrong sample), duplicate, out of order (a lower controller sequence
number after a higher one), rejected (undecodable: corrupt, truncated, foreign
protocol), achieved rate, period jitter, lateness and round-trip latency.
"""

from __future__ import annotations

import gc
import select
import socket
from dataclasses import dataclass, field

import numpy as np

from ..exceptions import ModelError
from .packets import COMMAND, HELLO, READY, SENSOR, STOP, PacketError, decode, encode
from .plant import PlantModel
from .timing import DEFAULT_SPIN_NS, now_ns, stats_us, wait_until

__all__ = ["HOLD_REASONS", "PlantEnd", "PlantRecord", "STOP_DONE", "STOP_MISMATCH"]

STOP_DONE, STOP_MISMATCH = 0, 1
#: why a sample held the previous command (``PlantRecord.hold_reason``)
HOLD_REASONS = {0: "applied", 1: "sensor not sent", 2: "command dropped", 3: "invalid command",
                4: "missed deadline"}


@dataclass
class PlantRecord:
    """What the plant end saw, per sample and in total."""

    n: int
    dt: float
    period_ns: int
    drop_every: int
    y: np.ndarray            # (n, my + nd) sensor payload of every sample
    u: np.ndarray            # (n, mu) command applied (held ones repeated)
    hold_reason: np.ndarray  # (n,) int, HOLD_REASONS
    late_arrival: np.ndarray  # (n,) bool: the command came after its deadline
    mode: np.ndarray         # (n,) int: controller mode code of the applied command, -1 held
    target_ns: np.ndarray    # (n,) scheduled send time
    sent_ns: np.ndarray      # (n,) actual send time
    rtt_ns: np.ndarray       # (n,) sensor sent -> command received (NaN: none)
    counters: dict = field(default_factory=dict)
    feedthrough: bool = False

    @property
    def held(self) -> np.ndarray:
        return self.hold_reason != 0

    def summary(self) -> dict:
        """Counters, achieved rate and timing statistics (JSON-ready)."""
        c = dict(self.counters)
        missed = self.hold_reason == 4
        c["held"] = int(self.held.sum())
        c["missed_deadline"] = int(missed.sum())
        c["cmd_late"] = int(self.late_arrival.sum())
        c["cmd_lost"] = int((missed & ~self.late_arrival).sum())
        span = float(self.sent_ns[-1] - self.sent_ns[0])
        rate = (self.n - 1) / (span / 1e9) if span > 0 else float("nan")
        period_err = np.abs(np.diff(self.sent_ns.astype(float)) - self.period_ns)
        return {"samples": self.n, "dt": self.dt, "target_rate_hz": 1e9 / self.period_ns,
                "achieved_rate_hz": rate, "drop_every": self.drop_every,
                "feedthrough_uses_held_command": self.feedthrough, "counters": c,
                "period_error_us": stats_us(period_err),
                "lateness_us": stats_us((self.sent_ns - self.target_ns).astype(float)),
                "round_trip_us": stats_us(self.rtt_ns)}


class PlantEnd:
    """Fixed-rate simulated plant serving one controller over UDP (module docstring).

    Parameters
    ----------
    model : PlantModel
    sock : socket.socket
        A bound UDP socket (``127.0.0.1``, any port); the controller sends HELLO to it.
    rate_hz : float, optional
        Wall-clock sample rate (default ``1 / model.dt``: real time). Another rate
        scales time; the samples (and so the results) are the same.
    drop_every : int
        Injected loss: ``k % K == K - 1`` sensor packets are not sent and the commands
        answering ``k % K == (K - 1) // 2`` are discarded on arrival (0: none; K >= 2).
    connect_timeout : float
        Seconds to wait for the controller's HELLO.
    """

    def __init__(self, model: PlantModel, sock: socket.socket, *, rate_hz: float | None = None,
                 drop_every: int = 0, connect_timeout: float = 60.0,
                 spin_ns: int = DEFAULT_SPIN_NS, drain_s: float = 0.05,
                 max_behind_s: float = 0.02) -> None:
        rate = 1.0 / model.dt if rate_hz is None else float(rate_hz)
        if not (np.isfinite(rate) and 0 < rate <= 1e6):
            raise ModelError(f"rate_hz must be in (0, 1e6], got {rate_hz!r}")
        if drop_every != 0 and drop_every < 2:
            raise ModelError(f"drop_every must be 0 (no loss) or >= 2, got {drop_every}")
        self.model, self.sock = model, sock
        self.period = int(round(1e9 / rate))
        self.drop_every = int(drop_every)
        self.connect_timeout = float(connect_timeout)
        self.spin_ns, self.drain_ns = int(spin_ns), int(drain_s * 1e9)
        self.max_behind = max(int(max_behind_s * 1e9), 50 * self.period)
        self.sock.setblocking(False)
        self._buf = bytearray(65536)
        self.peer = None

    # ------------------------------------------------------------------ packets
    def _send(self, kind: int, seq: int, payload=(), mode: int = 0) -> int:
        t = now_ns()
        self.sock.sendto(encode(kind, seq, payload, t_send=t, mode=mode), self.peer)
        return t

    def _ready(self) -> None:
        m = self.model
        self._send(READY, 0, [m.n, m.dt, 1e9 / self.period, m.my, m.nd, m.mu])

    def _handshake(self) -> None:
        """Wait (bounded) for HELLO ``[my, nd, mu]``; answer READY or refuse."""
        m = self.model
        end = now_ns() + int(self.connect_timeout * 1e9)
        while True:
            if not wait_until(end, self.sock, self._readable, spin_ns=0):
                raise ModelError(f"no controller said HELLO within {self.connect_timeout:g} s")
            try:
                nb, addr = self.sock.recvfrom_into(self._buf)
                pkt = decode(memoryview(self._buf)[:nb])
            except (BlockingIOError, PacketError):
                continue
            if pkt.kind != HELLO:
                continue
            self.peer = addr
            want = [m.my, m.nd, m.mu]
            got = [int(v) for v in pkt.payload[:3]] if pkt.payload.size >= 4 else []
            if got != want or abs(pkt.payload[3] - m.dt) > 1e-12 * m.dt:
                self._send(STOP, 0, mode=STOP_MISMATCH)
                raise ModelError(
                    f"the controller's loop ([sensors, measured disturbances, actuators] = "
                    f"{got}, dt = {pkt.payload[3] if got else '?'}) is not the plant's "
                    f"({want}, dt = {m.dt}): same scenario, --seed and --quick on both ends?")
            self._ready()
            return

    def _readable(self) -> bool:
        return bool(select.select([self.sock], [], [], 0)[0])

    def _drain(self) -> bool:
        """Read every pending datagram; True when the command for the open sample came."""
        while True:
            try:
                nb, addr = self.sock.recvfrom_into(self._buf)
            except (BlockingIOError, InterruptedError):
                return self._cmd is not None
            self._handle(memoryview(self._buf)[:nb], addr, now_ns())
            if self._cmd is not None:
                return True

    def _drop_cmd(self, k: int) -> bool:
        K = self.drop_every
        return bool(K) and k % K == (K - 1) // 2

    def _handle(self, data: memoryview, addr, t: int) -> None:
        c = self.count
        try:
            pkt = decode(data, expect_n=self.model.mu)
        except PacketError:
            c["rejected"] += 1
            return
        if addr != self.peer:
            c["foreign"] += 1
            return
        if pkt.kind == HELLO:  # our READY was lost
            self._ready()
            return
        if pkt.kind != COMMAND:
            c["unexpected"] += 1
            return
        if pkt.seq < self._cmd_seq:
            c["cmd_out_of_order"] += 1
        self._cmd_seq = max(self._cmd_seq, pkt.seq)
        j = pkt.ack
        if j >= self.model.n or j > self._k or (j == self._k and not self._open):
            c["cmd_invalid"] += 1
            return
        if self._answered[j]:
            c["cmd_duplicate"] += 1
            return
        self._answered[j] = True
        if j < self._k or not self._open:
            self._late[j] = True
            return
        if self._drop_cmd(j):  # injected loss: as if it never came (held at the deadline)
            return
        if not np.all(np.isfinite(pkt.payload)):
            self._reason[j] = 3
            c["cmd_invalid"] += 1
            return
        c["cmd_accepted"] += 1
        self._rtt[j] = t - self._sent[j]
        self._mode[j] = pkt.mode
        self._cmd = pkt

    # ------------------------------------------------------------------ run
    def _records(self) -> None:
        m = self.model
        n = m.n
        self.count = {k: 0 for k in ("sensor_sent", "sensor_dropped", "cmd_accepted",
                                     "cmd_dropped", "cmd_invalid", "cmd_duplicate",
                                     "cmd_out_of_order", "rejected", "foreign", "unexpected",
                                     "rebases", "send_errors")}
        self._y = np.zeros((n, m.payload_size))
        self._u = np.zeros((n, m.mu))
        self._reason = np.zeros(n, dtype=np.int64)
        self._late = np.zeros(n, dtype=bool)
        self._answered = np.zeros(n, dtype=bool)
        self._mode = np.full(n, -1, dtype=np.int64)
        self._target = np.zeros(n, dtype=np.int64)
        self._sent = np.zeros(n, dtype=np.int64)
        self._rtt = np.full(n, np.nan)
        self._k, self._open, self._cmd, self._cmd_seq = -1, False, None, 0

    def _sample(self, k: int, t0: int) -> int:
        """Send sample ``k``, wait for its command, step the plant; returns ``t0``."""
        m, P, K = self.model, self.period, self.drop_every
        target = t0 + k * P
        self._k, self._open, self._cmd = k, False, None
        wait_until(target, self.sock, self._drain, self.spin_ns)
        late = now_ns() - target
        if late > self.max_behind:  # re-anchor instead of a long catch-up burst
            t0 += late
            target += late
            self.count["rebases"] += 1
        y = m.output(k)
        self._y[k] = y
        self._target[k] = target
        if K and k % K == K - 1:
            self._sent[k] = now_ns()
            self._reason[k] = 1
            self.count["sensor_dropped"] += 1
        else:
            try:
                self._sent[k] = self._send(SENSOR, k, y)
                self.count["sensor_sent"] += 1
            except OSError:  # e.g. ENOBUFS: the sample is lost on the way
                self._sent[k] = now_ns()
                self._reason[k] = 1
                self.count["send_errors"] += 1
        self._open = True
        deadline = max(t0 + (k + 1) * P, int(self._sent[k]) + P)
        got = wait_until(deadline, self.sock, self._drain, 0)  # select wakes on arrival
        self._open = False
        if got:
            u = self._cmd.payload
        else:
            u = self._u[k - 1] if k else np.zeros(m.mu)
            if self._reason[k] == 0:
                self._reason[k] = 2 if self._drop_cmd(k) else 4
                self.count["cmd_dropped"] += int(self._reason[k] == 2)
        self._u[k] = u
        m.advance(k, self._u[k])
        return t0

    def run(self) -> PlantRecord:
        """Handshake, ``n`` samples, STOP, drain; returns the :class:`PlantRecord`."""
        self.model.reset()
        self._records()
        self._handshake()
        t0 = now_ns() + 5 * self.period + 2_000_000
        gc_was = gc.isenabled()
        gc.disable()
        try:
            for k in range(self.model.n):
                t0 = self._sample(k, t0)
        finally:
            if gc_was:
                gc.enable()
        self._k, self._open = self.model.n, False
        for _ in range(3):
            self._send(STOP, self.model.n, mode=STOP_DONE)
        wait_until(now_ns() + self.drain_ns, self.sock, self._drain, 0)
        return PlantRecord(
            n=self.model.n, dt=self.model.dt, period_ns=self.period,
            drop_every=self.drop_every, y=self._y, u=self._u, hold_reason=self._reason,
            late_arrival=self._late & (self._reason == 4), mode=self._mode,
            target_ns=self._target, sent_ns=self._sent, rtt_ns=self._rtt,
            counters=dict(self.count), feedthrough=self.model.feedthrough)
