"""Wire format of the hardware-in-the-loop link: one UDP datagram per packet.

Every packet is a fixed 48-byte little-endian header followed by ``n`` IEEE-754
doubles::

    offset  type  field
    0       u32   magic      0x46544856 (bytes 56 48 54 46 on the wire)
    4       u8    version    PROTOCOL_VERSION
    5       u8    kind       HELLO, READY, SENSOR, COMMAND, STOP
    6       u16   n          payload doubles
    8       u64   seq        sender's sequence number (SENSOR: the sample index k)
    16      u64   ack        sequence being answered (COMMAND: the SENSOR's seq)
    24      i64   t_send     sender's CLOCK_MONOTONIC at send [ns] (same clock in both
                             processes on one machine, so one-way latencies are valid)
    32      i64   t_echo     COMMAND: the answered SENSOR's t_send (round trip at the plant)
    40      i32   mode       COMMAND: the controller's fault-mode code (``FaultMode.code``)
                             in force when the command was computed; STOP: a reason code
    44      u32   crc        CRC-32 (zlib) of the whole packet with this field zero
    48      f64[n] payload   SENSOR: y (then d, when the loop uses it); COMMAND: u

A datagram that is too short, of the wrong length for its ``n``, of another magic,
version or kind, or whose CRC does not match, is *rejected*: :func:`decode` raises
:class:`PacketError` (a :class:`~ftavc.exceptions.ModelError`), which both ends count
and drop. Decoding never trusts a field before the length and the CRC are checked.
"""

from __future__ import annotations

import struct
import zlib
from typing import NamedTuple

import numpy as np

from ..exceptions import ModelError

__all__ = [
    "COMMAND",
    "HEADER",
    "HELLO",
    "KINDS",
    "MAGIC",
    "MAX_DOUBLES",
    "PROTOCOL_VERSION",
    "READY",
    "SENSOR",
    "STOP",
    "Packet",
    "PacketError",
    "decode",
    "encode",
]

MAGIC = 0x46544856
PROTOCOL_VERSION = 1
HELLO, READY, SENSOR, COMMAND, STOP = 1, 2, 3, 4, 5
KINDS = {HELLO: "hello", READY: "ready", SENSOR: "sensor", COMMAND: "command", STOP: "stop"}
HEADER = struct.Struct("<IBBHQQqqiI")
MAX_DOUBLES = 1024  # 8 KiB of payload: far below the loopback MTU of 64 KiB
_CRC_AT = HEADER.size - 4
_CRC = struct.Struct("<I")
_ZERO4 = b"\0\0\0\0"
_F8 = np.dtype("<f8")


class PacketError(ModelError):
    """A datagram that is not a valid packet (counted and dropped by the ends)."""


class Packet(NamedTuple):
    """A decoded packet (see the module docstring for the fields)."""

    kind: int
    seq: int
    ack: int
    t_send: int
    t_echo: int
    mode: int
    payload: np.ndarray


def encode(kind: int, seq: int, payload=(), *, ack: int = 0, t_send: int = 0,
           t_echo: int = 0, mode: int = 0) -> bytes:
    """One packet as bytes (header, payload doubles, CRC-32).

    Raises :class:`PacketError` for an unknown kind, a sequence number outside
    ``0 .. 2**64-1``, a mode outside int32 or a payload of more than
    :data:`MAX_DOUBLES` values.
    """
    if kind not in KINDS:
        raise PacketError(f"unknown packet kind {kind!r}")
    body = np.ascontiguousarray(payload, dtype="<f8").ravel()
    if body.size > MAX_DOUBLES:
        raise PacketError(f"payload of {body.size} doubles exceeds {MAX_DOUBLES}")
    data = body.tobytes()
    try:
        head = HEADER.pack(MAGIC, PROTOCOL_VERSION, kind, body.size, seq, ack, t_send, t_echo,
                           mode, 0)
    except struct.error as exc:
        raise PacketError(f"a header field is out of range: {exc}") from None
    crc = zlib.crc32(data, zlib.crc32(head))
    return head[:_CRC_AT] + _CRC.pack(crc) + data


def decode(data: bytes | bytearray | memoryview, expect_n: int | None = None) -> Packet:
    """Parse and check one datagram; raise :class:`PacketError` if it is not valid.

    ``expect_n`` (optional) is the payload size the receiver needs; a SENSOR or COMMAND
    of another size is rejected too.
    """
    view = memoryview(data).cast("B")
    nbytes = view.nbytes
    if nbytes < HEADER.size:
        raise PacketError(f"truncated packet: {nbytes} bytes < header {HEADER.size}")
    magic, version, kind, n, seq, ack, t_send, t_echo, mode, crc = HEADER.unpack_from(view)
    if magic != MAGIC:
        raise PacketError(f"bad magic 0x{magic:08x}")
    if nbytes != HEADER.size + 8 * n:
        raise PacketError(f"packet of {nbytes} bytes, header says {n} doubles "
                          f"({HEADER.size + 8 * n} bytes)")
    if zlib.crc32(view[HEADER.size:], zlib.crc32(_ZERO4, zlib.crc32(view[:_CRC_AT]))) != crc:
        raise PacketError("CRC mismatch (corrupted packet)")
    if version != PROTOCOL_VERSION:
        raise PacketError(f"protocol version {version}, expected {PROTOCOL_VERSION}")
    if kind not in KINDS:
        raise PacketError(f"unknown packet kind {kind}")
    if expect_n is not None and kind in (SENSOR, COMMAND) and n != expect_n:
        raise PacketError(f"{KINDS[kind]} packet with {n} values, expected {expect_n}")
    payload = np.frombuffer(view, dtype=_F8, offset=HEADER.size, count=n).copy()
    return Packet(kind, seq, ack, t_send, t_echo, mode, payload)
