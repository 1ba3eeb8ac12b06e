"""The servo bus: register names, retries, group reads/writes, units and the goal-position clamp.

Everything public is in radians (SI) and in the joint order of the robot configuration; ticks
and SDK objects stay inside ``keyrobot.dynamixel``. Layers: :mod:`.transport` (the SDK) → this
module (names, retries, groups, units) → :mod:`.models` (the control tables).

Every goal position passes :meth:`DynamixelBus._guard_goal`: values are clamped into the joint's
configured limits before they are encoded, and a second check refuses to send anything outside.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from keyrobot.dynamixel import discovery
from keyrobot.dynamixel.bus_groups import GroupIO
from keyrobot.dynamixel.joints import bus_settings, resolve_joints
from keyrobot.dynamixel.models import STANDARD_BAUDS, model_by_number
from keyrobot.dynamixel.records import (
    BusCommError,
    BusStats,
    Health,
    JointState,
    PingResult,
    PreparedGoals,
    ScanResult,
)
from keyrobot.dynamixel.transport import SUCCESS, Transport
from keyrobot.dynamixel.units import JointUnits
from keyrobot.errors import ConfigError, InputError, KeyrobotError, ServoHardwareError, ServoMismatchError

log = logging.getLogger("keyrobot.dynamixel")

STATE_REGISTERS = ("present_current", "present_velocity", "present_position", "present_input_voltage",
                   "present_temperature")  # fmt: skip


class DynamixelBus(GroupIO):
    """A Protocol 2.0 bus of the servos named by a robot configuration (or a list of joint records).

    ``baud`` overrides the config's ``[bus] baud``; ``retries`` is how many times a failed
    transaction is repeated before :class:`~keyrobot.errors.CommError`; ``latency_ms`` is the USB
    adapter latency used in timeouts (default: the adapter's latency timer from sysfs, else 16; 8 on a pseudo-terminal); ``fast_read`` forces
    Fast Sync Read on or off (default: on when :meth:`verify` found firmware that supports it).
    """

    def __init__(
        self, port: str, robot: Any, baud: int | None = None, *, retries: int = 3,
        latency_ms: float | None = None, fast_read: bool | None = None,
    ) -> None:  # fmt: skip
        joints = resolve_joints(robot)
        self.settings = bus_settings(robot)
        if self.settings.protocol != 2.0:
            raise ConfigError(
                f"[bus] protocol {self.settings.protocol}: this driver speaks Protocol 2.0 only"
            )
        delay = self.settings.return_delay_us
        if delay % 2 or not 0 <= delay <= 508:
            raise ConfigError(f"[bus] return_delay_us {delay}: must be even, 0..508 (register unit 2 us)")
        baud = int(baud or self.settings.baud)
        if baud not in STANDARD_BAUDS:
            raise InputError(
                f"baud {baud} is not a standard Dynamixel rate; use one of {list(STANDARD_BAUDS)}"
            )
        if not 0 <= retries <= 20:
            raise InputError(f"retries={retries} must be within 0..20")
        self.port = port
        self.baud = baud
        self.retries = retries
        self.units = JointUnits(joints)
        self.firmware: dict[int, int] = {}
        self._fast_preference = fast_read
        self._fast_by_firmware: bool | None = None
        self.stats = BusStats()
        self.alerts: frozenset[int] = frozenset()  # servo IDs whose last status had the alert bit
        self._clamp_warned: set[str] = set()
        super().__init__(joints, Transport(port, baud, latency_ms=latency_ms))

    # -- port -------------------------------------------------------------------------------------
    @property
    def is_open(self) -> bool:
        """True between :meth:`open` and :meth:`close`."""
        return self._transport.is_open

    def open(self) -> DynamixelBus:
        """Open the port at the bus baud; returns ``self``."""
        self._transport.open()
        self.stats = BusStats()
        return self

    def close(self, torque_off: bool = True) -> None:
        """Switch torque off on every servo (best effort, unless ``torque_off=False``), close the port."""
        if not self.is_open:
            return
        try:
            if torque_off and self._transport.lost is None:  # a failed port reaches no servo
                self.write_group("torque_enable", np.zeros(len(self.joints), dtype=int))
        except KeyrobotError as error:
            log.warning("torque off on close failed: %s", error)
        finally:
            self._transport.close()

    def __enter__(self) -> DynamixelBus:
        return self if self.is_open else self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def lower(self) -> NDArray[np.float64]:
        """Configured lower joint limits [rad], shape (J,)."""
        return np.array([j.min_position for j in self.joints])

    @property
    def upper(self) -> NDArray[np.float64]:
        """Configured upper joint limits [rad], shape (J,)."""
        return np.array([j.max_position for j in self.joints])

    @property
    def fast_read(self) -> bool:
        """Whether group reads use Fast Sync/Bulk Read."""
        if self._fast_preference is not None:
            return self._fast_preference
        if self._fast_by_firmware is None:  # decided once per verify(): asked twice a cycle
            self._fast_by_firmware = len(self.firmware) == len(self.joints) and all(
                j.model.fast_read_firmware is not None
                and self.firmware.get(j.servo_id, 0) >= j.model.fast_read_firmware
                for j in self.joints
            )
        return self._fast_by_firmware

    # -- single servos ----------------------------------------------------------------------------
    def ping(self, servo_id: int) -> PingResult:
        """Ping one servo (with retries): model number and firmware; ``CommError`` when silent."""
        _, _error, number, firmware = self._retry("PING", (servo_id,), lambda: self._transport.ping(servo_id))
        model = model_by_number(number)
        return PingResult(servo_id, number, model.name if model else "", firmware)

    def read_register(self, joint: str | int, name: str) -> int:
        """Read one register of one joint by name; returns the decoded raw value (register units)."""
        j = self.joint(joint)
        r = j.model.register(name)
        what = f"READ {name} (address {r.address}, {r.size} B)"
        _, error, data = self._retry(
            what, (j.servo_id,), lambda: self._transport.read(j.servo_id, r.address, r.size)
        )
        self._check_status(what, j.servo_id, error)
        return r.decode(data)

    def write_register(self, joint: str | int, name: str, value: int) -> None:
        """Write one register of one joint by name (raw register units), checked against its record."""
        j = self.joint(joint)
        r = j.model.register(name)
        value = int(value)
        self._check_value(j, name, value)
        what = f"WRITE {name}={value} (address {r.address})"
        _, error = self._retry(
            what, (j.servo_id,), lambda: self._transport.write(j.servo_id, r.address, r.encode(value))
        )
        self._check_status(what, j.servo_id, error)

    def reboot(self, joint: str | int, wait_s: float = 2.0) -> None:
        """Reboot one servo (clears a latched hardware error; torque comes back off) and wait for it."""
        j = self.joint(joint)
        _, error = self._retry("REBOOT", (j.servo_id,), lambda: self._transport.reboot(j.servo_id))
        self._check_status("REBOOT", j.servo_id, error & 0x7F)
        deadline = time.monotonic() + wait_s
        while True:
            result, *_ = self._transport.ping(j.servo_id)
            if result == SUCCESS:
                break
            if time.monotonic() > deadline:
                raise BusCommError(f"{self.label(j.servo_id)} did not answer within {wait_s} s after REBOOT",
                                   servo_ids=(j.servo_id,), instruction="REBOOT", result=result)  # fmt: skip
            time.sleep(0.01)
        self.alerts = self.alerts - {j.servo_id}

    # -- whole bus --------------------------------------------------------------------------------
    def verify(self) -> tuple[PingResult, ...]:
        """Check that exactly the configured IDs answer with their configured models.

        Raises ``ServoMismatchError`` naming every missing or wrong servo; records firmware
        versions (they decide whether fast reads are used).
        """
        problems, found = [], []
        for j in self.joints:
            try:
                p = self.ping(j.servo_id)
            except KeyrobotError:
                problems.append(f"{self.label(j.servo_id)}: no answer (expected {j.model.name})")
                continue
            found.append(p)
            self.firmware[j.servo_id] = p.firmware
            self._fast_by_firmware = None
            if p.model_number != j.model.model_number:
                got = p.model_name or "unknown model"
                problems.append(
                    f"{self.label(j.servo_id)}: model number {p.model_number} ({got}), configured "
                    f"{j.model.name} ({j.model.model_number})"
                )
        if problems:
            raise ServoMismatchError(
                f"servos on {self.port} at {self.baud} bit/s do not match the configuration: "
                + "; ".join(problems)
            )
        return tuple(found)

    def configure(self) -> None:
        """Verify, then write drive mode, operating mode, return delay, limits and profile; disarm the watchdog.

        EEPROM values are written with torque off (it is switched off first). Position limits go
        into each servo's own Min/Max Position Limit registers as a second line of defence. Drive
        Mode is set to 0 (normal direction: the config's ``sign`` is the only direction flip;
        velocity-based profile). A non-zero Homing Offset is left alone and logged. The Bus Watchdog
        is cleared and left off: the caller arms it (:meth:`set_watchdog`) when streaming begins, so
        a slow setup (retries under packet loss, a confirmation prompt) cannot trip it.
        """
        self.verify()
        self.set_torque(False)
        delay = self.settings.return_delay_us // 2
        for j in self.joints:
            m = j.model
            if m.has("drive_mode"):  # normal direction (the config's sign), velocity-based profile
                self.write_register(j.servo_id, "drive_mode", 0)
            if m.has("homing_offset") and (offset := self.read_register(j.servo_id, "homing_offset")):
                log.warning(
                    "%s has Homing Offset %d ticks in its EEPROM; offset_ticks of the config applies on top",
                    self.label(j.servo_id), offset,
                )  # fmt: skip
            self.write_register(j.servo_id, m.position_mode_register, m.position_mode_value)
            self.write_register(j.servo_id, "return_delay_time", delay)
            self.write_register(j.servo_id, "min_position_limit", j.tick_low)
            self.write_register(j.servo_id, "max_position_limit", j.tick_high)
        self._transport.return_delay_s = 2e-6 * delay
        u = self.units
        velocity = u.velocity_to_raw([j.max_velocity for j in self.joints])
        acceleration = u.acceleration_to_raw([j.max_acceleration for j in self.joints])
        for k, j in enumerate(self.joints):
            m = j.model
            if m.has("profile_velocity"):
                self.write_register(j.servo_id, "profile_velocity", min(int(velocity[k]), 32767))
                self.write_register(j.servo_id, "profile_acceleration", min(int(acceleration[k]), 32767))
            elif m.has("moving_speed"):
                self.write_register(j.servo_id, "moving_speed", max(1, min(int(velocity[k]), 1023)))
        self.set_watchdog(0)

    def set_torque(self, on: bool, joints: Sequence[str | int] | None = None) -> None:
        """Torque on or off (every joint, or the ones named); ``ServoHardwareError`` if one is latched."""
        targets = [self.joint(k) for k in joints] if joints is not None else list(self.joints)
        refused = []
        for j in targets:
            try:
                self.write_register(j.servo_id, "torque_enable", int(bool(on)))
            except BusCommError as error:
                if not (on and error.error & 0x80):
                    raise
                refused.append(j.servo_id)
            # a servo with a latched error may accept the write (alert bit set) and stay limp
            if on and j.servo_id in self.alerts and j.servo_id not in refused:
                refused.append(j.servo_id)
        if refused:
            self._raise_hardware(refused, "torque on refused")

    @contextmanager
    def torque(self, on: bool = True) -> Iterator[DynamixelBus]:
        """Torque on (or off) for the ``with`` block; torque is switched off again however it ends."""
        self.set_torque(on)
        failed = True
        try:
            yield self
            failed = False
        finally:
            try:
                # one broadcast packet reaches every servo still listening, then each is confirmed
                self.write_group("torque_enable", np.zeros(len(self.joints), dtype=int))
                self.set_torque(False)
            except KeyrobotError as error:
                log.error("torque off after the torque block failed: %s", error)
                if not failed:
                    raise

    def set_watchdog(self, ms: int) -> None:
        """Bus Watchdog on every servo that has one: ``ms`` a multiple of 20 in 20..2540, 0 = off.

        A tripped watchdog (register -1) is cleared first; while it is tripped goal writes are refused.
        When every servo has the register, all are cleared and armed at once (two Sync Writes, so no
        servo waits for the others' transactions with its watchdog running) and read back, the
        write repeated for the servos that missed it; ``CommError`` names the ones never set.
        """
        ms = int(ms)
        if ms and (ms % 20 or not 20 <= ms <= 2540):
            raise InputError(f"watchdog {ms} ms must be 0 (off) or a multiple of 20 ms in 20..2540")
        value = ms // 20
        if not all(j.model.has("bus_watchdog") for j in self.joints):
            for j in self.joints:
                if j.model.has("bus_watchdog"):
                    self.write_register(j.servo_id, "bus_watchdog", 0)
                    if ms:
                        self.write_register(j.servo_id, "bus_watchdog", value)
            return
        zeros = np.zeros(len(self.joints), dtype=int)
        wrong = np.ones(len(self.joints), dtype=bool)
        for _attempt in range(self.retries + 1):
            self.write_group("bus_watchdog", zeros)
            if ms:
                self.write_group("bus_watchdog", np.full(len(self.joints), value))
            wrong = self.read_group(("bus_watchdog",))["bus_watchdog"] != value
            if not wrong.any():
                return
            self.stats.retries += 1
        names = ", ".join(self.label(j.servo_id) for j, w in zip(self.joints, wrong, strict=True) if w)
        raise BusCommError(
            f"Bus Watchdog not set to {ms} ms on {names} after {self.retries + 1} attempts "
            f"[port {self.port} at {self.baud} bit/s]",
            servo_ids=tuple(j.servo_id for j, w in zip(self.joints, wrong, strict=True) if w),
            instruction="SYNC_WRITE",
        )

    def tripped_watchdogs(self) -> tuple[str, ...]:
        """Joints whose Bus Watchdog has tripped (register -1: they stopped and refuse goals until it
        is cleared), in joint order; one group read."""
        if not any(j.model.has("bus_watchdog") for j in self.joints):
            return ()
        values = self.read_group(("bus_watchdog",))["bus_watchdog"]
        return tuple(j.name for j, v in zip(self.joints, values, strict=True) if v < 0)

    # -- streaming --------------------------------------------------------------------------------
    def write_goal_positions(self, q: ArrayLike) -> NDArray[np.bool_]:
        """Sync-write goal positions ``q`` [rad], shape (J,); returns the mask of clamped joints.

        Values outside a joint's configured limits are clamped to the limit and counted in
        ``stats.clamped``; NaN is refused with ``InputError`` (nothing is sent).
        """
        return self.send_goals(self.prepare_goals(q))

    def prepare_goals(self, q: ArrayLike) -> PreparedGoals:
        """Clamp, check and encode goal positions ``q`` [rad] without sending them (as
        :meth:`write_goal_positions`); the playback loop prepares the next cycle's goals while the
        bus carries this cycle's packets."""
        ticks, clamped = self._guard_goal(q)
        return PreparedGoals(ticks, clamped, self.prepare_write("goal_position", ticks))

    def send_goals(self, goals: PreparedGoals, read_positions: bool = False) -> NDArray[np.bool_]:
        """Send prepared goals; with ``read_positions`` also request the present positions (same
        port write), to be taken with :meth:`collect_positions`. Returns the clamped mask."""
        self.send_write(goals.write, ("present_position",) if read_positions else ())
        return goals.clamped

    def collect_positions(self) -> NDArray[np.float64]:
        """Present positions [rad] requested by :meth:`send_goals` (``CommError`` as a read)."""
        return self.units.ticks_to_position(self.collect_read()["present_position"])

    def read_present_positions(self) -> NDArray[np.float64]:
        """Present positions [rad], shape (J,), in one (fast) sync read."""
        raw = self.read_group(("present_position",))["present_position"]
        return self.units.ticks_to_position(raw)

    def read_state(self) -> JointState:
        """Position [rad], velocity [rad/s], current [A], input voltage [V], temperature [°C] in one read."""
        raw = self.read_group(STATE_REGISTERS)
        u = self.units
        return JointState(
            position=u.ticks_to_position(raw["present_position"]),
            velocity=u.velocity_to_si(raw["present_velocity"]),
            current=u.current_to_si(raw["present_current"]),
            voltage=u.voltage_to_si(raw["present_input_voltage"]),
            temperature=u.temperature_to_si(raw["present_temperature"]),
        )

    def read_health(self) -> Health:
        """Hardware Error Status, temperature [°C] and input voltage [V] of every joint (two group reads:
        :meth:`read_hardware_errors`, then :meth:`read_health_after`)."""
        return self.read_health_after(self.read_hardware_errors())

    def read_hardware_errors(self) -> NDArray[np.int64]:
        """Hardware Error Status bits of every joint: one group read, the first half of :meth:`read_health`."""
        return self.read_group(("hardware_error_status",))["hardware_error_status"].astype(np.int64)

    def read_health_after(self, hardware_error: NDArray[np.int64]) -> Health:
        """The second half of :meth:`read_health`: one group read of input voltage and temperature, with the
        ``hardware_error`` read before. Playback spreads a health read over two cycles this way, each then
        shorter on the wire than a cycle that reads positions."""
        rest = self.read_group(("present_input_voltage", "present_temperature"))
        return Health(
            hardware_error=np.asarray(hardware_error, np.int64),
            temperature_c=self.units.temperature_to_si(rest["present_temperature"]),
            voltage_v=self.units.voltage_to_si(rest["present_input_voltage"]),
        )

    def check_health(self) -> Health:
        """:meth:`read_health`, raising ``ServoHardwareError`` that names every joint with an error."""
        health = self.read_health()
        bad = [self.joints[k].servo_id for k in np.flatnonzero(health.hardware_error)]
        if bad:
            self._raise_hardware(bad, "hardware error latched", health)
        return health

    def _raise_hardware(self, ids: Sequence[int], what: str, health: Health | None = None) -> None:
        health = health or self.read_health()
        parts = []
        for sid in ids:
            k = self.index(sid)
            bits = int(health.hardware_error[k])
            names = [n for b, n in self.joints[k].model.hardware_error_bits.items() if bits & (1 << b)]
            parts.append(
                f"{self.label(sid)}: Hardware Error Status 0x{bits:02X} ({', '.join(names) or 'none'})"
            )
        raise ServoHardwareError(f"{what}: " + "; ".join(parts) + "; torque stays off until reboot(joint)")

    # -- discovery --------------------------------------------------------------------------------
    def scan(self, ids: Sequence[int] | None = None, bauds: Sequence[int] | None = None) -> list[ScanResult]:
        """Find servos: at each baud (default the bus baud), broadcast ping or ping each of ``ids``.

        Returns one record per answering servo with model, firmware, Hardware Error Status and the
        configured joint name when its ID is configured. The port returns to the bus baud afterwards.
        """
        names = {j.servo_id: j.name for j in self.joints}
        return discovery.scan(self._transport, [self.baud] if bauds is None else bauds, ids, names)

    # -- checks -----------------------------------------------------------------------------------
    def _guard_goal(self, q: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        q = np.asarray(q, dtype=float)
        if q.shape != (len(self.joints),):
            raise InputError(
                f"goal positions have shape {q.shape}; expected ({len(self.joints)},) in joint order"
            )
        if np.isnan(q).any():
            bad = [self.joints[k].name for k in np.flatnonzero(np.isnan(q))]
            raise InputError(f"goal position is NaN for {', '.join(bad)}; nothing was sent")
        ticks, clamped = self.units.clamp_ticks(self.units.position_to_ticks(q))
        if clamped.any():
            self.stats.clamped += int(clamped.sum())
            new = {self.joints[k].name for k in np.flatnonzero(clamped)} - self._clamp_warned
            if not new:
                return ticks, clamped
            self._clamp_warned |= new
            names = ", ".join(
                f"{self.joints[k].name}={q[k]:.4f} rad -> [{self.joints[k].min_position:.4f}, "
                f"{self.joints[k].max_position:.4f}]"
                for k in np.flatnonzero(clamped)
            )
            log.warning("goal positions clamped to the configured limits (warned once per joint): %s", names)
        return ticks, clamped
