"""Dynamixel Protocol 2.0 packets: CRC, byte stuffing, build and parse (pure, no I/O).

This module is the emulator's wire codec and the tests' reference; the bus uses the official
SDK for its packets except the two of the streaming loop (:mod:`keyrobot.dynamixel.stream_frames`). Layout (see the ROBOTIS e-manual, Protocol 2.0)::

    FF FF FD 00 | ID | LEN_L LEN_H | INST | params... | CRC_L CRC_H      LEN = len(stuffed params) + 3
    status packets: INST = 0x55, the first parameter is the ERR byte.

Byte stuffing: wherever ``FF FF FD`` occurs in INST+params an extra ``FD`` follows; LEN and CRC
are computed over the stuffed bytes.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import IntEnum

from fastcrc.crc16 import umts as _umts

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
MAX_ID = 252
STATUS = 0x55
ALERT_BIT = 0x80
MAX_PACKET_LENGTH = 1024


class Instruction(IntEnum):
    """Protocol 2.0 instruction codes."""

    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    FACTORY_RESET = 0x06
    REBOOT = 0x08
    CLEAR = 0x10
    SYNC_READ = 0x82
    SYNC_WRITE = 0x83
    FAST_SYNC_READ = 0x8A
    BULK_READ = 0x92
    BULK_WRITE = 0x93
    FAST_BULK_READ = 0x9A


class ErrorNumber(IntEnum):
    """The low 7 bits of a status packet's ERR byte."""

    NONE = 0
    RESULT_FAIL = 1
    INSTRUCTION = 2
    CRC = 3
    DATA_RANGE = 4
    DATA_LENGTH = 5
    DATA_LIMIT = 6
    ACCESS = 7


ERROR_MEANINGS: dict[int, str] = {
    0: "no error",
    1: "result fail: the servo could not process the instruction",
    2: "instruction error: undefined instruction, or Action without Reg Write",
    3: "CRC error: the servo saw a corrupted packet",
    4: "data range error: the value is outside the register's range",
    5: "data length error: too few bytes for the register",
    6: "data limit error: the value exceeds a configured limit",
    7: "access error: read-only register, or EEPROM written while torque is on",
}


def _make_crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


CRC_TABLE = _make_crc_table()


def crc16_reference(data: bytes | bytearray, crc: int = 0) -> int:
    """CRC-16/BUYPASS (poly 0x8005, init 0, no reflection) of ``data``, continuing from ``crc``:
    the table-driven loop of the Protocol 2.0 specification, kept as the reference for tests."""
    table = CRC_TABLE
    for byte in data:
        crc = ((crc << 8) ^ table[((crc >> 8) ^ byte) & 0xFF]) & 0xFFFF
    return crc


def crc16(data: bytes | bytearray | memoryview, crc: int = 0) -> int:
    """CRC-16/BUYPASS of ``data``, continuing from ``crc`` (fastcrc's compiled ``umts``: the same
    algorithm, 100x faster than the Python loop, which costs 9 us per 20-servo reply)."""
    return _umts(data, crc)


def stuff(body: bytes | bytearray) -> bytes:
    """Insert an ``FD`` after every ``FF FF FD`` in INST+params (the part LEN counts, minus CRC)."""
    if b"\xff\xff\xfd" not in body:
        return bytes(body)
    out = bytearray()
    for byte in body:
        out.append(byte)
        if byte == 0xFD and len(out) >= 3 and out[-2] == 0xFF and out[-3] == 0xFF:
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes | bytearray) -> bytes:
    """Remove the ``FD`` that follows every ``FF FF FD`` (inverse of :func:`stuff`)."""
    if b"\xff\xff\xfd" not in body:
        return bytes(body)
    out = bytearray()
    i = 0
    n = len(body)
    while i < n:
        byte = body[i]
        out.append(byte)
        stuffed = byte == 0xFD and len(out) >= 3 and out[-2] == 0xFF and out[-3] == 0xFF
        if stuffed and i + 1 < n and body[i + 1] == 0xFD:
            i += 1  # skip the stuffed byte
        i += 1
    return bytes(out)


def _frame(servo_id: int, body: bytes) -> bytes:
    stuffed = stuff(body)
    length = len(stuffed) + 2
    head = HEADER + bytes((servo_id, length & 0xFF, length >> 8))
    packet = head + stuffed
    crc = crc16(packet)
    return packet + bytes((crc & 0xFF, crc >> 8))


def build_instruction(servo_id: int, instruction: int, params: bytes = b"") -> bytes:
    """An instruction packet, stuffed, with CRC."""
    return _frame(servo_id, bytes((instruction,)) + bytes(params))


def build_status(servo_id: int, error: int, params: bytes = b"") -> bytes:
    """A status packet (INST 0x55, ERR byte first), stuffed, with CRC."""
    return _frame(servo_id, bytes((STATUS, error)) + bytes(params))


def build_fast_status(blocks: list[tuple[int, int, bytes]]) -> bytes:
    """The single reply to a fast sync/bulk read: per servo ``(error, id, data)``; not stuffed.

    Layout: ``FF FF FD 00 FE LEN_L LEN_H 55 | ERR ID data CRC | ERR ID data CRC | ...``. Each block's
    CRC is the running CRC of the whole packet up to that block's data, so the last block's CRC is
    the packet CRC the SDK checks.
    """
    length = 1 + sum(len(data) + 4 for _, _, data in blocks)
    packet = bytearray(HEADER + bytes((BROADCAST_ID, length & 0xFF, length >> 8, STATUS)))
    crc = crc16(packet)
    for error, servo_id, data in blocks:
        block = bytes((error, servo_id)) + bytes(data)
        crc = crc16(block, crc)
        tail = bytes((crc & 0xFF, crc >> 8))
        packet += block + tail
        crc = crc16(tail, crc)  # the running CRC covers the earlier blocks' CRC bytes too
    return bytes(packet)


@dataclass(frozen=True)
class Packet:
    """One parsed packet. For status packets ``error`` is the ERR byte and ``params`` follow it."""

    servo_id: int
    instruction: int
    params: bytes
    error: int | None = None

    @property
    def is_status(self) -> bool:
        """True for a status (reply) packet."""
        return self.instruction == STATUS


class PacketParser:
    """Incremental parser of a byte stream: skips garbage, drops packets with a bad CRC.

    ``feed(data)`` returns the complete packets found so far; partial packets wait for more bytes.
    ``crc_errors`` and ``skipped_bytes`` count what was discarded.
    """

    def __init__(self, *, unstuff_status: bool = True) -> None:
        self._buffer = bytearray()
        self.unstuff_status = unstuff_status
        self.crc_errors = 0
        self.skipped_bytes = 0

    def feed(self, data: bytes | bytearray) -> list[Packet]:
        """Add received bytes; return every complete, CRC-valid packet in arrival order."""
        self._buffer += data
        packets: list[Packet] = []
        buf = self._buffer
        while True:
            start = buf.find(HEADER)
            if start < 0:
                # keep a possible header prefix at the end
                keep = next((k for k in (3, 2, 1) if buf.endswith(HEADER[:k])), 0)
                self.skipped_bytes += len(buf) - keep
                del buf[: len(buf) - keep]
                break
            if start:
                self.skipped_bytes += start
                del buf[:start]
            if len(buf) < 7:
                break
            length = buf[5] | (buf[6] << 8)
            if length < 3 or length > MAX_PACKET_LENGTH:
                self.skipped_bytes += 1
                del buf[:1]
                continue
            total = 7 + length
            if len(buf) < total:
                break
            frame = bytes(buf[:total])
            crc = frame[-2] | (frame[-1] << 8)
            if crc16(frame[:-2]) != crc:
                self.crc_errors += 1
                del buf[:1]  # resynchronise on the next header
                continue
            del buf[:total]
            packets.append(_decode(frame, self.unstuff_status))
        return packets


def _decode(frame: bytes, unstuff_status: bool) -> Packet:
    servo_id = frame[4]
    body = frame[7:-2]
    if body and body[0] == STATUS and not unstuff_status:
        return Packet(servo_id, STATUS, bytes(body[2:]), body[1] if len(body) > 1 else 0)
    body = unstuff(body)
    if body and body[0] == STATUS:
        return Packet(servo_id, STATUS, bytes(body[2:]), body[1] if len(body) > 1 else 0)
    return Packet(servo_id, body[0] if body else 0, bytes(body[1:]))


def parse_packet(data: bytes) -> Packet:
    """Parse exactly one packet (raises ``ValueError`` when ``data`` is not one valid packet)."""
    parser = PacketParser()
    packets = parser.feed(data)
    if len(packets) != 1 or parser._buffer:
        raise ValueError(f"not exactly one valid Protocol 2.0 packet: {data.hex(' ')}")
    return packets[0]


def split_fast_blocks(payload: bytes, sizes: Mapping[int, int]) -> list[tuple[int, int, bytes]]:
    """Split a fast-read payload ``ERR ID data CRC ERR ID data CRC ...`` into ``(error, id, data)``.

    ``sizes`` maps each requested ID to its data length; each block's ID selects its size, so a
    servo missing from the chain does not shift the others. Parsing stops at an unknown ID.
    The last block's CRC is the packet CRC and may be absent from ``payload``.
    """
    blocks = []
    pos = 0
    while pos + 2 <= len(payload):
        error, servo_id = payload[pos], payload[pos + 1]
        size = sizes.get(servo_id)
        if size is None or pos + 2 + size > len(payload):
            break
        blocks.append((error, servo_id, bytes(payload[pos + 2 : pos + 2 + size])))
        pos += size + 4
    return blocks
