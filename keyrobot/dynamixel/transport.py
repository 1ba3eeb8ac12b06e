"""Transport: the official ``dynamixel-sdk`` (PortHandler, PacketHandler 2.0, group reads/writes).

Only this module and :mod:`keyrobot.dynamixel.bus` touch SDK objects; every method here returns
plain Python values: an SDK result code (``0`` = success), the status ERR byte and bytes.
Group reads are sent with the SDK's group classes but their replies are collected here, one
status packet at a time, so a missing servo is known by ID and each servo's ERR byte is kept
(the SDK's ``GroupSyncRead`` drops both). The two packets of the streaming loop (Sync Write of
one register, Fast Sync Read of one block) go through ``self.stream``
(:mod:`keyrobot.dynamixel.stream_channel`) on the same SDK ``PortHandler``; every other
transaction here first settles a read it left open.
"""

from __future__ import annotations

import functools
import os
import select
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar

import dynamixel_sdk as sdk  # type: ignore[import-untyped]
import serial  # type: ignore[import-untyped]
from dynamixel_sdk import port_handler as sdk_port  # type: ignore[import-untyped]

from keyrobot.dynamixel.port_errors import PORT_ERRORS, open_failure, port_lost
from keyrobot.dynamixel.protocol import Instruction, PacketParser, split_fast_blocks
from keyrobot.dynamixel.stream_channel import StreamChannel
from keyrobot.errors import CommError, InputError, KeyrobotError, PortLostError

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


class _Port(sdk.PortHandler):
    """PortHandler whose packet timeout uses an instance latency instead of the module's 16 ms,
    that opens its device exclusively (``flock``, so a second opener is refused instead of both
    reading each other's replies), and changes the baud rate in place (the SDK closes and reopens
    the device, which would drop the lock for a moment)."""

    def __init__(self, name: str, latency_ms: float) -> None:
        super().__init__(name)
        self.latency_ms = latency_ms

    def setupPort(self, cflag_baud: int) -> bool:  # SDK override
        if self.is_open and self.ser is not None:
            self.ser.baudrate = self.baudrate
        else:
            self.ser = serial.Serial(
                port=self.port_name, baudrate=self.baudrate, bytesize=serial.EIGHTBITS, timeout=0,
                exclusive=True,
            )  # fmt: skip
            self.is_open = True
        self.ser.reset_input_buffer()
        self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
        return True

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


_F = TypeVar("_F", bound=Callable[..., Any])


def _guarded(method: _F) -> _F:
    """Turn an OS, termios or pyserial error from the port into ``PortLostError`` (and remember it:
    every later call on this transport fails at once with the same error, without touching the port)."""

    @functools.wraps(method)
    def call(self: Transport, *args: Any, **kwargs: Any) -> Any:
        if self.lost is not None:
            raise self.lost
        try:
            return method(self, *args, **kwargs)
        except KeyrobotError:
            raise
        except PORT_ERRORS as error:
            self._port.is_using = False
            self.stream.reset()
            self.lost = port_lost(self.port_name, method.__name__.upper(), error)
            raise self.lost from None

    return call  # type: ignore[return-value]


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
        self.is_open = False
        self.lost: PortLostError | None = None  # set once the port failed; then every call raises it
        self.stream = StreamChannel(self._port, lambda: self.baud, self._timeout_ms, self._lose)

    # -- port ---------------------------------------------------------------------------------
    def _lose(self, what: str, error: BaseException) -> PortLostError:
        """Record that the port failed during ``what`` (the stream channel reports here)."""
        self._port.is_using = False
        if self.lost is None:
            self.lost = port_lost(self.port_name, what, error)
        return self.lost

    def open(self) -> None:
        """Open the port at ``self.baud`` exclusively: ``PortBusyError`` when another program holds it,
        ``PortLostError`` (a ``CommError``) when the device cannot be opened."""
        if self._port.getCFlagBaud(self.baud) <= 0:
            raise InputError(f"baud {self.baud} is not a rate the Dynamixel SDK supports")
        self._port.baudrate = self.baud
        try:
            self._port.openPort()
        except (*PORT_ERRORS, ValueError) as error:  # pyserial: SerialException (an OSError), ValueError
            self._port.is_open = False
            raise open_failure(self.port_name, error) from None
        self.is_open = True
        self.lost = None
        self.stream.reset()

    def close(self) -> None:
        """Close the port (idempotent; never raises: a port that already failed is closed all the same)."""
        if not self.is_open:
            return
        try:
            if self.lost is None:
                self.stream.settle()
        except (CommError, *PORT_ERRORS):
            pass
        self.stream.reset()
        self.is_open = False
        try:
            self._port.closePort()
        except PORT_ERRORS:
            self._port.is_open = False

    @_guarded
    def set_baud(self, baud: int) -> None:
        """Switch the port's baud rate [bit/s] (one of the SDK's standard rates)."""
        self.stream.hand_over()  # an open read belongs to the old rate
        if self._port.getCFlagBaud(baud) <= 0:
            raise InputError(f"baud {baud} is not a rate the Dynamixel SDK supports")
        if not self._port.setBaudRate(baud):
            raise CommError(f"cannot set port '{self.port_name}' to {baud} bit/s")
        self.baud = baud

    def _timeout_ms(self, nbytes: int, replies: int) -> float:
        p = self._port
        return p.tx_time_per_byte * nbytes + 1000.0 * self.return_delay_s * replies + 2.0 * p.latency_ms + 2.0

    # -- single servo -------------------------------------------------------------------------
    @_guarded
    def ping(self, servo_id: int) -> tuple[int, int, int, int]:
        """Ping one servo: (result, ERR, model number, firmware version)."""
        self.stream.hand_over()
        tx = [0] * 10
        tx[4], tx[5], tx[6], tx[7] = servo_id, 3, 0, Instruction.PING
        rx, result, error = self._ph.txRxPacket(self._port, tx)
        if result != SUCCESS:
            return result, 0, 0, 0
        if len(rx) < 14 or rx[5] != 7 or rx[6] != 0:  # not a ping reply: a late reply to something else
            return RX_CORRUPT, 0, 0, 0
        p = PKT_PARAMETER0
        return result, error, rx[p + 1] | (rx[p + 2] << 8), rx[p + 3]

    @_guarded
    def broadcast_ping(self) -> tuple[int, dict[int, tuple[int, int]]]:
        """Broadcast ping: (result, {id: (model number, firmware)}); waits the SDK's full window."""
        self.stream.hand_over()
        found, result = self._ph.broadcastPing(self._port)
        return result, {int(k): (int(v[0]), int(v[1])) for k, v in found.items()}

    @_guarded
    def read(self, servo_id: int, address: int, length: int) -> tuple[int, int, bytes]:
        """Read: (result, ERR, data). A late reply of another length (a stale packet) is ignored."""
        self.stream.hand_over()
        result = self._ph.readTx(self._port, servo_id, address, length)
        if result != SUCCESS:
            self._port.is_using = False
            return result, 0, b""
        got = self._collect([servo_id], {servo_id: length})
        if servo_id not in got:
            return RX_TIMEOUT, 0, b""
        error, data = got[servo_id]
        return SUCCESS, error, data

    @_guarded
    def write(self, servo_id: int, address: int, data: bytes) -> tuple[int, int]:
        """Write with a status reply: (result, ERR)."""
        self.stream.hand_over()
        return self._ph.writeTxRx(self._port, servo_id, address, len(data), list(data))

    @_guarded
    def reg_write(self, servo_id: int, address: int, data: bytes) -> tuple[int, int]:
        """Reg Write (applied on Action): (result, ERR)."""
        self.stream.hand_over()
        return self._ph.regWriteTxRx(self._port, servo_id, address, len(data), list(data))

    @_guarded
    def action(self, servo_id: int = sdk.BROADCAST_ID) -> int:
        """Action: apply registered writes (no status reply is awaited)."""
        self.stream.hand_over()
        return self._ph.action(self._port, servo_id)

    @_guarded
    def reboot(self, servo_id: int) -> tuple[int, int]:
        """Reboot: (result, ERR)."""
        self.stream.hand_over()
        return self._ph.reboot(self._port, servo_id)

    @_guarded
    def factory_reset(self, servo_id: int, option: int) -> tuple[int, int]:
        """Factory reset (0xFF all, 0x01 keep ID, 0x02 keep ID and baud): (result, ERR)."""
        self.stream.hand_over()
        return self._ph.factoryReset(self._port, servo_id, option)

    @_guarded
    def clear_multiturn(self, servo_id: int) -> tuple[int, int]:
        """Clear instruction (multi-turn position reset): (result, ERR)."""
        self.stream.hand_over()
        return self._ph.clearMultiTurn(self._port, servo_id)

    # -- groups -------------------------------------------------------------------------------
    @_guarded
    def sync_write(self, address: int, length: int, data: Mapping[int, bytes]) -> int:
        """Sync Write the same register on several servos (no status replies): result."""
        self.stream.hand_over()
        group = sdk.GroupSyncWrite(self._port, self._ph, address, length)
        for servo_id, raw in data.items():
            group.addParam(servo_id, list(raw))
        return group.txPacket()

    @_guarded
    def bulk_write(self, items: Sequence[tuple[int, int, bytes]]) -> int:
        """Bulk Write ``[(id, address, data)]`` (different registers per servo): result."""
        self.stream.hand_over()
        group = sdk.GroupBulkWrite(self._port, self._ph)
        for servo_id, address, raw in items:
            group.addParam(servo_id, address, len(raw), list(raw))
        return group.txPacket()

    @_guarded
    def sync_read(
        self, address: int, length: int, ids: Sequence[int], *, fast: bool = False
    ) -> tuple[int, dict[int, tuple[int, bytes]]]:
        """(Fast) Sync Read: (result of the send, {id: (ERR, data)} for every servo that answered)."""
        self.stream.hand_over()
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

    @_guarded
    def bulk_read(
        self, items: Sequence[tuple[int, int, int]], *, fast: bool = False
    ) -> tuple[int, dict[int, tuple[int, bytes]]]:
        """(Fast) Bulk Read ``[(id, address, length)]``: (send result, {id: (ERR, data)})."""
        self.stream.hand_over()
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
