"""Fixed-shape packets of the streaming loop, encoded and checked without per-byte Python.

Playback sends the same two packets every cycle: a Sync Write of one register to the same
servos, and a Fast Sync Read of one block from them. Their layout never changes, only the data
bytes do, so header and IDs are laid out once; per cycle the data go in with one numpy
assignment and the CRC is one compiled call (at 4 Mbps the whole wire cycle of 20 servos is
0.79 ms, and the SDK's per-byte encoding, parsing and CRC loops cost a third of it). Both classes
are tested byte for byte against the SDK and the general codec in
:mod:`keyrobot.dynamixel.protocol`; what they cannot handle (byte stuffing, a reply of another
shape) returns ``None`` so the caller takes the general path.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from keyrobot.dynamixel.protocol import BROADCAST_ID, HEADER, STATUS, Instruction, crc16

_STUFF_MARK = b"\xff\xff\xfd"
_INT_TYPES = {1: "u1", 2: "<u2", 4: "<u4"}


class SyncWriteFrame:
    """A Sync Write of ``size`` bytes at ``address`` to ``ids``, re-encoded each cycle with new data."""

    def __init__(self, address: int, size: int, ids: Sequence[int]) -> None:
        if size not in _INT_TYPES:
            raise ValueError(f"sync write frames hold 1, 2 or 4-byte registers, not {size}")
        n = len(ids)
        length = 3 + 4 + n * (1 + size)  # INST, address, size, blocks, CRC
        self.size, self.ids = size, tuple(int(i) for i in ids)
        self._buffer = bytearray(7 + length)
        self._buffer[:12] = HEADER + bytes((BROADCAST_ID, length & 0xFF, length >> 8, Instruction.SYNC_WRITE,
                                            address & 0xFF, address >> 8, size & 0xFF, size >> 8))  # fmt: skip
        blocks = np.frombuffer(self._buffer, dtype=np.uint8)[12:-2].reshape(n, 1 + size)
        blocks[:, 0] = self.ids
        self._data = blocks[:, 1:]
        self._dtype = np.dtype(_INT_TYPES[size])
        self._mask = (1 << (8 * size)) - 1

    def encode(self, raw: NDArray[np.integer]) -> bytes | None:
        """The packet for raw register values ``raw`` (shape (N,), already range-checked).

        ``None`` when the packet would need byte stuffing (the general encoder handles that).
        """
        wrapped = np.asarray(raw, dtype=np.int64) & self._mask
        self._data[:] = wrapped.astype(self._dtype).view(np.uint8).reshape(len(self.ids), self.size)
        buffer = self._buffer
        crc = crc16(memoryview(buffer)[:-2])
        buffer[-2], buffer[-1] = crc & 0xFF, crc >> 8
        if _STUFF_MARK in buffer[7:-2]:
            return None
        return bytes(buffer)


class FastReadReply:
    """The expected reply to a Fast Sync Read of ``size`` bytes from ``ids``, every servo answering.

    Layout ``FF FF FD 00 FE LEN LEN 55 | ERR ID data CRC | ...``; the last block's CRC is the packet
    CRC. :meth:`valid` checks header, length, instruction, the IDs in request order and the CRC.
    """

    def __init__(self, size: int, ids: Sequence[int]) -> None:
        self.size, self.ids, self.count = size, tuple(int(i) for i in ids), len(ids)
        length = 1 + self.count * (size + 4)
        self.nbytes = 7 + length
        self._head = HEADER + bytes((BROADCAST_ID, length & 0xFF, length >> 8, STATUS))
        self._ids = bytes(self.ids)

    def valid(self, raw: bytes) -> bool:
        """``raw`` is this reply, complete: length, header, instruction, IDs in order and CRC."""
        return (
            len(raw) == self.nbytes
            and raw.startswith(self._head)
            and crc16(memoryview(raw)[:-2]) == raw[-2] | (raw[-1] << 8)
            and raw[9 :: self.size + 4] == self._ids
        )


def block_dtype(size: int, columns: Sequence[tuple[str, int, int, bool]]) -> np.dtype:
    """A numpy record of one servo's block ``ERR ID data CRC``: field ``_err`` and one integer field
    per ``(name, offset, size, signed)`` column of the data, so a valid reply decodes with
    ``np.frombuffer(raw, dtype, count=N, offset=8)``."""
    names, formats, offsets = ["_err"], ["u1"], [0]
    for name, offset, width, signed in columns:
        kind = _INT_TYPES[width]
        names.append(name)
        formats.append(kind.replace("u", "i") if signed else kind)
        offsets.append(2 + offset)
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": size + 4})
