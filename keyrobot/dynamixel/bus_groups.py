"""Group reads and writes by register name, with retries and per-servo error reporting.

The base of :class:`keyrobot.dynamixel.bus.DynamixelBus`: joint lookup, the retry loop, and the
choice between Sync (same address for every servo) and Bulk (different models) instructions.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from keyrobot.dynamixel.control_table import Register
from keyrobot.dynamixel.joints import ServoJoint
from keyrobot.dynamixel.records import BusCommError, BusStats, error_byte_meaning
from keyrobot.dynamixel.stream_frames import block_dtype
from keyrobot.dynamixel.transport import SUCCESS, Transport, describe_result
from keyrobot.errors import InputError

log = logging.getLogger("keyrobot.dynamixel")


@dataclass(frozen=True)
class _ReadPlan:
    """Per joint: the byte span to read and where each named register sits in it."""

    names: tuple[str, ...]
    spans: tuple[tuple[int, int, int], ...]  # (servo id, address, length)
    fields: tuple[tuple[tuple[str, Register, int], ...], ...]  # per joint: (name, register, offset)
    sync: bool  # every joint has the same span: Sync Read; otherwise Bulk Read
    # when every joint has each register at the same offset, size and plain integer encoding:
    # (name, offset, size, signed) per name, for decoding a whole block with numpy
    columns: tuple[tuple[str, int, int, bool], ...] | None
    what: str  # how messages name the transaction, e.g. "SYNC_READ present_position"
    block_dtype: np.dtype | None  # one servo's block of a fast read, when ``columns`` exist
    ids: tuple[int, ...]  # servo IDs in joint order


@dataclass(frozen=True)
class PreparedWrite:
    """A group write checked and encoded ahead of sending (see :meth:`GroupIO.prepare_write`)."""

    name: str
    values: NDArray[np.int64]  # raw register values in joint order, inside every limit
    packet: bytes | None  # the encoded Sync Write; None: the SDK encodes it when sent


@dataclass(frozen=True)
class _WritePlan:
    """Per register name: the joints' register records and their ranges as arrays."""

    regs: tuple[Register, ...]
    low: NDArray[np.int64]  # register range, or the configured tick limits for goal_position
    high: NDArray[np.int64]
    register_low: NDArray[np.int64]
    register_high: NDArray[np.int64]
    writable: NDArray[np.bool_]
    sync_size: int | None  # one address and a plain 1/2/4-byte integer for every joint: the fast encoder
    what: str


class GroupIO:
    """Named group transactions over a :class:`Transport` for a fixed tuple of joints."""

    stats: BusStats
    retries: int
    alerts: frozenset[int]
    port: str
    baud: int

    @property
    def fast_read(self) -> bool:
        """Whether group reads use Fast Sync/Bulk Read (the bus decides)."""
        return False

    def __init__(self, joints: tuple[ServoJoint, ...], transport: Transport) -> None:
        self.joints = joints
        self._transport = transport
        self._by_id = {j.servo_id: j for j in joints}
        self._by_name = {j.name: j for j in joints}
        self._index = {j.servo_id: k for k, j in enumerate(joints)}
        self._plans: dict[tuple[str, ...], _ReadPlan] = {}
        self._write_plans: dict[str, _WritePlan] = {}
        self._in_flight: tuple[tuple[str, ...], _ReadPlan, bool] | None = None  # a read sent by send_write

    # -- lookup -----------------------------------------------------------------------------------
    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names in configuration order."""
        return tuple(self._by_name)

    @property
    def servo_ids(self) -> tuple[int, ...]:
        """Servo IDs in joint order."""
        return tuple(self._by_id)

    def joint(self, key: str | int) -> ServoJoint:
        """A joint by name or servo ID; ``InputError`` lists the ones configured."""
        found = self._by_name.get(key) if isinstance(key, str) else self._by_id.get(int(key))
        if found is None:
            names = ", ".join(f"{j.name} (id {j.servo_id})" for j in self.joints)
            raise InputError(f"no joint or servo id {key!r} on this bus; configured: {names}")
        return found

    def index(self, servo_id: int) -> int:
        """Position of a servo ID in joint order."""
        return self._index[servo_id]

    def label(self, servo_id: int) -> str:
        """``"servo 5 (r_el)"`` — how messages name a servo."""
        j = self._by_id.get(servo_id)
        return f"servo {servo_id} ({j.name})" if j else f"servo {servo_id}"

    # -- single transactions ----------------------------------------------------------------------
    def _retry(self, what: str, ids: tuple[int, ...], call: Callable[[], Any]) -> Any:
        """Run ``call`` until its result code is success, at most ``1 + retries`` times."""
        result = SUCCESS
        for attempt in range(self.retries + 1):
            out = call()
            result = out[0] if isinstance(out, tuple) else out
            self.stats.transactions += 1
            if result == SUCCESS:
                return out
            if attempt < self.retries:
                log.debug(
                    "%s: %s, retrying (%d/%d)", what, describe_result(result), attempt + 1, self.retries
                )
                self.stats.retries += 1
                for sid in ids:
                    self.stats.retried_ids[sid] = self.stats.retried_ids.get(sid, 0) + 1
        self.stats.failures += 1
        who = ", ".join(self.label(i) for i in ids) or "broadcast"
        raise BusCommError(
            f"{who}: {what} failed after {self.retries + 1} attempts: {describe_result(result)} "
            f"[port {self.port} at {self.baud} bit/s]",
            servo_ids=ids, instruction=what.split()[0], result=result,
        )  # fmt: skip

    def _check_status(self, what: str, servo_id: int, error: int) -> None:
        """Track the alert bit of a status packet; raise for an error number."""
        if error & 0x80:
            self.alerts = self.alerts | {servo_id}
        elif servo_id in self.alerts:
            self.alerts = self.alerts - {servo_id}
        if error & 0x7F:
            raise BusCommError(
                f"{self.label(servo_id)} refused {what}: {error_byte_meaning(error)}",
                servo_ids=(servo_id,), instruction=what.split()[0], error=error,
            )  # fmt: skip

    def _check_value(self, j: ServoJoint, name: str, value: int) -> None:
        r = j.model.register(name)
        if not r.writable:
            raise InputError(f"{self.label(j.servo_id)}: {j.model.name} register '{name}' is read-only")
        if not r.in_range(value):
            raise InputError(
                f"{self.label(j.servo_id)}: {name}={value} outside the register range {r.low}..{r.max_raw}"
            )
        if name == "goal_position" and not j.tick_low <= value <= j.tick_high:
            raise InputError(
                f"{self.label(j.servo_id)}: goal_position={value} ticks outside the configured limits "
                f"{j.tick_low}..{j.tick_high} ([{j.min_position:.4f}, {j.max_position:.4f}] rad)"
            )

    # -- group reads ------------------------------------------------------------------------------
    def _plan(self, names: tuple[str, ...]) -> _ReadPlan:
        plan = self._plans.get(names)
        if plan is not None:
            return plan
        spans, fields = [], []
        for j in self.joints:
            regs = [(n, j.model.register(n)) for n in names if j.model.has(n)]
            if not regs:
                raise InputError(
                    f"{self.label(j.servo_id)}: {j.model.name} has none of the registers {names}"
                )
            start = min(r.address for _, r in regs)
            end = max(r.address + r.size for _, r in regs)
            spans.append((j.servo_id, start, end - start))
            fields.append(tuple((n, r, r.address - start) for n, r in regs))
        sync = len({(a, n) for _, a, n in spans}) == 1
        what = f"{'SYNC_READ' if sync else 'BULK_READ'} {'+'.join(names)}"
        columns = _block_columns(names, fields) if sync else None
        dtype = block_dtype(spans[0][2], columns) if columns is not None else None
        ids = tuple(sid for sid, _, _ in spans)
        plan = _ReadPlan(names, tuple(spans), tuple(fields), sync, columns, what, dtype, ids)
        self._plans[names] = plan
        return plan

    def read_group(self, names: Sequence[str]) -> dict[str, NDArray[np.float64]]:
        """Read registers ``names`` from every joint in one group read (retrying the silent ones).

        Returns decoded raw values per name, shape (J,), NaN where a model lacks the register.
        ``CommError`` names every servo that never answered.
        """
        names = tuple(names)
        plan = self._plan(names)
        if not self._uses_block(plan):
            return self._read_attempts(plan, {}, 0)
        request, reply = self._block_request(plan)
        self._retry(plan.what, (), lambda: self._transport.stream.send(request, reply))
        return self._finish_block(plan)

    def _uses_block(self, plan: _ReadPlan) -> bool:
        """A Fast Sync Read decoded as one block (the streaming path) serves this plan."""
        return plan.columns is not None and self.fast_read

    def _block_request(self, plan: _ReadPlan) -> tuple[bytes, Any]:
        _, address, length = plan.spans[0]
        return self._transport.stream.read_request(address, length, plan.ids)

    def _finish_block(self, plan: _ReadPlan) -> dict[str, NDArray[np.float64]]:
        """Collect a block read that was sent; servos missing from it are retried one way or another."""
        stream = self._transport.stream
        if not stream.pending:  # settled by another transaction in between: read again
            return self._read_attempts(plan, {}, 0)
        block = stream.collect()
        self.stats.transactions += 1
        if block.raw is not None:
            return self._decode_block(plan, block.raw)
        got = dict(block.answers)
        pending = [s for s in plan.spans if s[0] not in got]
        if pending and not self._note_retry(plan.what, pending, 0):
            self.stats.failures += 1
            self._raise_group_failure(plan.what, tuple(s[0] for s in pending), block.result)
        return self._read_attempts(plan, got, 1, block.result)

    def _note_retry(self, what: str, pending: list[tuple[int, int, int]], attempt: int) -> bool:
        """Count a retry of the silent servos after ``attempt``; False when no attempt is left."""
        if attempt >= self.retries:
            return False
        log.debug("%s: no reply from %s, retrying", what, [s[0] for s in pending])
        self.stats.retries += 1
        for sid, _, _ in pending:
            self.stats.retried_ids[sid] = self.stats.retried_ids.get(sid, 0) + 1
        return True

    def _read_attempts(
        self, plan: _ReadPlan, got: dict[int, tuple[int, bytes]], first: int, result: int = SUCCESS
    ) -> dict[str, NDArray[np.float64]]:
        """Group reads from attempt ``first`` on until every servo answered, then decode per servo."""
        t = self._transport
        what = plan.what
        pending = [s for s in plan.spans if s[0] not in got]
        for attempt in range(first, self.retries + 1):
            if not pending:
                break
            fast = self.fast_read and attempt == 0
            if plan.sync:
                _, address, length = pending[0]
                result, answers = t.sync_read(address, length, [s[0] for s in pending], fast=fast)
            else:
                result, answers = t.bulk_read(pending, fast=fast)
            self.stats.transactions += 1
            got.update(answers)
            pending = [s for s in pending if s[0] not in got]
            if pending and not self._note_retry(what, pending, attempt):
                break
        if pending:
            self.stats.failures += 1
            self._raise_group_failure(what, tuple(s[0] for s in pending), result)
        out = {n: np.full(len(self.joints), np.nan) for n in plan.names}
        alerts = set()
        for k, (sid, _, _) in enumerate(plan.spans):
            error, data = got[sid]
            if error & 0x80:
                alerts.add(sid)
            if error & 0x7F:
                self._check_status(what, sid, error)
            for name, r, offset in plan.fields[k]:
                out[name][k] = r.decode(data[offset : offset + r.size])
        self.alerts = frozenset(alerts)
        return out

    def _decode_block(self, plan: _ReadPlan, raw: bytes) -> dict[str, NDArray[np.float64]]:
        """The values of a complete fast-read reply (every joint, in order), decoded column-wise."""
        records = np.frombuffer(raw, plan.block_dtype, count=len(plan.spans), offset=8)
        errors = records["_err"]
        if errors.any():
            alerts = set()
            for k in np.flatnonzero(errors):
                sid, error = plan.spans[k][0], int(errors[k])
                if error & 0x80:
                    alerts.add(sid)
                if error & 0x7F:
                    self._check_status(plan.what, sid, error)
            self.alerts = frozenset(alerts)
        elif self.alerts:
            self.alerts = frozenset()
        return {name: records[name].astype(np.float64) for name in plan.names}

    def _raise_group_failure(self, what: str, ids: tuple[int, ...], result: int) -> None:
        """Name the servos that did not answer a group read; when several did not, ping each one:
        a servo that is really gone also silences the ones after it in a sync-read chain."""
        why = describe_result(result) if result != SUCCESS else describe_result(-3001)
        silent = ids
        note = ""
        if len(ids) > 1:
            silent = tuple(i for i in ids if self._transport.ping(i)[0] != SUCCESS) or ids
            if silent != ids:
                others = ", ".join(str(i) for i in ids if i not in silent)
                note = f"; servos {others} answer a ping, so they waited for the silent one"
        raise BusCommError(
            f"no status packet from {', '.join(self.label(i) for i in silent)} for {what} after "
            f"{self.retries + 1} attempts: {why}{note} [port {self.port} at {self.baud} bit/s]",
            servo_ids=silent, instruction=what.split()[0], result=result or -3001,
        )  # fmt: skip

    # -- group writes -----------------------------------------------------------------------------
    def _write_plan(self, name: str) -> _WritePlan:
        plan = self._write_plans.get(name)
        if plan is None:
            regs = tuple(j.model.register(name) for j in self.joints)
            register_low = np.array([r.low for r in regs], dtype=np.int64)
            register_high = np.array([r.max_raw for r in regs], dtype=np.int64)
            low, high = register_low, register_high
            if name == "goal_position":
                low = np.maximum(low, [j.tick_low for j in self.joints])
                high = np.minimum(high, [j.tick_high for j in self.joints])
            plain = all(r.encoding in ("unsigned", "signed") for r in regs)
            one_layout = len({(r.address, r.size) for r in regs}) == 1
            sync_size = regs[0].size if plain and one_layout and regs[0].size in (1, 2, 4) else None
            writable = np.array([r.writable for r in regs])
            what = f"{'SYNC_WRITE' if one_layout else 'BULK_WRITE'} {name}"
            plan = _WritePlan(regs, low, high, register_low, register_high, writable, sync_size, what)
            self._write_plans[name] = plan
        return plan

    def write_group(self, name: str, values: ArrayLike) -> None:
        """Write register ``name`` on every joint (raw values, shape (J,)) in one Sync/Bulk Write.

        Every value is checked against the register range, and goal positions against the joints'
        configured limits, before anything is sent (so even a caller that skips the clamp of
        ``write_goal_positions`` cannot send a goal outside them).
        """
        self.send_write(self.prepare_write(name, values))

    def prepare_write(self, name: str, values: ArrayLike) -> PreparedWrite:
        """Check (as :meth:`write_group`) and encode a group write without sending it.

        ``InputError`` names the first joint whose value is not finite, not writable or outside a
        range; nothing is prepared then.
        """
        values = np.asarray(values)
        if values.shape != (len(self.joints),):
            raise InputError(f"{name}: {values.shape} values for {len(self.joints)} joints")
        plan = self._write_plan(name)
        if not np.all(np.isfinite(values)):
            j = self.joints[int(np.flatnonzero(~np.isfinite(values))[0])]
            raise InputError(f"{self.label(j.servo_id)}: {name} value is not finite; nothing was sent")
        ints = values.astype(np.int64)
        refused = (ints < plan.low) | (ints > plan.high) | ~plan.writable
        if refused.any():
            k = int(np.flatnonzero(refused)[0])
            j, r, v = self.joints[k], plan.regs[k], int(ints[k])
            if r.writable and name == "goal_position" and plan.register_low[k] <= v <= plan.register_high[k]:
                raise InputError(
                    f"{self.label(j.servo_id)}: goal_position={v} ticks outside the configured limits "
                    f"{j.tick_low}..{j.tick_high}; nothing was sent"
                )
            raise InputError(
                f"{self.label(j.servo_id)}: cannot write {name}={v} (range {r.low}..{r.max_raw})"
            )
        packet = None
        if plan.sync_size is not None:
            frame = self._transport.stream.write_frame(plan.regs[0].address, plan.sync_size, self.servo_ids)
            packet = frame.encode(ints)
        return PreparedWrite(name, ints, packet)

    def send_write(self, prepared: PreparedWrite, then_read: Sequence[str] = ()) -> None:
        """Send a prepared write; with ``then_read`` also request a group read of those registers
        (in the same port write when both packets are ready-made), for :meth:`collect_read`."""
        t = self._transport
        plan = self._write_plan(prepared.name)
        read_plan = self._plan(tuple(then_read)) if then_read else None
        block_plan = read_plan if read_plan is not None and self._uses_block(read_plan) else None
        block = block_plan is not None
        self._in_flight = None
        if prepared.packet is not None:
            packet, reply = prepared.packet, None
            if block_plan is not None:
                request, reply = self._block_request(block_plan)
                packet += request
            self._retry(plan.what, (), lambda: t.stream.send(packet, reply))
        else:
            self._send_general(plan, prepared.values)
            if block_plan is not None:
                request, reply = self._block_request(block_plan)
                self._retry(block_plan.what, (), lambda: t.stream.send(request, reply))
        if read_plan is not None:
            self._in_flight = (read_plan.names, read_plan, block)

    def collect_read(self) -> dict[str, NDArray[np.float64]]:
        """The group read requested by the last :meth:`send_write` (read now if it could not be sent)."""
        if self._in_flight is None:
            raise RuntimeError("collect_read() without a read requested by send_write()")
        names, plan, block = self._in_flight
        self._in_flight = None
        return self._finish_block(plan) if block else self.read_group(names)

    def _send_general(self, plan: _WritePlan, ints: NDArray[np.int64]) -> None:
        """Sync Write (one layout) or Bulk Write (several) through the SDK's own packet code."""
        t = self._transport
        regs = plan.regs
        if plan.what.startswith("SYNC"):
            data = {j.servo_id: r.encode(int(v)) for j, r, v in zip(self.joints, regs, ints, strict=True)}
            self._retry(plan.what, (), lambda: t.sync_write(regs[0].address, regs[0].size, data))
        else:
            items = [
                (j.servo_id, r.address, r.encode(int(v)))
                for j, r, v in zip(self.joints, regs, ints, strict=True)
            ]
            self._retry(plan.what, (), lambda: t.bulk_write(items))


def _block_columns(
    names: tuple[str, ...], fields: list[tuple[tuple[str, Register, int], ...]]
) -> tuple[tuple[str, int, int, bool], ...] | None:
    """(name, offset, size, signed) per name when every joint has it at the same place as a plain
    1/2/4-byte integer, else None (the per-servo decoder handles the rest)."""
    if any(len(f) != len(names) for f in fields):
        return None  # some model lacks a register: NaN columns, per-servo path
    columns = []
    for k, name in enumerate(names):
        layouts = {(f[k][2], f[k][1].size, f[k][1].encoding) for f in fields}
        if len(layouts) != 1:
            return None
        ((offset, size, encoding),) = layouts
        if encoding not in ("unsigned", "signed") or size not in (1, 2, 4):
            return None
        columns.append((name, offset, size, encoding == "signed"))
    return tuple(columns)
