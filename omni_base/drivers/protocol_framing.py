"""Protocol v1 frame layer (docs/serial-protocol.md §2): the frame, its CRC, the stream parser.

Frame (all multi-byte fields little-endian)::

    0xA5 0x5A | version u8 | length u8 | type u8 | seq u8 | payload[length] | crc u16

The CRC is CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor), i.e.
``binascii.crc_hqx(frame[2:-2], 0xFFFF)``: it covers version, length, type, seq and payload.

:class:`FrameParser` resynchronizes after garbage, drops a partial frame after the inter-byte
timeout, counts receive errors by the spec's rules and never raises. The messages inside the
frames are :mod:`omni_base.drivers.protocol`'s, the public entry that re-exports these names.
"""

from __future__ import annotations

import binascii
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from typing import NamedTuple

SYNC = b"\xa5\x5a"
PROTOCOL_VERSION = 1  # the frame header's version byte, the same for every v1.x
INTER_BYTE_TIMEOUT_S = 0.020  # a partial frame with no byte for this long is dropped (§2)
HEADER_SIZE = 6  # sync(2) + version + length + type + seq
CRC_SIZE = 2
MAX_PAYLOAD = 64
CRC_INIT = 0xFFFF


class ProtocolError(ValueError):
    """A message cannot be encoded or a payload does not decode to its message type."""


class Frame(NamedTuple):
    """One CRC-checked frame as received."""

    msg_type: int
    seq: int
    payload: bytes


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data``."""
    return binascii.crc_hqx(data, CRC_INIT)


def encode_frame(msg_type: int, seq: int, payload: bytes = b"") -> bytes:
    """Wrap a payload in a v1 frame."""
    if len(payload) > MAX_PAYLOAD:
        raise ProtocolError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    if not 0 <= msg_type <= 0xFF:
        raise ProtocolError(f"message type {msg_type} is not a byte")
    body = struct.pack("<BBBB", PROTOCOL_VERSION, len(payload), msg_type, seq & 0xFF) + payload
    return SYNC + body + struct.pack("<H", crc16(body))


# --- receiving --------------------------------------------------------------------------------
@dataclass
class ParserStats:
    """Counters for diagnostics (frame error rate) — monotonically increasing.

    ``errors`` is the receive-error count of §2: one per rejected sync candidate (bad header or
    CRC), one per partial frame dropped by the inter-byte timeout, and one per run of bytes
    skipped while hunting for sync (bytes skipped just after a rejected candidate belong to that
    rejection and are not counted again). Type and payload-length errors are the decoder's to
    count: the parser only frames.
    """

    frames: int = 0
    crc_errors: int = 0
    bad_headers: int = 0  # wrong version or impossible length after a sync pattern
    timeouts: int = 0  # partial frames dropped after INTER_BYTE_TIMEOUT_S without a byte
    skipped_runs: int = 0  # runs of bytes skipped while hunting for sync
    discarded_bytes: int = 0  # bytes skipped while hunting for sync

    @property
    def errors(self) -> int:
        return self.crc_errors + self.bad_headers + self.timeouts + self.skipped_runs


class FrameParser:
    """Streaming frame decoder: ``feed(chunk, now_s) -> list[Frame]``.

    Never raises on any input, never returns a frame whose CRC fails. After a bad header or CRC it
    resumes the search one byte after the rejected sync pattern, so a real frame that starts inside
    garbage (or inside a corrupted frame) is still found. A partial frame that has seen no byte for
    ``inter_byte_timeout_s`` is dropped the same way (``expire``), so a truncated frame or a
    corrupted length never holds the frames behind it for long, and a final one not forever.
    """

    def __init__(
        self, max_buffer: int = 4096, inter_byte_timeout_s: float = INTER_BYTE_TIMEOUT_S
    ) -> None:
        self._buffer = bytearray()
        self._max_buffer = max(max_buffer, HEADER_SIZE + MAX_PAYLOAD + CRC_SIZE)
        self._timeout_s = inter_byte_timeout_s
        self._last_byte_s: float | None = None
        # True while skipped bytes belong to an error already counted (a rejected candidate or a
        # run already counted); a good frame ends it.
        self._in_error = False
        self.stats = ParserStats()

    @property
    def holding(self) -> int:
        """Bytes held: a partial frame (or a lone 0xA5) waiting for the rest."""
        return len(self._buffer)

    def reset(self) -> None:
        """Forget any partial frame (e.g. after reconnecting); statistics are kept."""
        self._buffer.clear()
        self._last_byte_s = None
        self._in_error = False

    def feed(self, data: bytes, now_s: float | None = None, *, expire: bool = True) -> list[Frame]:
        """Frames completed by ``data``, which arrived at ``now_s``.

        With a time, a held partial frame whose last byte is ``inter_byte_timeout_s`` or more
        older is dropped first (``expire=False`` skips that: for a receiver whose read time is
        not the bytes' arrival time, see ``expire``). Without a time there is no timeout.
        """
        return list(self.iter_feed(data, now_s, expire=expire))

    def iter_feed(
        self, data: bytes, now_s: float | None = None, *, expire: bool = True
    ) -> Iterator[Frame]:
        """``feed`` as a generator: ``stats`` at each frame counts exactly the errors before it
        in the stream (a board flags them before it answers that frame). Consume it fully."""
        if expire and now_s is not None:
            yield from self._expire(now_s)
        if data:
            if now_s is not None:
                self._last_byte_s = now_s
            self._buffer.extend(data)
            yield from self._scan(0)

    def expire(self, now_s: float) -> list[Frame]:
        """Apply the inter-byte timeout at ``now_s``: drop a stale partial frame, resume the
        search at the byte after its 0xA5, and return any frames found behind it.

        A host that polls its port calls this only after a read returned nothing: bytes it read
        together may have arrived far apart, but nothing arriving since its last read is a real
        silence of at least ``now_s`` − that read's time.
        """
        return list(self._expire(now_s))

    def _expire(self, now_s: float) -> Iterator[Frame]:
        last = self._last_byte_s
        # 1 µs of slack: times summed from float ticks land a hair short of the timeout.
        while self._buffer and last is not None and now_s - last >= self._timeout_s - 1e-6:
            if len(self._buffer) >= 2:  # a partial frame (the buffer starts at its sync)
                self.stats.timeouts += 1
                self._in_error = True
                yield from self._scan(1)
            else:  # a lone 0xA5 that was never followed by 0x5A
                self._skipped(1)
                self._buffer.clear()

    def _skipped(self, n: int) -> None:
        if n <= 0:
            return
        self.stats.discarded_bytes += n
        if not self._in_error:
            self.stats.skipped_runs += 1
            self._in_error = True

    def _scan(self, start: int) -> Iterator[Frame]:
        buf = self._buffer
        stats = self.stats
        while True:
            idx = buf.find(SYNC, start)
            if idx < 0:
                # Keep a trailing 0xA5: it may be the first half of the next sync.
                keep = 1 if len(buf) > start and buf[-1] == SYNC[0] else 0
                self._skipped(len(buf) - start - keep)
                del buf[: len(buf) - keep]
                break
            self._skipped(idx - start)
            if len(buf) - idx < HEADER_SIZE:
                del buf[:idx]
                break
            version, length = buf[idx + 2], buf[idx + 3]
            if version != PROTOCOL_VERSION or length > MAX_PAYLOAD:
                stats.bad_headers += 1
                self._in_error = True
                start = idx + 1
                continue
            end = idx + HEADER_SIZE + length + CRC_SIZE
            if len(buf) < end:
                del buf[:idx]
                break
            body = bytes(buf[idx + 2 : end - CRC_SIZE])
            received_crc = buf[end - 2] | (buf[end - 1] << 8)
            if crc16(body) != received_crc:
                stats.crc_errors += 1
                self._in_error = True
                start = idx + 1
                continue
            stats.frames += 1
            self._in_error = False
            start = end
            yield Frame(body[2], body[3], body[4:])
        if len(buf) > self._max_buffer:  # unreachable with MAX_PAYLOAD, kept as a guard
            self._skipped(len(buf))
            buf.clear()
