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
from keyrobot.dynamixel.stream_frames import decode_columns
from keyrobot.dynamixel.transport import SUCCESS, Transport, describe_result
from keyrobot.errors import InputError

log = logging.getLogger("keyrobot.dynamixel")


@dataclass(frozen=True)
class _ReadPlan:
    """Per joint: the byte span to read and where each named register sits in it."""

    spans: tuple[tuple[int, int, int], ...]  # (servo id, address, length)
    fields: tuple[tuple[tuple[str, Register, int], ...], ...]  # per joint: (name, register, offset)
    sync: bool  # every joint has the same span: Sync Read; otherwise Bulk Read
    # when every joint has each register at the same offset, size and plain integer encoding:
    # (name, offset, size, signed) per name, for decoding a whole block with numpy
    columns: tuple[tuple[str, int, int, bool], ...] | None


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
        plan = _ReadPlan(tuple(spans), tuple(fields), sync, _block_columns(names, fields) if sync else None)
        self._plans[names] = plan
        return plan

    def read_group(self, names: Sequence[str]) -> dict[str, NDArray[np.float64]]:
        """Read registers ``names`` from every joint in one group read (retrying the silent ones).

        Returns decoded raw values per name, shape (J,), NaN where a model lacks the register.
        ``CommError`` names every servo that never answered.
        """
        names = tuple(names)
        plan = self._plan(names)
        t = self._transport
        pending = list(plan.spans)
        got: dict[int, tuple[int, bytes]] = {}
        what = f"{'SYNC_READ' if plan.sync else 'BULK_READ'} {'+'.join(names)}"
        result = SUCCESS
        for attempt in range(self.retries + 1):
            fast = self.fast_read and attempt == 0
            if plan.sync and fast and plan.columns is not None:
                _, address, length = pending[0]
                block = t.fast_sync_read_block(address, length, [s[0] for s in pending])
                self.stats.transactions += 1
                if block.errors is not None and block.data is not None:
                    return self._decode_block(what, plan, block.errors, block.data)
                result, answers = block.result, block.answers
            elif plan.sync:
                _, address, length = pending[0]
                result, answers = t.sync_read(address, length, [s[0] for s in pending], fast=fast)
                self.stats.transactions += 1
            else:
                result, answers = t.bulk_read(pending, fast=fast)
                self.stats.transactions += 1
            got.update(answers)
            pending = [s for s in pending if s[0] not in got]
            if not pending:
                break
            if attempt < self.retries:
                log.debug("%s: no reply from %s, retrying", what, [s[0] for s in pending])
                self.stats.retries += 1
                for sid, _, _ in pending:
                    self.stats.retried_ids[sid] = self.stats.retried_ids.get(sid, 0) + 1
        if pending:
            self.stats.failures += 1
            self._raise_group_failure(what, tuple(s[0] for s in pending), result)
        out = {n: np.full(len(self.joints), np.nan) for n in names}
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

    def _decode_block(
        self, what: str, plan: _ReadPlan, errors: NDArray[np.uint8], data: NDArray[np.uint8]
    ) -> dict[str, NDArray[np.float64]]:
        """The values of a complete fast-read block (every joint, in order), decoded column-wise."""
        assert plan.columns is not None
        flagged = np.flatnonzero(errors)
        alerts = set()
        for k in flagged:
            sid = plan.spans[k][0]
            if errors[k] & 0x80:
                alerts.add(sid)
            if errors[k] & 0x7F:
                self._check_status(what, sid, int(errors[k]))
        self.alerts = frozenset(alerts)
        return {
            name: decode_columns(data, offset, size, signed).astype(np.float64)
            for name, offset, size, signed in plan.columns
        }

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
            plan = _WritePlan(regs, low, high, register_low, register_high, writable, sync_size)
            self._write_plans[name] = plan
        return plan

    def write_group(self, name: str, values: ArrayLike) -> None:
        """Write register ``name`` on every joint (raw values, shape (J,)) in one Sync/Bulk Write.

        Every value is checked against the register range, and goal positions against the joints'
        configured limits, before anything is sent (so even a caller that skips the clamp of
        ``write_goal_positions`` cannot send a goal outside them).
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
        t = self._transport
        regs = plan.regs
        if plan.sync_size is not None:
            address, size, ids = regs[0].address, plan.sync_size, self.servo_ids
            self._retry(f"SYNC_WRITE {name}", (), lambda: t.sync_write_array(address, size, ids, ints))
        elif len({(r.address, r.size) for r in regs}) == 1:
            data = {j.servo_id: r.encode(int(v)) for j, r, v in zip(self.joints, regs, ints, strict=True)}
            self._retry(f"SYNC_WRITE {name}", (), lambda: t.sync_write(regs[0].address, regs[0].size, data))
        else:
            items = [
                (j.servo_id, r.address, r.encode(int(v)))
                for j, r, v in zip(self.joints, regs, ints, strict=True)
            ]
            self._retry(f"BULK_WRITE {name}", (), lambda: t.bulk_write(items))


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
