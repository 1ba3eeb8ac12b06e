"""The emulated bus: servos behind a pseudo-terminal, answering Protocol 2.0 instructions.

Runs in its own process (see :mod:`keyrobot.dynamixel.emulator`), because the host polls the port
around each reply and a thread would fight it for the GIL. The loop waits on the pty master and a
control pipe; each instruction packet is dispatched to the servos, the replies are written back,
paced by the simulated wire time when ``wire_timing`` is on: a reply is due when the request and
the replies before it would have crossed a half-duplex wire at 10 bits per byte, counted from the
moment the request was seen (the pty's own delivery time, ~30 us each way, comes on top).
"""

from __future__ import annotations

import contextlib
import gc
import math
import os
import random
import select
import signal
import termios
import time
import tty
from dataclasses import dataclass, field
from typing import Any

from keyrobot.dynamixel.emulator.plant import IdealPlant, Plant, PlantSpec, load_plant
from keyrobot.dynamixel.emulator.servo import EmulatedServo, PhysicsOptions
from keyrobot.dynamixel.models import model_by_name
from keyrobot.dynamixel.protocol import (
    BROADCAST_ID,
    ErrorNumber,
    Instruction,
    Packet,
    PacketParser,
    build_fast_status,
    build_status,
)

_READS = {Instruction.READ, Instruction.SYNC_READ, Instruction.FAST_SYNC_READ, Instruction.BULK_READ,
          Instruction.FAST_BULK_READ}  # fmt: skip
_SPEEDS = {getattr(termios, f"B{b}"): b for b in (
    9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600, 1000000, 1152000,
    2000000, 2500000, 3000000, 3500000, 4000000) if hasattr(termios, f"B{b}")}  # fmt: skip


@dataclass(frozen=True)
class ServoSetup:
    """What to emulate for one servo: ID, model name, baud [bit/s], firmware, start position [ticks]."""

    servo_id: int
    model: str = "XM430-W350"
    baud: int = 1_000_000
    firmware: int | None = None
    position: int | None = None
    return_delay_us: int | None = None


@dataclass
class Faults:
    """Fractions of instruction packets to drop, to answer corrupted, or to answer late."""

    drop: float = 0.0
    corrupt: float = 0.0
    delay: float = 0.0
    delay_s: float = 0.05
    seed: int = 0
    rng: random.Random = field(default_factory=random.Random)
    counts: dict[str, int] = field(default_factory=lambda: {"drop": 0, "corrupt": 0, "delay": 0})


class BusServer:
    """The servos on one emulated bus and the packet dispatch (usable in-process for unit tests)."""

    def __init__(self, setups: list[ServoSetup], *, wire_timing: bool = False,
                 physics: PhysicsOptions | None = None, now: float | None = None,
                 plant: Plant | None = None) -> None:  # fmt: skip
        now = time.monotonic() if now is None else now
        self.plant: Plant = plant if plant is not None else IdealPlant(physics)
        self.servos: dict[int, EmulatedServo] = {}
        for s in setups:
            model = model_by_name(s.model)
            servo = EmulatedServo(s.servo_id, model, baud_value=model.baud_value(s.baud), firmware=s.firmware,
                                  physics=physics, position=s.position, now=now,
                                  plant=self.plant.attach(s.servo_id, model, s.position, now))  # fmt: skip
            if s.return_delay_us is not None:
                servo.set("return_delay_time", s.return_delay_us // 2)
            self.servos[s.servo_id] = servo
        self.wire_timing = wire_timing
        self.faults = Faults()
        self.parser = PacketParser()
        self.host_baud: int | None = None  # None: every servo hears every packet
        self.bus_free = 0.0
        self.packets = 0
        self.strict_chain = False  # True: a missing servo silences the ones after it in a group read
        self.busy_s = 0.0  # time spent handling packets (includes wire-time pacing when on)
        self.write_lead_s = 0.0  # running mean of how long writing a reply to the pty takes
        self._by_id: dict[int, EmulatedServo] = {}
        self._heard: dict[int, EmulatedServo] = {}

    # -- dispatch -------------------------------------------------------------------------------
    def _listening(self, servo_id: int) -> EmulatedServo | None:
        servo = self._by_id.get(servo_id)
        if servo is not None and servo.present and self._baud_matches(servo):
            return servo
        return None

    def _baud_matches(self, servo: EmulatedServo) -> bool:
        if self.host_baud is None:
            return True
        return servo.model.baud_rates.get(servo.baud_value) == self.host_baud

    def _all_listening(self) -> list[EmulatedServo]:
        found = [s for s in self.servos.values() if s.present and self._baud_matches(s)]
        return sorted(found, key=lambda s: s.servo_id)

    def handle(self, packet: Packet, now: float) -> list[tuple[EmulatedServo | None, bytes]]:
        """Execute one instruction packet; returns the replies in wire order as (sender, bytes)."""
        self.packets += 1
        self._by_id = {s.sid: s for s in self.servos.values()}
        inst, pid, params = packet.instruction, packet.servo_id, packet.params
        targets = self._all_listening() if pid == BROADCAST_ID else [s for s in [self._listening(pid)] if s]
        heard = self._heard = {s.sid: s for s in targets}  # who hears a broadcast, by ID
        for s in targets:  # every servo that hears a packet feeds its watchdog, whatever its block
            s.last_instruction = now
        replies: list[tuple[EmulatedServo | None, bytes]] = []

        def reply(servo: EmulatedServo, error: int, data: bytes = b"", level: int = 2, sid: int = -1) -> None:
            if pid == BROADCAST_ID and inst != Instruction.PING:
                return
            if inst != Instruction.PING and servo.status_level < level:
                return
            sid = servo.servo_id if sid < 0 else sid
            replies.append((servo, build_status(sid, servo.status_error(error), data)))

        if inst == Instruction.PING:
            for s in targets:
                reply(s, 0, s.get("model_number").to_bytes(2, "little") + bytes((s.firmware,)))
        elif inst == Instruction.READ:
            if len(params) != 4:
                return self._each(targets, reply, ErrorNumber.DATA_LENGTH, 1)
            address, length = _u16(params, 0), _u16(params, 2)
            for s in targets:
                error, data = s.read(address, length, now)
                reply(s, error, data, 1)
        elif inst in (Instruction.WRITE, Instruction.REG_WRITE):
            if len(params) < 3:
                return self._each(targets, reply, ErrorNumber.DATA_LENGTH)
            address, data = _u16(params, 0), params[2:]
            for s in targets:
                op = s.write if inst == Instruction.WRITE else s.reg_write
                sid = s.servo_id
                reply(s, op(address, data, now), sid=sid)  # an ID change still answers with the old ID
        elif inst == Instruction.ACTION:
            for s in targets:
                s.action(now)  # no reply: the SDK never waits for one after Action
        elif inst == Instruction.REBOOT:
            for s in targets:
                reply(s, 0)
                s.reboot(now)
        elif inst == Instruction.FACTORY_RESET:
            for s in targets:
                reply(s, s.factory_reset(params[0] if params else 0xFF, now))
        elif inst == Instruction.CLEAR:
            for s in targets:
                ok = params[:5] == b"\x01\x44\x58\x4c\x22"
                reply(s, s.clear_multiturn(now) if ok else ErrorNumber.DATA_RANGE)
        elif inst in (Instruction.SYNC_READ, Instruction.FAST_SYNC_READ) and pid == BROADCAST_ID:
            address, length = _u16(params, 0), _u16(params, 2)
            requests = [(i, address, length) for i in params[4:]]
            replies += self._group_read(requests, now, fast=inst == Instruction.FAST_SYNC_READ)
        elif inst in (Instruction.BULK_READ, Instruction.FAST_BULK_READ) and pid == BROADCAST_ID:
            requests = [
                (params[k], _u16(params, k + 1), _u16(params, k + 3)) for k in range(0, len(params) - 4, 5)
            ]
            replies += self._group_read(requests, now, fast=inst == Instruction.FAST_BULK_READ)
        elif inst == Instruction.SYNC_WRITE and pid == BROADCAST_ID:
            address, length = _u16(params, 0), _u16(params, 2)
            for k in range(4, len(params) - length, length + 1):
                target = heard.get(params[k])
                if target:
                    target.write(address, params[k + 1 : k + 1 + length], now)
        elif inst == Instruction.BULK_WRITE and pid == BROADCAST_ID:
            k = 0
            while k + 5 <= len(params):
                sid, address, length = params[k], _u16(params, k + 1), _u16(params, k + 3)
                target = heard.get(sid)
                if target:
                    target.write(address, params[k + 5 : k + 5 + length], now)
                k += 5 + length
        else:
            for s in targets:
                reply(s, ErrorNumber.INSTRUCTION)
        return replies

    @staticmethod
    def _each(targets: list[EmulatedServo], reply: Any, error: int, level: int = 2) -> list:
        for s in targets:
            reply(s, error, b"", level)
        return []

    def _group_read(self, requests: list[tuple[int, int, int]], now: float, *, fast: bool) -> list:
        blocks: list[tuple[int, int, bytes]] = []
        replies: list[tuple[EmulatedServo | None, bytes]] = []
        last: EmulatedServo | None = None
        for sid, address, length in requests:
            s = self._heard.get(sid)
            if s is None:
                if self.strict_chain:
                    break  # each servo waits for the previous one's reply: the chain stops here
                continue
            error, data = s.read(address, length, now)
            if s.status_level < 1:
                continue
            if fast:
                blocks.append((s.status_error(error), sid, data if not error else bytes(length)))
                last = s
            else:
                replies.append((s, build_status(sid, s.status_error(error), data)))
        if fast and blocks:
            replies.append((last, build_fast_status(blocks)))
        return replies

    def advance(self, until: float, stale_s: float = 0.0005) -> None:
        """Bring torqued servos' physics up to date, one at a time, while the clock is before ``until``.

        Called while the modelled wire is busy (a reply in flight, a write still arriving), so the
        next packet finds every servo at most ``stale_s`` behind and its own update is a no-op:
        the packet path stays short and the replies leave on time.
        """
        for servo in self.servos.values():
            now = time.monotonic()
            if now >= until:
                return
            if servo.present and servo.torque_on and now - servo.last_update >= stale_s:
                servo.update(now)

    # -- wire -----------------------------------------------------------------------------------
    def byte_time(self) -> float:
        """Seconds per byte on the wire (10 bits per byte at the host's baud)."""
        return 10.0 / (self.host_baud or 1_000_000)

    def schedule(self, request_len: int, replies: list, arrival: float) -> list[tuple[float, bytes]]:
        """When each reply would have finished arriving on a real half-duplex bus."""
        if not self.wire_timing:
            return [(0.0, r) for _, r in replies]
        t = max(arrival, self.bus_free) + request_len * self.byte_time()
        out = []
        for servo, data in replies:
            delay = 2e-6 * servo.get("return_delay_time") if servo is not None else 0.0
            t += delay + len(data) * self.byte_time()
            out.append((t, data))
        self.bus_free = t
        return out


def _u16(data: bytes, offset: int) -> int:
    return data[offset] | (data[offset + 1] << 8)


_CONTROL_QUIET_S = 0.002  # no pty bytes for this long before a control message is answered
_POLL_AFTER_S = 0.0004  # how long the loop polls for the next packet after handling one
_SPIN_S = 0.0003  # a sleep here can overshoot by 0.1 ms or more (timer slack, a virtual CPU waking)


def _sleep_until(t: float) -> None:
    """Wait until monotonic time ``t``: sleep while far away, spin the last 0.3 ms (the host waits
    in ``select`` meanwhile, so the spin does not take CPU from it)."""
    while True:
        left = t - time.monotonic()
        if left <= 0:
            return
        if left > _SPIN_S + 0.0001:
            time.sleep(left - _SPIN_S)


def serve(conn: Any, setups: list[ServoSetup], wire_timing: bool, physics: PhysicsOptions | None,
          plant_spec: PlantSpec | None = None, realtime: bool = False) -> None:  # fmt: skip
    """Process entry point: open a pty, report its path on ``conn``, serve until told to stop.

    ``realtime``: the process (its threads too: they start later) runs SCHED_FIFO above the host's
    playback loop, as servo firmware answers whatever the host does; the pty path is then reported as
    (path, why not) so the caller can say why it could not.

    Ctrl-C in a terminal reaches the whole process group; the parent stops this process, so SIGINT
    is ignored here. A plant that steps on its own clock (``plant_spec``) is stepped between
    packets when due; a plant that cannot be built is reported as ``("error", message)``.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    problem = None
    if realtime:
        from keyrobot.realtime import EMULATOR_PRIORITY, enter_realtime

        problem, _ = enter_realtime(EMULATOR_PRIORITY)
    try:
        plant = load_plant(plant_spec, physics)
    except Exception as error:
        conn.send(("error", f"{type(error).__name__}: {error}"))
        return
    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    os.set_blocking(master, False)
    try:
        server = BusServer(setups, wire_timing=wire_timing, physics=physics, plant=plant)
    except Exception as error:
        conn.send(("error", f"{type(error).__name__}: {error}"))
        return
    server.host_baud = None
    gc.collect()
    gc.freeze()  # the plant's model and the servos: never walked by a collection while packets wait
    conn.send(("ready", (os.ttyname(slave), problem) if realtime else os.ttyname(slave)))
    try:
        _serve_loop(conn, server, master, slave)
    finally:
        plant.close()
        os.close(master)
        os.close(slave)


def _serve_loop(conn: Any, server: BusServer, master: int, slave: int) -> None:
    """Answer packets and control messages until told to stop; step a clocked plant when due.

    A clocked plant gets the registers a packet changed right after the replies are out (the
    firmware's cached control parameters are otherwise refreshed lazily, at the servo's next update),
    so it never steps on stale commands and the replies do not wait for it.
    """
    plant = server.plant
    clocked = plant.next_due() != math.inf
    running = True
    poll_until = last_done = 0.0
    while running:
        # When the host sent this packet within a few hundred microseconds of the last reply (a fast
        # loop), poll for the next one instead of sleeping, so its arrival is not stamped late by a
        # wake-up; a slow loop (longer gaps) is served from select alone and costs no CPU.
        data = _poll(master, poll_until)
        ready: list[Any] = []
        if not data:
            wait = min(0.01, max(0.0, plant.next_due() - time.monotonic()))
            ready, _, _ = select.select([master, conn], [], [], wait)
            # a control message is answered only after every byte the host wrote before it was handled
            if master in ready or conn in ready:
                try:
                    data = os.read(master, 65536)
                except (BlockingIOError, OSError):
                    data = b""
        now = time.monotonic()
        if data:
            fast = now - last_done < _POLL_AFTER_S
            _process(server, master, slave, data, now)
            last_done = time.monotonic()
            server.busy_s += last_done - now
            if clocked:
                for servo in server.servos.values():
                    servo.sync_plant()
            poll_until = last_done + _POLL_AFTER_S if server.wire_timing and fast else 0.0
        if conn in ready:
            # the host's last bytes may still be on their way through the pty (the kernel moves
            # them in a worker, the control socket is quicker): take what arrives in a short quiet
            # window first, so a goal record or register read sees every packet sent before it
            while True:
                data = _poll(master, time.monotonic() + _CONTROL_QUIET_S)
                if not data:
                    break
                now = time.monotonic()
                _process(server, master, slave, data, now)
                last_done = time.monotonic()
                if clocked:
                    for servo in server.servos.values():
                        servo.sync_plant()
            try:
                message = conn.recv()
            except EOFError:
                break
            running = _control(server, conn, message)
        # servos under torque keep moving (and their watchdog and overload clocks run) between
        # packets; a limp servo is brought up to date lazily when it is next read
        for servo in server.servos.values():
            if servo.present and now - servo.last_update > 0.01 and servo.torque_on:
                servo.update(now)
        now = time.monotonic()
        if now >= plant.next_due():
            plant.step_to(now)


def _poll(master: int, until: float) -> bytes:
    """Read the pty in a tight loop until bytes arrive or ``until`` (monotonic s) passes."""
    while time.monotonic() < until:
        try:
            data = os.read(master, 65536)
        except (BlockingIOError, OSError):
            continue
        if data:
            return data
    return b""


def _process(server: BusServer, master: int, slave: int, data: bytes, now: float) -> None:
    speed = termios.tcgetattr(slave)[5]
    server.host_baud = _SPEEDS.get(speed)
    for packet in server.parser.feed(data):
        if packet.is_status:
            continue
        faults = server.faults
        if faults.drop and faults.rng.random() < faults.drop:
            faults.counts["drop"] += 1
            continue
        replies = server.handle(packet, now)
        if not replies:
            server.schedule(len(packet.params) + 10, [], now)
            if server.wire_timing:
                server.advance(server.bus_free - 0.0001)  # the packet is still arriving on the wire
            continue
        timed = server.schedule(len(packet.params) + 10, replies, now)
        if faults.corrupt and faults.rng.random() < faults.corrupt:
            faults.counts["corrupt"] += 1
            t, raw = timed[0]
            k = faults.rng.randrange(7, len(raw))
            timed[0] = (t, raw[:k] + bytes((raw[k] ^ 0x5A,)) + raw[k + 1 :])
        extra = 0.0
        if faults.delay and faults.rng.random() < faults.delay:
            faults.counts["delay"] += 1
            extra = faults.delay_s
        if not server.wire_timing and not extra:
            _write(master, b"".join(r for _, r in timed))
            continue
        start = time.monotonic() if not server.wire_timing else 0.0
        if server.wire_timing:
            server.advance(timed[0][0] - 0.0002)  # the request and the reply are on the wire
        for t, raw in timed:
            # start the write early by its own typical duration, so the bytes are there at ``t``
            _sleep_until((t or start) + extra - server.write_lead_s)
            began = time.monotonic()
            _write(master, raw)
            server.write_lead_s += 0.1 * (time.monotonic() - began - server.write_lead_s)


def _write(master: int, data: bytes) -> None:
    """Put bytes on the wire; when nobody reads and the pty buffer is full they are lost, as on a bus."""
    with contextlib.suppress(BlockingIOError, OSError):
        os.write(master, data)


def _control(server: BusServer, conn: Any, message: tuple) -> bool:
    """Handle one control message from the parent; returns False to stop."""
    command, *args = message
    now = time.monotonic()
    result: Any = None
    try:
        if command == "stop":
            conn.send(("ok", None))
            return False
        if command == "inject":
            (opts,) = args
            f = server.faults
            f.drop, f.corrupt, f.delay = (
                opts.get("drop", 0.0),
                opts.get("corrupt", 0.0),
                opts.get("delay", 0.0),
            )
            f.delay_s = opts.get("delay_s", f.delay_s)
            f.rng = random.Random(opts.get("seed", 0))
            result = dict(f.counts)
        elif command == "fault_counts":
            result = dict(server.faults.counts)
        elif command == "remove":
            server.servos[args[0]].present = False
        elif command == "restore":
            server.servos[args[0]].present = True
        elif command == "trip":
            server.servos[args[0]].trip(args[1], now)
        elif command == "trip_watchdog":
            server.servos[args[0]].trip_watchdog(now)
        elif command == "stall":
            server.servos[args[0]].stalled = bool(args[1])
        elif command == "wire_timing":
            server.wire_timing = bool(args[0])
        elif command == "strict_chain":
            server.strict_chain = bool(args[0])
        elif command == "goal_record":
            result = {sid: list(s.goal_record) for sid, s in server.servos.items()}
        elif command == "clear_goal_record":
            for s in server.servos.values():
                s.goal_record.clear()
        elif command == "register":
            servo = server.servos[args[0]]
            servo.update(now)
            result = servo.get(args[1])
        elif command == "set_register":
            servo = server.servos[args[0]]
            servo.set(args[1], args[2])
            servo.sync_plant()
        elif command == "state":
            s = server.servos[args[0]]
            s.update(now)
            result = {"position": s.position, "velocity": s.velocity, "temperature": s.temperature,
                      "effort": s.effort, "present": s.present, "stalled": s.stalled}  # fmt: skip
        elif command == "plant":
            result = server.plant.control(*args)
        elif command == "packets":
            result = server.packets
        elif command == "busy":
            result = (server.busy_s, server.packets)
            if args and args[0]:
                server.busy_s, server.packets = 0.0, 0
        else:
            raise ValueError(f"unknown emulator command '{command}'")
        conn.send(("ok", result))
    except Exception as error:  # report to the parent instead of dying
        conn.send(("error", f"{type(error).__name__}: {error}"))
    return True
