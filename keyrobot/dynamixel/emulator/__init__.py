"""An emulated Dynamixel bus behind a pseudo-terminal, for tests, benchmarks and ``keyrobot mockbus``.

The real SDK opens ``emu.port`` like a serial device; the servos run in a separate process::

    with emulated_bus(robot_config, wire_timing=False) as emu:
        bus = DynamixelBus(emu.port, robot_config)
        emu.inject(drop=0.05, seed=1)
        emu.goal_record()          # {servo_id: [(time_s, ticks), ...]}

Times in the goal record are ``time.monotonic()`` seconds (the same clock in both processes).
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from multiprocessing.connection import Connection
from typing import Any

from keyrobot.dynamixel.emulator.plant import PlantSpec
from keyrobot.dynamixel.emulator.server import ServoSetup
from keyrobot.dynamixel.emulator.servo import PhysicsOptions
from keyrobot.dynamixel.models import model_by_name
from keyrobot.errors import CommError, InputError

__all__ = ["EmulatedBus", "PhysicsOptions", "PlantSpec", "ServoSetup", "emulated_bus", "setups_from"]


def setups_from(source: Any, baud: int | None = None, return_delay_us: int | None = None) -> list[ServoSetup]:
    """Servo setups for a robot config (``.joints``/``.bus``), a joint list, or ``ServoSetup``s.

    The bus baud and return delay come from the config's ``[bus]`` unless given.
    """
    items = list(source.joints if hasattr(source, "joints") else source)
    bus = getattr(source, "bus", None)
    if baud is None:
        baud = int(bus.baud) if bus is not None else 1_000_000
    if return_delay_us is None and bus is not None:
        return_delay_us = int(getattr(bus, "return_delay_us", 0))
    setups = []
    for item in items:
        if isinstance(item, ServoSetup):
            setups.append(item)
        else:
            setups.append(
                ServoSetup(int(item.servo_id), str(item.model), baud, return_delay_us=return_delay_us)
            )
    return setups


class EmulatedBus:
    """Handle on a running emulator process: its pty path and the fault-injection controls."""

    def __init__(
        self,
        setups: Sequence[ServoSetup],
        *,
        wire_timing: bool = False,
        physics: PhysicsOptions | None = None,
        plant: PlantSpec | None = None,
        start_timeout_s: float = 20.0,
        realtime: bool = False,
    ) -> None:
        ids = [s.servo_id for s in setups]
        if len(set(ids)) != len(ids):
            raise InputError(f"emulated servo ids must be unique, got {ids}")
        for setup in setups:  # refused here, with the model's rates, not as a crash of the process
            model_by_name(setup.model).baud_value(setup.baud)
        self.setups = list(setups)
        self.wire_timing = wire_timing
        self.physics = physics
        self.plant_spec = plant
        self.start_timeout_s = start_timeout_s
        self.realtime = realtime  # asked for SCHED_FIFO (keyrobot.realtime)
        self.realtime_problem: str | None = None  # why the emulator could not run SCHED_FIFO (None: it does)
        self.port = ""
        self._process: Any = None
        self._conn: Any = None

    def start(self) -> EmulatedBus:
        """Start the emulator process and wait until its pty exists.

        The process is a fresh interpreter (``python -m keyrobot.dynamixel.emulator``) talking
        over a socket pair, so the caller's main module is never re-imported (no ``__main__`` guard
        needed, unlike multiprocessing's spawn) and the caller's threads are not forked.
        """
        parent_sock, child_sock = socket.socketpair()
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
        fd = child_sock.fileno()
        self._process = subprocess.Popen(
            [sys.executable, "-m", "keyrobot.dynamixel.emulator", str(fd)],
            pass_fds=(fd,), env=env, stdin=subprocess.DEVNULL,
        )  # fmt: skip
        child_sock.close()
        self._conn = Connection(parent_sock.detach())
        self._conn.send((self.setups, self.wire_timing, self.physics, self.plant_spec, self.realtime))
        if not self._conn.poll(self.start_timeout_s):
            self.stop()
            raise CommError(f"the servo emulator did not start within {self.start_timeout_s:g} s")
        try:
            status, path = self._conn.recv()
        except EOFError:
            self.stop()
            raise CommError("the servo emulator exited while starting") from None
        if status != "ready":
            self.stop()
            raise InputError(f"the servo emulator could not start: {path}")
        self.port, self.realtime_problem = path if isinstance(path, tuple) else (path, None)
        return self

    def _call(self, *message: Any, timeout_s: float = 10.0) -> Any:
        if self._conn is None:
            raise CommError("the servo emulator is not running")
        self._conn.send(message)
        if not self._conn.poll(timeout_s):
            raise CommError(f"the servo emulator did not answer '{message[0]}'")
        status, result = self._conn.recv()
        if status != "ok":
            raise InputError(f"emulator: {result}")
        return result

    def stop(self) -> None:
        """Stop the emulator process (idempotent)."""
        if self._process is None:
            return
        try:
            if self._process.poll() is None and self._conn is not None:
                self._conn.send(("stop",))
                self._conn.poll(2.0)
        except (BrokenPipeError, OSError):
            pass
        try:
            self._process.wait(2.0)
        except subprocess.TimeoutExpired:
            self._process.terminate()
            try:
                self._process.wait(2.0)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait()
        if self._conn is not None:
            self._conn.close()
        self._process = self._conn = None

    def __enter__(self) -> EmulatedBus:
        return self if self._process is not None else self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- fault injection and inspection -----------------------------------------------------------
    def inject(self, drop: float = 0.0, corrupt: float = 0.0, delay: float = 0.0, *, delay_s: float = 0.05,
               seed: int = 0) -> None:  # fmt: skip
        """Drop, corrupt (one reply byte flipped) or delay (by ``delay_s`` s) these fractions of packets."""
        for name, value in (("drop", drop), ("corrupt", corrupt), ("delay", delay)):
            if not 0.0 <= value <= 1.0:
                raise InputError(f"fault fraction {name}={value} must be within 0..1")
        self._call(
            "inject", {"drop": drop, "corrupt": corrupt, "delay": delay, "delay_s": delay_s, "seed": seed}
        )

    def fault_counts(self) -> dict[str, int]:
        """How many packets were dropped, corrupted and delayed so far."""
        return self._call("fault_counts")

    def remove_servo(self, servo_id: int) -> None:
        """Take a servo off the bus (it stops answering); :meth:`restore_servo` puts it back."""
        self._call("remove", servo_id)

    def restore_servo(self, servo_id: int) -> None:
        """Put a removed servo back on the bus."""
        self._call("restore", servo_id)

    def trip_hardware_error(self, servo_id: int, bit: int) -> None:
        """Latch Hardware Error Status ``bit`` on a servo (torque off until reboot)."""
        self._call("trip", servo_id, bit)

    def trip_watchdog(self, servo_id: int) -> None:
        """Trip a servo's Bus Watchdog (as a silence longer than it would): it stops and refuses goals
        until the register is cleared."""
        self._call("trip_watchdog", servo_id)

    def stall(self, servo_id: int, stalled: bool = True) -> None:
        """Block (or free) a servo's output shaft: it draws stall current and eventually overloads."""
        self._call("stall", servo_id, stalled)

    def set_wire_timing(self, on: bool) -> None:
        """Switch wire-time pacing of replies on or off."""
        self._call("wire_timing", on)

    def set_strict_chain(self, on: bool) -> None:
        """On: in a group read, a missing servo silences every servo listed after it (as a real
        chain of servos waiting for each other's replies does). Off (default): the others answer."""
        self._call("strict_chain", on)

    def goal_record(self) -> dict[int, list[tuple[float, int]]]:
        """Every accepted Goal Position write per servo: ``[(monotonic time [s], ticks), ...]``."""
        return self._call("goal_record")

    def clear_goal_record(self) -> None:
        """Forget the goal positions recorded so far."""
        self._call("clear_goal_record")

    def register(self, servo_id: int, name: str) -> int:
        """The emulator's own value of a register (ground truth for tests)."""
        return self._call("register", servo_id, name)

    def set_register(self, servo_id: int, name: str, value: int) -> None:
        """Set a register inside the emulator with no access checks."""
        self._call("set_register", servo_id, name, value)

    def busy(self, reset: bool = False) -> tuple[float, int]:
        """(seconds the emulator spent handling packets, packets handled) since start or last reset."""
        busy, packets = self._call("busy", reset)
        return float(busy), int(packets)

    def plant(self, command: str, *args: Any, timeout_s: float = 10.0) -> Any:
        """A control message for the plant behind the servos (what it accepts is the plant's own)."""
        return self._call("plant", command, *args, timeout_s=timeout_s)

    def state(self, servo_id: int) -> dict[str, Any]:
        """Physical state of a servo: position [ticks], velocity [ticks/s], temperature [°C], ..."""
        return self._call("state", servo_id)


@contextmanager
def emulated_bus(
    servos: Any, *, wire_timing: bool = False, baud: int | None = None, physics: PhysicsOptions | None = None,
    return_delay_us: int | None = None, plant: PlantSpec | None = None, realtime: bool = False,
) -> Iterator[EmulatedBus]:  # fmt: skip
    """Run an emulated bus for a robot config, a joint list, or a list of :class:`ServoSetup`;
    ``plant`` names what drives the servos (default: ideal servos); ``realtime``: its process runs
    SCHED_FIFO (``keyrobot.realtime``; ``realtime_problem`` says why not, when it could not)."""
    emu = EmulatedBus(
        setups_from(servos, baud, return_delay_us), wire_timing=wire_timing, physics=physics, plant=plant,
        start_timeout_s=60.0 if plant is not None else 20.0, realtime=realtime,
    )  # fmt: skip
    emu.start()
    try:
        yield emu
    finally:
        emu.stop()
