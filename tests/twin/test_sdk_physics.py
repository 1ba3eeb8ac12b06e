"""Acceptance: an external dynamixel-sdk client on `keyrobot mockbus --physics` sees physics.

Nothing of keyrobot's driver is used here: the raw SDK reads and writes control-table addresses of the
XM430-W350 (torque enable 64, goal position 116, present current 126, present position 132).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import dynamixel_sdk as sdk
import pytest

ROOT = Path(__file__).resolve().parents[2]
L_SHO_ROLL, L_KNEE = 4, 14  # servo ids (op3.toml)
TICKS_PER_RAD = 4096 / (2 * 3.141592653589793)
KP = 21.1  # N m/rad at the stock P gain 800
KT = 4.1 / 2.3  # N m/A, XM430-W350
CURRENT_UNIT = 0.00269  # A per Present Current step


class Client:
    """The raw SDK on a pty, retrying a transaction a lost reply on a loaded machine made fail."""

    def __init__(self, path: str) -> None:
        self.port = sdk.PortHandler(path)
        assert self.port.openPort() and self.port.setBaudRate(2_000_000)
        self.packets = sdk.PacketHandler(2.0)

    def _retry(self, call, *args):
        for _ in range(5):
            *value, result, _error = call(self.port, *args)
            if result == sdk.COMM_SUCCESS:
                return value[0] if value else None
        raise AssertionError(f"{call.__name__}{args}: {self.packets.getTxRxResult(result)}")

    def read(self, sid: int, address: int, size: int) -> int:
        # readTxRx, not readNByteTxRx: a reply that arrived late for the previous read is taken as this one's
        # with the wrong length, and the SDK's read4ByteTxRx then fails with an IndexError (a full CI run on
        # 2 cores, 2026-12-18); such a reply counts as a failed attempt and the port is cleared
        for _ in range(5):
            data, result, _error = self.packets.readTxRx(self.port, sid, address, size)
            if result == sdk.COMM_SUCCESS and len(data) == size:
                raw = int.from_bytes(bytes(data), "little")
                return raw - (1 << (8 * size)) if raw >= 1 << (8 * size - 1) else raw  # signed registers
            self.port.clearPort()
        raise AssertionError(f"read{(sid, address, size)}: {self.packets.getTxRxResult(result)}, {len(data)} bytes")

    def write(self, sid: int, address: int, size: int, value: int) -> None:
        call = {1: self.packets.write1ByteTxRx, 4: self.packets.write4ByteTxRx}[size]
        self._retry(call, sid, address, value & ((1 << (8 * size)) - 1))


def _mockbus(*extra: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.Popen([sys.executable, "-m", "keyrobot", "mockbus", "--physics", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)  # fmt: skip


@pytest.fixture(scope="module")
def buses() -> Iterator[tuple[Client, Client]]:
    """Two twins started together: one free from the start (no harness), one held until torque is on."""
    procs = [_mockbus("--no-harness"), _mockbus()]
    try:
        paths = [p.stdout.readline().strip() for p in procs]
        assert all(path.startswith("/dev/") for path in paths), [p.stderr.read() for p in procs]
        yield Client(paths[0]), Client(paths[1])
    finally:
        for p in procs:
            p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.communicate(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def test_with_torque_off_a_joint_moves_under_gravity_without_any_goal(buses):
    free, _ = buses
    assert free.read(L_KNEE, 64, 1) == 0  # torque off, nothing written since power-on
    before = free.read(L_KNEE, 132, 4)
    time.sleep(0.5)
    after = free.read(L_KNEE, 132, 4)
    assert after - before > 30, (before, after)  # the limp robot folds at the knees (+ = flexion)


def test_a_loaded_joint_sags_below_its_goal_by_tau_over_kp_and_current_rises_with_load(buses):
    _, held = buses
    for sid in range(1, 21):
        held.write(sid, 116, 4, held.read(sid, 132, 4))  # hold where it stands
        held.write(sid, 64, 1, 1)
    time.sleep(0.5)
    hanging = abs(held.read(L_SHO_ROLL, 126, 2))
    held.write(L_SHO_ROLL, 116, 4, 2048)  # the left arm straight out sideways: its weight on the roll servo
    time.sleep(0.8)
    sag = 2048 - held.read(L_SHO_ROLL, 132, 4)
    current = held.read(L_SHO_ROLL, 126, 2) * CURRENT_UNIT  # A, servo direction
    expected = current * KT / KP * TICKS_PER_RAD  # the position actuator's deflection under that torque
    assert 3 <= abs(sag) <= 30, sag
    assert abs(sag - expected) <= 1.5 + 0.1 * abs(expected), (sag, expected)
    assert abs(current) / CURRENT_UNIT > 2 * max(hanging, 1), (hanging, current)
