"""The split streaming transactions (goals + position request in one write, collected later)
against the emulated bus, and how they give way to every other transaction."""

from __future__ import annotations

import time

import numpy as np
import pytest

from keyrobot.dynamixel.emulator.server import BusServer, ServoSetup
from keyrobot.dynamixel.records import BusCommError
from keyrobot.errors import InputError


def move_with_split_cycles(bus, target, timeout_s=5.0):
    """Stream ``target`` through prepare/send/collect until the servos arrive; the last positions."""
    deadline = time.monotonic() + timeout_s
    while True:
        bus.send_goals(bus.prepare_goals(target), read_positions=True)
        q = bus.collect_positions()
        if np.abs(q - target).max() < 0.01 or time.monotonic() > deadline:
            return q
        time.sleep(0.005)


def test_split_cycle_moves_the_servos_and_reads_what_a_plain_read_reads(bus, emu):
    bus.verify()
    assert bus.fast_read  # the block path is the one under test
    bus.configure()
    with bus.torque():
        q0 = bus.read_present_positions()
        target = np.clip(q0 + 0.1, bus.lower, bus.upper)
        q = move_with_split_cycles(bus, target)
        np.testing.assert_allclose(q, target, atol=0.01)
        time.sleep(0.3)  # settled: both kinds of read see the same pose
        bus.send_goals(bus.prepare_goals(target), read_positions=True)
        np.testing.assert_allclose(bus.collect_positions(), bus.read_present_positions(), atol=0.002)
        ticks = bus.prepare_goals(target).ticks
        record = emu.goal_record()
        assert [record[j.servo_id][-1][1] for j in bus.joints] == ticks.tolist()


def test_prepared_goals_are_clamped_and_checked_before_anything_is_sent(bus, emu):
    bus.verify()
    emu.clear_goal_record()
    goals = bus.prepare_goals(np.full(len(bus.joints), 10.0))
    assert goals.clamped.all()
    assert (goals.ticks == [j.tick_high for j in bus.joints]).all()
    with pytest.raises(InputError, match="NaN"):
        bus.prepare_goals(np.full(len(bus.joints), np.nan))
    assert all(not r for r in emu.goal_record().values())  # preparing sends nothing


def test_an_open_read_gives_way_to_any_other_transaction(bus):
    bus.verify()
    q0 = bus.read_present_positions()
    bus.send_goals(bus.prepare_goals(q0), read_positions=True)
    # another transaction before the read was collected: it settles the read first (no PORT_BUSY)
    assert bus.read_register(bus.joints[0].name, "torque_enable") == 0
    np.testing.assert_allclose(bus.collect_positions(), q0, atol=0.002)  # read again, still right
    with pytest.raises(RuntimeError, match="without a read"):
        bus.collect_positions()


def test_a_servo_missing_from_a_split_read_is_named(bus, emu):
    bus.verify()
    q0 = bus.read_present_positions()
    emu.remove_servo(7)
    bus.send_goals(bus.prepare_goals(q0), read_positions=True)
    with pytest.raises(BusCommError) as info:
        bus.collect_positions()
    assert info.value.servo_ids == (7,)
    emu.restore_servo(7)
    np.testing.assert_allclose(bus.read_present_positions(), q0, atol=0.002)


def test_emulator_advances_physics_only_until_it_is_told(joints20):
    server = BusServer([ServoSetup(j.servo_id) for j in joints20], wire_timing=True, now=0.0)
    behind = time.monotonic() - 0.01  # 10 ms behind
    for servo in server.servos.values():
        servo.set("torque_enable", 1)
        servo.last_update = behind
    server.advance(time.monotonic() - 1.0)  # a deadline already past: nothing is done
    assert all(s.last_update == behind for s in server.servos.values())
    # compared with the clock before the call, not after it: a loaded CI machine once spent more than
    # 5 ms between the first servo's update and the assertion
    before = time.monotonic()
    server.advance(before + 1.0)
    assert all(s.last_update >= before for s in server.servos.values())
