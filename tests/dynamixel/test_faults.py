"""Fault injection: dropped/corrupted/late packets, a servo leaving the bus, hardware errors."""

from __future__ import annotations

import contextlib
import time

import numpy as np
import pytest

from keyrobot.dynamixel.records import BusCommError
from keyrobot.errors import CommError, ServoHardwareError


def cycles(bus, n: int) -> list[np.ndarray]:
    q = np.zeros(len(bus.joints))
    out = []
    for _ in range(n):
        bus.write_goal_positions(q)
        out.append(bus.read_present_positions())
    return out


def test_five_percent_dropped_packets_are_retried_and_counted(bus, emu):
    emu.inject(drop=0.05, seed=3)
    results = cycles(bus, 150)
    assert all(r.shape == (20,) and np.isfinite(r).all() for r in results)
    assert emu.fault_counts()["drop"] > 0
    assert bus.stats.retries > 0 and bus.stats.failures == 0
    assert sum(bus.stats.retried_ids.values()) >= bus.stats.retries


def test_corrupted_replies_are_retried(bus, emu):
    emu.inject(corrupt=0.05, seed=5)
    results = cycles(bus, 150)
    assert len(results) == 150
    assert emu.fault_counts()["corrupt"] > 0 and bus.stats.retries > 0


def test_late_replies_are_retried(bus, emu):
    # A delayed reply comes 45 ms late: past one attempt's timeout on the pty bus (a SYNC_READ of the
    # 20 servos waits 31 ms, a fast sync read 21.5 ms: Transport._timeout_ms), so it is stale when it
    # arrives, yet well inside the four attempts' budget (86-124 ms). At 30 ms the plain sync read's
    # replies were not late enough on an idle machine (no retry; it passed only when load added the
    # rest); the emulator holds every later packet behind the delayed one, so a delay near the whole
    # budget (it was 100 ms) made the last attempt a race against a loaded machine's scheduler.
    emu.inject(delay=0.05, delay_s=0.045, seed=1)
    cycles(bus, 60)
    assert emu.fault_counts()["delay"] > 0 and bus.stats.retries > 0
    assert bus.stats.failures == 0


def test_a_removed_servo_is_named_within_one_read(bus, emu):
    cycles(bus, 2)
    emu.remove_servo(5)
    with pytest.raises(BusCommError) as info:
        bus.read_present_positions()
    assert info.value.servo_ids == (5,)
    assert str(info.value).startswith("no status packet from servo 5 (r_el) for SYNC_READ present_position")
    assert "check baud rate, ID, power and cabling" in str(info.value)
    assert isinstance(info.value, CommError)
    emu.restore_servo(5)
    assert bus.read_present_positions().shape == (20,)


def test_a_removed_servo_that_silences_the_chain_is_found_by_ping(bus, emu):
    emu.set_strict_chain(True)
    emu.remove_servo(5)
    with pytest.raises(BusCommError) as info:
        bus.read_present_positions()
    assert info.value.servo_ids == (5,)
    assert "servos 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20 answer a ping" in str(info.value)


def test_a_removed_servo_fails_ping_with_a_clear_message(bus, emu):
    emu.remove_servo(12)
    with pytest.raises(
        CommError, match=r"servo 12 \(l_hip_pitch\): PING failed after 4 attempts: COMM_RX_TIMEOUT"
    ):
        bus.ping(12)


def test_everything_dropped_is_a_comm_error_naming_all(bus, emu):
    emu.inject(drop=1.0)
    with pytest.raises(BusCommError) as info:
        bus.read_present_positions()
    assert info.value.servo_ids == tuple(range(1, 21))
    assert bus.stats.failures == 1


def test_overload_trip_shows_as_hardware_error_with_torque_off_and_reboot_clears(bus, emu):
    bus.configure()
    bus.set_torque(True)
    emu.stall(3)
    q = np.zeros(20)
    q[bus.index(3)] = 1.0
    bus.write_goal_positions(q)
    deadline = time.monotonic() + 10.0
    while bus.read_health().ok and time.monotonic() < deadline:
        time.sleep(0.02)
    with pytest.raises(
        ServoHardwareError, match=r"servo 3 \(r_sho_roll\): Hardware Error Status 0x20 \(overload\)"
    ):
        bus.check_health()
    assert emu.register(3, "torque_enable") == 0
    bus.read_present_positions()
    assert bus.alerts == frozenset({3})
    with pytest.raises(ServoHardwareError, match="torque on refused"):
        bus.set_torque(True)
    emu.stall(3, False)
    bus.reboot("r_sho_roll")
    assert bus.check_health().ok and 3 not in bus.alerts
    assert emu.register(3, "torque_enable") == 0
    bus.set_torque(True)
    assert emu.register(3, "torque_enable") == 1


def test_hardware_error_on_demand(bus, emu):
    emu.trip_hardware_error(19, 2)
    health = bus.read_health()
    assert health.hardware_error[bus.index(19)] == 0x04
    with pytest.raises(
        ServoHardwareError, match=r"servo 19 \(head_pan\): Hardware Error Status 0x04 \(overheating\)"
    ):
        bus.check_health()


def test_late_replies_never_pass_for_another_register(bus, emu):
    bus.write_register(1, "led", 1)
    emu.inject(delay=0.3, delay_s=0.05, seed=2)
    answers = []
    for _ in range(15):
        for call in (
            bus.read_present_positions,
            lambda: bus.read_register(1, "led"),
            lambda: bus.read_register(1, "model_number"),
            lambda: bus.ping(1).model_number,
        ):
            # every attempt may meet a late reply; what matters is that no stale data comes back
            with contextlib.suppress(CommError):
                answers.append(call())
    values = [a for a in answers if not isinstance(a, np.ndarray)]
    assert set(values) <= {1, 1020} and len(values) > 15
    assert emu.fault_counts()["delay"] > 0
