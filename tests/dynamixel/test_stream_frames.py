"""The streaming loop's own packet code against the SDK's packets and the general codec."""

from __future__ import annotations

import numpy as np
import pytest
from dynamixel_sdk import GroupSyncWrite, PacketHandler
from hypothesis import given
from hypothesis import strategies as st

from keyrobot.dynamixel.protocol import (
    Instruction,
    build_fast_status,
    build_instruction,
    crc16,
    crc16_reference,
    parse_packet,
)
from keyrobot.dynamixel.stream_channel import _parse_fast, _read_until
from keyrobot.dynamixel.stream_frames import FastReadReply, SyncWriteFrame, block_dtype

SDK = PacketHandler(2.0)


class CapturePort:
    """Just enough of the SDK's PortHandler to capture the bytes its packet handler writes."""

    is_using = False

    def __init__(self) -> None:
        self.written: list[bytes] = []

    def clearPort(self) -> None:
        pass

    def writePort(self, packet) -> int:
        self.written.append(bytes(packet))
        return len(packet)


def sdk_sync_write(address: int, size: int, ids: list[int], values: list[int]) -> bytes:
    port = CapturePort()
    group = GroupSyncWrite(port, SDK, address, size)
    for servo_id, value in zip(ids, values, strict=True):
        group.addParam(servo_id, list((value & ((1 << (8 * size)) - 1)).to_bytes(size, "little")))
    group.txPacket()
    (packet,) = port.written
    return packet


@st.composite
def sync_writes(draw):
    size = draw(st.sampled_from([1, 2, 4]))
    ids = draw(st.lists(st.integers(0, 252), min_size=1, max_size=30, unique=True))
    bits = 8 * size
    values = draw(
        st.lists(st.integers(-(1 << (bits - 1)), (1 << bits) - 1), min_size=len(ids), max_size=len(ids))
    )
    return draw(st.integers(0, 700)), size, ids, values


def test_crc_is_the_specification_table_loop():
    assert crc16(b"123456789") == crc16_reference(b"123456789") == 0xFEE8  # CRC-16/BUYPASS check value
    data = bytes(range(256)) * 3
    assert crc16(data) == crc16_reference(data)
    assert crc16(data[100:], crc16(data[:100])) == crc16_reference(data)


@given(sync_writes())
def test_sync_write_frame_is_the_sdk_packet(case):
    address, size, ids, values = case
    frame = SyncWriteFrame(address, size, ids)
    ours = frame.encode(np.array(values))
    theirs = sdk_sync_write(address, size, ids, values)
    if ours is None:  # only when the packet needs byte stuffing, which the general encoder does
        params = (
            address.to_bytes(2, "little")
            + size.to_bytes(2, "little")
            + b"".join(
                bytes([i]) + (v & ((1 << (8 * size)) - 1)).to_bytes(size, "little")
                for i, v in zip(ids, values, strict=True)
            )
        )
        stuffed = build_instruction(0xFE, Instruction.SYNC_WRITE, params)
        assert len(stuffed) > 14 + len(ids) * (1 + size) and parse_packet(stuffed).params == params
        # dynamixel-sdk 4.1.0 sends such a packet unstuffed: addStuffing rebinds its list when it grows, so
        # txPacket writes the original bytes (a servo would cut the packet at FF FF FD)
        assert len(theirs) == 14 + len(ids) * (1 + size) and b"\xff\xff\xfd" in theirs[7:-2]
    else:
        assert ours == theirs


def test_sync_write_frame_reencodes_with_new_values():
    frame = SyncWriteFrame(116, 4, [1, 2, 3])
    first = frame.encode(np.array([100, 200, 300]))
    second = frame.encode(np.array([2048, 0, 4095]))
    assert first == sdk_sync_write(116, 4, [1, 2, 3], [100, 200, 300])
    assert second == sdk_sync_write(116, 4, [1, 2, 3], [2048, 0, 4095])


def test_sync_write_frame_leaves_stuffing_to_the_general_encoder():
    # 0xFDFFFF00 little-endian puts FF FF FD ... no: bytes 00 FF FF FD after the ID -> needs stuffing
    frame = SyncWriteFrame(116, 4, [1])
    assert frame.encode(np.array([0xFDFFFF00])) is None
    with pytest.raises(ValueError, match="1, 2 or 4"):
        SyncWriteFrame(116, 3, [1])


@st.composite
def fast_replies(draw):
    size = draw(st.sampled_from([1, 2, 4, 6]))
    ids = draw(st.lists(st.integers(0, 252), min_size=1, max_size=25, unique=True))
    blocks = [(draw(st.integers(0, 255)), i, draw(st.binary(min_size=size, max_size=size))) for i in ids]
    return size, ids, blocks


@given(fast_replies())
def test_fast_read_reply_decodes_what_the_general_codec_builds(case):
    size, ids, blocks = case
    raw = build_fast_status(blocks)
    reply = FastReadReply(size, ids)
    assert reply.nbytes == len(raw)
    assert reply.valid(raw)
    records = np.frombuffer(raw, block_dtype(size, [("data", 0, 1, False)]), count=len(ids), offset=8)
    errors = records["_err"]
    data = np.frombuffer(raw, np.uint8, offset=8).reshape(len(ids), size + 4)[:, 2 : 2 + size]
    assert errors.tolist() == [e for e, _, _ in blocks]
    assert [bytes(row) for row in data] == [d for _, _, d in blocks]
    assert _parse_fast(raw, {i: size for i in ids}) == {i: (e, d) for e, i, d in blocks}


@given(fast_replies(), st.data())
def test_fast_read_reply_refuses_any_single_corrupted_byte(case, data):
    size, ids, blocks = case
    raw = bytearray(build_fast_status(blocks))
    k = data.draw(st.integers(0, len(raw) - 1))
    raw[k] ^= data.draw(st.integers(1, 255))
    assert not FastReadReply(size, ids).valid(bytes(raw))


def test_fast_read_reply_refuses_other_shapes():
    blocks = [(0, 1, b"\x01\x00\x00\x00"), (0, 2, b"\x02\x00\x00\x00")]
    raw = build_fast_status(blocks)
    assert not FastReadReply(4, [2, 1]).valid(raw)  # IDs out of the requested order
    assert not FastReadReply(4, [1, 2, 3]).valid(raw)  # a servo missing
    assert not FastReadReply(4, [1, 2]).valid(raw[:-1])  # truncated
    # the general path still returns what did arrive intact
    assert _parse_fast(raw, {1: 4, 2: 4, 3: 4}) == {1: (0, b"\x01\x00\x00\x00"), 2: (0, b"\x02\x00\x00\x00")}
    assert _parse_fast(raw[:-1], {1: 4, 2: 4}) == {}


def test_block_dtype_decodes_signed_and_unsigned_columns():
    blocks = [(0x80, 1, bytes.fromhex("ff ff ff ff 07")), (0, 2, bytes.fromhex("10 00 00 00 08"))]
    raw = build_fast_status(blocks)
    dtype = block_dtype(5, [("pos", 0, 4, True), ("low", 0, 2, False), ("temp", 4, 1, False)])
    records = np.frombuffer(raw, dtype, count=2, offset=8)
    assert records["_err"].tolist() == [0x80, 0]
    assert records["pos"].tolist() == [-1, 16]
    assert records["low"].tolist() == [0xFFFF, 16]
    assert records["temp"].tolist() == [7, 8]


class ChunkPort:
    """A port without a file descriptor (like pyserial's loop:// URL) that delivers in chunks."""

    def __init__(self, chunks: list[bytes], timeout_ms: float = 50.0) -> None:
        self.chunks = list(chunks)
        self.packet_timeout = timeout_ms
        self.packet_start_time = self.getCurrentTime()

    @staticmethod
    def getCurrentTime() -> float:
        import time

        return time.monotonic() * 1000.0

    def readPort(self, length: int) -> bytes:
        return self.chunks.pop(0)[:length] if self.chunks else b""


def test_read_until_collects_chunks_and_stops_at_the_timeout():
    assert _read_until(ChunkPort([b"ab", b"", b"cde", b"fg"]), 5) == b"abcde"
    assert _read_until(ChunkPort([b"ab"], timeout_ms=5.0), 5) == b"ab"  # gives up after the timeout
