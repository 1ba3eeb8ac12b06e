"""The streaming loop's transactions on the port: send a Sync Write and/or a Fast Sync Read
request in one write, do other work, then collect the reply.

The playback loop sends the same two packets every cycle (:mod:`keyrobot.dynamixel.stream_frames`)
and has work to do while the bus carries them (the next cycle's goals, telemetry), so a read is
split in two: :meth:`StreamChannel.send` leaves it open and :meth:`StreamChannel.collect` finishes
it. Bytes go through the descriptor of the SDK's ``PortHandler`` (pyserial) with one ``os.write``
per cycle; a read sleeps in ``select`` until shortly before its reply is due on the wire, then polls.
While a read is open the port is marked in use (the SDK's own ``is_using``), and every other
transaction first :meth:`settles <StreamChannel.settle>` it, so nothing is ever sent over a reply.
An OS or termios error from the port is a port that went away: it is raised as the transport's
``PortLostError`` (through ``lose``), never retried.
"""

from __future__ import annotations

import os
import select
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import dynamixel_sdk as sdk  # type: ignore[import-untyped]

from keyrobot.dynamixel.port_errors import PORT_ERRORS
from keyrobot.dynamixel.protocol import (
    BROADCAST_ID,
    Instruction,
    PacketParser,
    build_instruction,
    split_fast_blocks,
)
from keyrobot.dynamixel.stream_frames import FastReadReply, SyncWriteFrame

SUCCESS = sdk.COMM_SUCCESS
_POLL_S = 0.002  # longest single sleep in select (the packet timeout is re-checked after each)
_SPIN_S = 0.0002  # how long a read polls on either side of its reply's expected arrival


class BlockRead(NamedTuple):
    """A fast sync read: result code; ``raw``, the reply, when every servo answered in order (decode
    it with :func:`~keyrobot.dynamixel.stream_frames.block_dtype`); otherwise ``raw`` is None and
    ``answers`` holds ``{id: (ERR, data)}`` of the servos that did answer."""

    result: int
    raw: bytes | None
    answers: dict[int, tuple[int, bytes]]


class StreamChannel:
    """Split streaming transactions on one SDK ``PortHandler``.

    ``timeout_ms(nbytes, replies)`` gives a transaction's packet timeout; ``baud()`` the port's
    rate (wire time is booked at 10 bits per byte to predict when a reply is due); ``lose(what,
    error)`` returns the exception to raise when the port itself fails.
    """

    def __init__(
        self, port: Any, baud: Callable[[], int], timeout_ms: Callable[[int, int], float],
        lose: Callable[[str, BaseException], Exception] | None = None,
    ) -> None:  # fmt: skip
        self._port = port
        self._lose = lose
        self._baud = baud
        self._timeout_ms = timeout_ms
        self._write_frames: dict[tuple[int, int, tuple[int, ...]], SyncWriteFrame] = {}
        self._requests: dict[tuple[int, int, tuple[int, ...]], tuple[bytes, FastReadReply]] = {}
        self._pending: tuple[FastReadReply, float] | None = None
        self._wire_free = 0.0  # when the bytes sent so far have left the wire (monotonic s)
        self._unclean = True  # stale bytes may wait in the input buffer (start, or a failed read)
        self._fd: int | None = None  # the port's descriptor, looked up on the first send after open

    def reset(self) -> None:
        """Forget the port's descriptor and any open read (the port was opened or closed)."""
        self._fd, self._pending, self._unclean = None, None, True

    # -- packets ----------------------------------------------------------------------------------
    def write_frame(self, address: int, size: int, ids: Sequence[int]) -> SyncWriteFrame:
        """The cached Sync Write layout for (address, size, ids)."""
        key = (address, size, tuple(ids))
        frame = self._write_frames.get(key)
        if frame is None:
            frame = self._write_frames[key] = SyncWriteFrame(address, size, ids)
        return frame

    def read_request(self, address: int, length: int, ids: Sequence[int]) -> tuple[bytes, FastReadReply]:
        """The cached Fast Sync Read instruction for (address, length, ids) and its expected reply."""
        key = (address, length, tuple(ids))
        cached = self._requests.get(key)
        if cached is None:
            params = bytes((address & 0xFF, address >> 8, length & 0xFF, length >> 8)) + bytes(ids)
            packet = build_instruction(BROADCAST_ID, Instruction.FAST_SYNC_READ, params)
            cached = self._requests[key] = (packet, FastReadReply(length, ids))
        return cached

    # -- transactions -----------------------------------------------------------------------------
    @property
    def pending(self) -> bool:
        """A read was sent and not collected yet."""
        return self._pending is not None

    def send(self, packet: bytes, reply: FastReadReply | None = None) -> int:
        """Write ``packet`` (a Sync Write, a read request, or both back to back): SDK result code.

        With ``reply`` the read stays open (the port in use) until :meth:`collect`.
        """
        self.settle()
        port = self._port
        if self._fd is None:
            self._fd = _fileno(port)
        if port.is_using:
            return sdk.COMM_PORT_BUSY
        port.is_using = True
        try:
            if reply is not None and self._unclean:
                port.clearPort()  # a late reply to a failed read must not pass for this one
                self._unclean = False
            written = _write_all(port, packet, self._fd)
        except PORT_ERRORS as error:  # the adapter went away (SerialException is an OSError)
            port.is_using = False
            if self._lose is not None:
                raise self._lose("a streaming write", error) from None
            return sdk.COMM_TX_FAIL
        if written != len(packet):
            port.is_using = False
            return sdk.COMM_TX_FAIL
        if reply is None:
            self._book(len(packet))
            port.is_using = False
            return SUCCESS
        port.setPacketTimeoutMillis(self._timeout_ms(len(packet) + reply.nbytes, reply.count))
        self._pending = (reply, self._book(len(packet) + reply.nbytes))
        return SUCCESS

    def collect(self) -> BlockRead:
        """Finish the open read: the decoded block, or what the general codec could parse."""
        if self._pending is None:
            raise RuntimeError("collect() without a read sent by send()")
        reply, due = self._pending
        self._pending = None
        port = self._port
        try:
            raw = _read_until(port, reply.nbytes, due, self._fd)
        except PORT_ERRORS as error:  # the adapter went away
            self._unclean = True
            if self._lose is not None:
                raise self._lose("a streaming read", error) from None
            return BlockRead(sdk.COMM_RX_FAIL, None, {})
        finally:
            port.is_using = False
            self._wire_free = time.monotonic()
        if reply.valid(raw):
            return BlockRead(SUCCESS, raw, {})
        self._unclean = True
        return BlockRead(SUCCESS, None, _parse_fast(raw, dict.fromkeys(reply.ids, reply.size)))

    def settle(self) -> None:
        """Collect (and drop) an open read, so the bus is quiet before anything else is sent."""
        if self._pending is not None:
            self.collect()

    def hand_over(self) -> None:
        """Another transaction is about to use the port: settle, and clear the input before the next
        streaming read (a late reply to that transaction must not pass for one of ours)."""
        self.settle()
        self._unclean = True

    def _book(self, nbytes: int) -> float:
        """Book ``nbytes`` on the half-duplex wire after what is already on it; when they will have passed."""
        self._wire_free = max(time.monotonic(), self._wire_free) + nbytes * 10.0 / self._baud()
        return self._wire_free


def _parse_fast(raw: bytes, sizes: Mapping[int, int]) -> dict[int, tuple[int, bytes]]:
    """``{id: (ERR, data)}`` from a fast-read reply of unexpected shape (general codec, CRC checked)."""
    for packet in PacketParser(unstuff_status=False).feed(raw):
        if packet.is_status and packet.servo_id == BROADCAST_ID:
            payload = bytes((packet.error or 0,)) + packet.params
            return {sid: (error, data) for error, sid, data in split_fast_blocks(payload, sizes)}
    return {}


def _fileno(port: Any) -> int | None:
    """The port's file descriptor, or None (pyserial's socket:// and loop:// URLs have none)."""
    try:
        return int(port.ser.fileno())
    except (AttributeError, OSError, ValueError):
        return None


def _write_all(port: Any, packet: bytes, fd: int | None) -> int:
    """Write ``packet``; bytes written. One ``os.write`` on the port's descriptor ``fd`` when it
    takes the whole packet (pyserial's ``write`` adds a ``select`` per call, 20 us on this class of
    machine), else the rest through ``writePort``."""
    done = 0
    if fd is not None:
        try:
            done = os.write(fd, packet)
        except BlockingIOError:
            done = 0
    if done == len(packet):
        return done
    return done + port.writePort(packet[done:])


def _read_until(port: Any, count: int, due: float = 0.0, fd: int | None = None) -> bytes:
    """Read until ``count`` bytes arrived or the port's packet timeout passed.

    Sleeps in ``select`` until shortly before the reply is due (``due``, monotonic seconds: when
    its last byte leaves the wire), then polls for at most ``2 * _SPIN_S`` (waking a sleeping CPU
    costs tens of microseconds), then sleeps in ``select`` again. On a port with a file descriptor
    (pyserial opens it non-blocking) each read is one ``os.read`` of what is there; other ports
    (pyserial URLs, ``fd`` None) go through ``readPort``.
    """
    spin_from, spin_until = due - _SPIN_S, due + _SPIN_S
    buf = bytearray()
    while len(buf) < count:
        if fd is not None:
            try:
                chunk = os.read(fd, count - len(buf))
            except BlockingIOError:
                chunk = b""
        else:
            chunk = port.readPort(count - len(buf))
        if chunk:
            buf += chunk
            continue
        left_ms = port.packet_timeout - (port.getCurrentTime() - port.packet_start_time)
        if left_ms <= 0:
            break
        if fd is None:
            continue
        now = time.monotonic()
        if now < spin_from:
            select.select((fd,), (), (), min(spin_from - now, left_ms / 1000.0, _POLL_S))
        elif now >= spin_until:
            select.select((fd,), (), (), min(left_ms / 1000.0, _POLL_S))
    return bytes(buf)
