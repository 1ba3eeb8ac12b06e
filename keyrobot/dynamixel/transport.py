"""Transport: the official ``dynamixel-sdk`` (PortHandler, PacketHandler 2.0, group reads/writes).

Only this module and :mod:`keyrobot.dynamixel.bus` touch SDK objects; every method here returns
plain Python values: an SDK result code (``0`` = success), the status ERR byte and bytes.
Group reads are sent with the SDK's group classes but their replies are collected here, one
status packet at a time, so a missing servo is known by ID and each servo's ERR byte is kept
(the SDK's ``GroupSyncRead`` drops both). The two packets of the streaming loop (Sync Write of
one register, Fast Sync Read of one block) are encoded and checked by
:mod:`keyrobot.dynamixel.stream_frames` and go through the SDK's ``PortHandler`` (pyserial)
unchanged; the SDK's per-byte packet code cost a third of a 4 Mbps wire cycle.
"""

from __future__ import annotations

import os
import select
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import dynamixel_sdk as sdk  # type: ignore[import-untyped]
import numpy as np
from dynamixel_sdk import port_handler as sdk_port  # type: ignore[import-untyped]
from numpy.typing import NDArray

from keyrobot.dynamixel.protocol import (
    BROADCAST_ID,
    Instruction,
    PacketParser,
    build_instruction,
    split_fast_blocks,
)
from keyrobot.dynamixel.stream_frames import FastReadReply, SyncWriteFrame
from keyrobot.errors import CommError, InputError

SUCCESS = sdk.COMM_SUCCESS
RX_TIMEOUT = sdk.COMM_RX_TIMEOUT
RX_CORRUPT = sdk.COMM_RX_CORRUPT

RESULT_NAMES = {
    sdk.COMM_SUCCESS: "COMM_SUCCESS",
    sdk.COMM_PORT_BUSY: "COMM_PORT_BUSY",
    sdk.COMM_TX_FAIL: "COMM_TX_FAIL",
    sdk.COMM_RX_FAIL: "COMM_RX_FAIL",
    sdk.COMM_TX_ERROR: "COMM_TX_ERROR",
    sdk.COMM_RX_WAITING: "COMM_RX_WAITING",
    sdk.COMM_RX_TIMEOUT: "COMM_RX_TIMEOUT",
    sdk.COMM_RX_CORRUPT: "COMM_RX_CORRUPT",
    sdk.COMM_NOT_AVAILABLE: "COMM_NOT_AVAILABLE",
}
RESULT_MEANINGS = {
    sdk.COMM_PORT_BUSY: "the port is in use by another transaction",
    sdk.COMM_TX_FAIL: "could not write to the port: check the USB adapter and its permissions",
    sdk.COMM_RX_FAIL: "could not read a status packet",
    sdk.COMM_TX_ERROR: "the instruction packet was malformed (too long?)",
    sdk.COMM_RX_TIMEOUT: "no status packet: check baud rate, ID, power and cabling",
    sdk.COMM_RX_CORRUPT: "corrupted status packet: check cabling and baud rate, or two servos share an ID",
    sdk.COMM_NOT_AVAILABLE: "the instruction is not available for this protocol or ID",
}
PKT_PARAMETER0 = 8


def describe_result(result: int) -> str:
    """``"COMM_RX_TIMEOUT (no status packet: check ...)"`` for an SDK result code."""
    name = RESULT_NAMES.get(result, f"result {result}")
    meaning = RESULT_MEANINGS.get(result)
    return f"{name} ({meaning})" if meaning else name


class BlockRead(NamedTuple):
    """A fast sync read: send result; when every servo answered in order, their ERR bytes (N,) and
    data (N, length) as arrays (``answers`` empty); otherwise ``errors``/``data`` are None and
    ``answers`` holds ``{id: (ERR, data)}`` of the servos that did answer."""

    result: int
    errors: NDArray[np.uint8] | None
    data: NDArray[np.uint8] | None
    answers: dict[int, tuple[int, bytes]]


class _Port(sdk.PortHandler):
    """PortHandler whose packet timeout uses an instance latency instead of the module's 16 ms."""

    def __init__(self, name: str, latency_ms: float) -> None:
        super().__init__(name)
        self.latency_ms = latency_ms

    def setPacketTimeout(self, packet_length: int) -> None:  # SDK override
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.tx_time_per_byte * packet_length + 2.0 * self.latency_ms + 2.0


def is_pseudo_terminal(path: str) -> bool:
    """True for a pty (the emulator): no USB latency timer in the way."""
    return os.path.realpath(path).startswith("/dev/pts/")


def adapter_latency_ms(path: str) -> float | None:
    """The FTDI latency timer of a USB serial adapter [ms] from sysfs (None when not exposed)."""
    name = os.path.basename(os.path.realpath(path))
    try:
        with open(f"/sys/bus/usb-serial/devices/{name}/latency_timer") as f:
            return float(f.read().strip())
    except (OSError, ValueError):
        return None


def default_latency_ms(path: str) -> float:
    """Latency used in packet timeouts: 8 ms on a pty, the adapter's timer when sysfs has it, else 16."""
    if is_pseudo_terminal(path):
        return 8.0
    measured = adapter_latency_ms(path)
    return max(1.0, measured) if measured is not None else float(sdk_port.LATENCY_TIMER)


class Transport:
    """One serial port speaking Protocol 2.0 through the SDK.

    ``latency_ms`` replaces the SDK's LATENCY_TIMER in packet timeouts (16 ms suits an FTDI adapter
    at its default; docs/hardware.md shows how to set it to 1 ms); the default is the adapter's own
    timer read from sysfs, else 16, and 8 for a pseudo-terminal (the emulator answers within
    microseconds, the margin covers a loaded machine). ``return_delay_s`` is added per reply to group
    read timeouts.
    """

    def __init__(self, port: str, baud: int, *, latency_ms: float | None = None) -> None:
        if latency_ms is None:
            latency_ms = default_latency_ms(port)
        self.port_name = port
        self.baud = baud
        self.return_delay_s = 500e-6
        self._port = _Port(port, latency_ms)
        self._ph = sdk.PacketHandler(2.0)
        self._sync_reads: dict[tuple[int, int, tuple[int, ...]], sdk.GroupSyncRead] = {}
        self._write_frames: dict[tuple[int, int, tuple[int, ...]], SyncWriteFrame] = {}
        self._read_frames: dict[tuple[int, int, tuple[int, ...]], tuple[bytes, FastReadReply]] = {}
        self.is_open = False
        self._wire_free = 0.0  # when the streaming packets sent so far have left the wire (monotonic s)

    # -- port ---------------------------------------------------------------------------------
    def open(self) -> None:
        """Open the port at ``self.baud``; ``CommError`` when the device cannot be opened."""
        try:
            self._port.openPort()
        except Exception as error:  # pyserial raises SerialException (an OSError) or ValueError
            raise CommError(f"cannot open port '{self.port_name}': {error}") from None
        self.is_open = True
        self.set_baud(self.baud)

    def close(self) -> None:
        """Close the port (idempotent)."""
        if self.is_open:
            self._port.closePort()
            self.is_open = False

    def set_baud(self, baud: int) -> None:
        """Switch the port's baud rate [bit/s] (one of the SDK's standard rates)."""
        if self._port.getCFlagBaud(baud) <= 0:
            raise InputError(f"baud {baud} is not a rate the Dynamixel SDK supports")
        if not self._port.setBaudRate(baud):
            raise CommError(f"cannot set port '{self.port_name}' to {baud} bit/s")
        self.baud = baud

    def _timeout_ms(self, nbytes: int, replies: int) -> float:
        p = self._port
        return p.tx_time_per_byte * nbytes + 1000.0 * self.return_delay_s * replies + 2.0 * p.latency_ms + 2.0

    # -- single servo -------------------------------------------------------------------------
    def ping(self, servo_id: int) -> tuple[int, int, int, int]:
        """Ping one servo: (result, ERR, model number, firmware version)."""
        tx = [0] * 10
        tx[4], tx[5], tx[6], tx[7] = servo_id, 3, 0, Instruction.PING
        rx, result, error = self._ph.txRxPacket(self._port, tx)
        if result != SUCCESS:
            return result, 0, 0, 0
        if len(rx) < 14 or rx[5] != 7 or rx[6] != 0:  # not a ping reply: a late reply to something else
            return RX_CORRUPT, 0, 0, 0
        p = PKT_PARAMETER0
        return result, error, rx[p + 1] | (rx[p + 2] << 8), rx[p + 3]

    def broadcast_ping(self) -> tuple[int, dict[int, tuple[int, int]]]:
        """Broadcast ping: (result, {id: (model number, firmware)}); waits the SDK's full window."""
        found, result = self._ph.broadcastPing(self._port)
        return result, {int(k): (int(v[0]), int(v[1])) for k, v in found.items()}

    def read(self, servo_id: int, address: int, length: int) -> tuple[int, int, bytes]:
        """Read: (result, ERR, data). A late reply of another length (a stale packet) is ignored."""
        result = self._ph.readTx(self._port, servo_id, address, length)
        if result != SUCCESS:
            self._port.is_using = False
            return result, 0, b""
        got = self._collect([servo_id], {servo_id: length})
        if servo_id not in got:
            return RX_TIMEOUT, 0, b""
        error, data = got[servo_id]
        return SUCCESS, error, data

    def write(self, servo_id: int, address: int, data: bytes) -> tuple[int, int]:
        """Write with a status reply: (result, ERR)."""
        return self._ph.writeTxRx(self._port, servo_id, address, len(data), list(data))

    def reg_write(self, servo_id: int, address: int, data: bytes) -> tuple[int, int]:
        """Reg Write (applied on Action): (result, ERR)."""
        return self._ph.regWriteTxRx(self._port, servo_id, address, len(data), list(data))

    def action(self, servo_id: int = sdk.BROADCAST_ID) -> int:
        """Action: apply registered writes (no status reply is awaited)."""
        return self._ph.action(self._port, servo_id)

    def reboot(self, servo_id: int) -> tuple[int, int]:
        """Reboot: (result, ERR)."""
        return self._ph.reboot(self._port, servo_id)

    def factory_reset(self, servo_id: int, option: int) -> tuple[int, int]:
        """Factory reset (0xFF all, 0x01 keep ID, 0x02 keep ID and baud): (result, ERR)."""
        return self._ph.factoryReset(self._port, servo_id, option)

    def clear_multiturn(self, servo_id: int) -> tuple[int, int]:
        """Clear instruction (multi-turn position reset): (result, ERR)."""
        return self._ph.clearMultiTurn(self._port, servo_id)

    # -- groups -------------------------------------------------------------------------------
    def sync_write(self, address: int, length: int, data: Mapping[int, bytes]) -> int:
        """Sync Write the same register on several servos (no status replies): result."""
        group = sdk.GroupSyncWrite(self._port, self._ph, address, length)
        for servo_id, raw in data.items():
            group.addParam(servo_id, list(raw))
        return group.txPacket()

    def sync_write_array(self, address: int, size: int, ids: Sequence[int], raw: NDArray[np.integer]) -> int:
        """Sync Write raw values ``raw`` (N,) of a ``size``-byte register to ``ids``: result.

        Same packet as :meth:`sync_write` (tested byte for byte), encoded by a cached
        :class:`SyncWriteFrame`; a packet that needs byte stuffing takes the SDK's path.
        """
        key = (address, size, tuple(ids))
        frame = self._write_frames.get(key)
        if frame is None:
            frame = self._write_frames[key] = SyncWriteFrame(address, size, ids)
        packet = frame.encode(raw)
        if packet is None:
            values = [int(v) & ((1 << (8 * size)) - 1) for v in raw]
            return self.sync_write(
                address, size, {i: v.to_bytes(size, "little") for i, v in zip(ids, values, strict=True)}
            )
        port = self._port
        if port.is_using:
            return sdk.COMM_PORT_BUSY
        port.is_using = True
        try:
            written = _write_all(port, packet)
            self._on_wire(len(packet))
        except OSError:  # the adapter went away (pyserial's SerialException is an OSError)
            return sdk.COMM_TX_FAIL
        finally:
            port.is_using = False
        return SUCCESS if written == len(packet) else sdk.COMM_TX_FAIL

    def _on_wire(self, nbytes: int) -> float:
        """Book ``nbytes`` on the half-duplex wire after what is already on it; when they will have passed."""
        self._wire_free = max(time.monotonic(), self._wire_free) + nbytes * 10.0 / self.baud
        return self._wire_free

    def fast_sync_read_block(self, address: int, length: int, ids: Sequence[int]) -> BlockRead:
        """Fast Sync Read of ``length`` bytes at ``address`` from ``ids``, decoded with numpy.

        The instruction is built once; the reply is read in as few system calls as the port
        allows and checked (header, IDs in order, CRC) by a cached :class:`FastReadReply`. A reply
        of any other shape (a servo missing, garbage) is parsed by the general codec instead.
        """
        key = (address, length, tuple(ids))
        cached = self._read_frames.get(key)
        if cached is None:
            params = bytes((address & 0xFF, address >> 8, length & 0xFF, length >> 8)) + bytes(ids)
            packet = build_instruction(BROADCAST_ID, Instruction.FAST_SYNC_READ, params)
            cached = self._read_frames[key] = (packet, FastReadReply(length, ids))
        packet, reply = cached
        port = self._port
        if port.is_using:
            return BlockRead(sdk.COMM_PORT_BUSY, None, None, {})
        port.is_using = True
        try:
            port.clearPort()
            if _write_all(port, packet) != len(packet):
                return BlockRead(sdk.COMM_TX_FAIL, None, None, {})
            port.setPacketTimeoutMillis(self._timeout_ms(reply.nbytes, len(ids)))
            due = self._on_wire(len(packet) + reply.nbytes)
            raw = _read_until(port, reply.nbytes, due)
            self._wire_free = time.monotonic()
        except OSError:  # the adapter went away: a failed transaction, for the caller's retry and monitor
            return BlockRead(sdk.COMM_RX_FAIL, None, None, {})
        finally:
            port.is_using = False
        block = reply.decode(raw)
        if block is not None:
            return BlockRead(SUCCESS, block[0], block[1], {})
        return BlockRead(SUCCESS, None, None, _parse_fast(raw, {i: length for i in ids}))

    def bulk_write(self, items: Sequence[tuple[int, int, bytes]]) -> int:
        """Bulk Write ``[(id, address, data)]`` (different registers per servo): result."""
        group = sdk.GroupBulkWrite(self._port, self._ph)
        for servo_id, address, raw in items:
            group.addParam(servo_id, address, len(raw), list(raw))
        return group.txPacket()

    def sync_read(
        self, address: int, length: int, ids: Sequence[int], *, fast: bool = False
    ) -> tuple[int, dict[int, tuple[int, bytes]]]:
        """(Fast) Sync Read: (result of the send, {id: (ERR, data)} for every servo that answered)."""
        key = (address, length, tuple(ids))
        group = self._sync_reads.get(key)
        if group is None:
            group = sdk.GroupSyncRead(self._port, self._ph, address, length)
            for servo_id in ids:
                group.addParam(servo_id)
            self._sync_reads[key] = group
        result = group.fastSyncReadTxPacket() if fast else group.txPacket()
        if result != SUCCESS:
            self._port.is_using = False
            return result, {}
        n = len(ids)
        if fast:
            self._port.setPacketTimeoutMillis(self._timeout_ms(8 + n * (length + 4), n))
            return SUCCESS, self._collect_fast({i: length for i in ids})
        self._port.setPacketTimeoutMillis(self._timeout_ms(n * (11 + length), n))
        return SUCCESS, self._collect(ids, {i: length for i in ids})

    def bulk_read(
        self, items: Sequence[tuple[int, int, int]], *, fast: bool = False
    ) -> tuple[int, dict[int, tuple[int, bytes]]]:
        """(Fast) Bulk Read ``[(id, address, length)]``: (send result, {id: (ERR, data)})."""
        group = sdk.GroupBulkRead(self._port, self._ph)
        for servo_id, address, length in items:
            group.addParam(servo_id, address, length)
        group.makeParam()
        result = self._ph.bulkReadTx(self._port, group.param, len(group.param), fast)
        if result != SUCCESS:
            self._port.is_using = False
            return result, {}
        ids = [i for i, _, _ in items]
        sizes = [n for _, _, n in items]
        total = sum(sizes)
        if fast:
            self._port.setPacketTimeoutMillis(self._timeout_ms(8 + total + 4 * len(ids), len(ids)))
            return SUCCESS, self._collect_fast(dict(zip(ids, sizes, strict=True)))
        self._port.setPacketTimeoutMillis(self._timeout_ms(total + 11 * len(ids), len(ids)))
        return SUCCESS, self._collect(ids, dict(zip(ids, sizes, strict=True)))

    def _collect(self, ids: Sequence[int], sizes: Mapping[int, int]) -> dict[int, tuple[int, bytes]]:
        """Read status packets until every ID answered or the timeout passed.

        Reads whatever the port holds in one call and splits it with the (tested) packet parser:
        one read per burst instead of the SDK's two per packet keeps a 20-servo read cheap.
        """
        got: dict[int, tuple[int, bytes]] = {}
        wanted = set(ids)
        parser = PacketParser()
        port = self._port
        expected = sum(11 + sizes[i] for i in ids)
        received = 0
        wait = _readiness_waiter(port)
        while True:
            chunk = port.readPort(max(expected - received, 64))
            if chunk:
                received += len(chunk)
                for packet in parser.feed(chunk):
                    sid = packet.servo_id
                    size = sizes.get(sid, -1)
                    error = packet.error or 0
                    # an error status carries no data; any other length is a stale reply
                    fits = len(packet.params) == size or (error & 0x7F and not packet.params)
                    if packet.is_status and sid in wanted and sid not in got and fits:
                        got[sid] = (error, packet.params)
                if len(got) == len(wanted):
                    break
            elif port.isPacketTimeout():
                break
            else:
                wait()
        port.is_using = False
        return got

    def _collect_fast(self, sizes: Mapping[int, int]) -> dict[int, tuple[int, bytes]]:
        # Sleep until at least the data bytes could have arrived (a lower bound of the reply's
        # 8 + N (X + 4) bytes), so the SDK's busy-polling rxPacket only spins for the last few.
        _wait_for_bytes(self._port, 8 + sum(sizes.values()))
        rx, result = self._ph.rxPacket(self._port, True)
        self._port.is_using = False
        if result != SUCCESS or len(rx) < 11 or rx[4] != sdk.BROADCAST_ID:
            return {}
        blocks = split_fast_blocks(bytes(rx[PKT_PARAMETER0:]), sizes)
        return {servo_id: (error, data) for error, servo_id, data in blocks}


_POLL_S = 0.002


def _parse_fast(raw: bytes, sizes: Mapping[int, int]) -> dict[int, tuple[int, bytes]]:
    """``{id: (ERR, data)}`` from a fast-read reply of unexpected shape (general codec, CRC checked)."""
    for packet in PacketParser(unstuff_status=False).feed(raw):
        if packet.is_status and packet.servo_id == BROADCAST_ID:
            payload = bytes((packet.error or 0,)) + packet.params
            return {sid: (error, data) for error, sid, data in split_fast_blocks(payload, sizes)}
    return {}


_SPIN_S = 0.0002  # how long a read spins around the reply's expected arrival before it sleeps


def _fileno(port: Any) -> int | None:
    """The port's file descriptor, or None (pyserial's socket:// and loop:// URLs have none)."""
    try:
        return int(port.ser.fileno())
    except (AttributeError, OSError, ValueError):
        return None


def _write_all(port: Any, packet: bytes) -> int:
    """Write ``packet``; bytes written. One ``os.write`` on the port's descriptor when it takes the
    whole packet (pyserial's ``write`` adds a ``select`` per call, 20 us on this class of machine),
    else the rest through ``writePort``."""
    fd = _fileno(port)
    done = 0
    if fd is not None:
        try:
            done = os.write(fd, packet)
        except BlockingIOError:
            done = 0
    if done == len(packet):
        return done
    return done + port.writePort(packet[done:])


def _read_until(port: Any, count: int, due: float = 0.0) -> bytes:
    """Read until ``count`` bytes arrived or the port's packet timeout passed.

    Sleeps in ``select`` until shortly before the reply is due (``due``, monotonic seconds: when
    its last byte leaves the wire), then polls for at most ``2 * _SPIN_S`` (waking a sleeping CPU
    costs tens of microseconds), then sleeps in ``select`` again. On a port with a file descriptor
    (pyserial opens it non-blocking) each read is one ``os.read`` of what is there; other ports
    (pyserial URLs) go through ``readPort``.
    """
    fd = _fileno(port)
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


def _readiness_waiter(port: Any) -> Callable[[], None]:
    """Block until the port's file descriptor is readable (or 2 ms pass) instead of spinning.

    ``select`` returns as soon as a reply byte arrives, so nothing is added to the latency,
    but the host no longer burns a core for the whole wire time of a sync read. Ports
    without a file descriptor (pyserial's socket:// and loop:// URLs) keep the SDK's polling.
    """
    try:
        fd = port.ser.fileno()
    except (AttributeError, OSError, ValueError):
        return lambda: None
    return lambda: select.select((fd,), (), (), _POLL_S) and None


def _wait_for_bytes(port: Any, count: int) -> None:
    """Wait, without spinning, until ``count`` bytes are buffered on the port or its packet timeout passed."""
    try:
        serial_port = port.ser
        fd = serial_port.fileno()
    except (AttributeError, OSError, ValueError):
        return
    seconds_per_byte = 10.0 / max(port.getBaudRate(), 1)
    while not port.isPacketTimeout():
        waiting = serial_port.in_waiting
        if waiting >= count:
            return
        if waiting == 0:
            select.select((fd,), (), (), _POLL_S)
        else:
            time.sleep(min((count - waiting) * seconds_per_byte, _POLL_S))
