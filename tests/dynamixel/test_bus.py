"""DynamixelBus against the emulated bus: verify, configure, torque, streaming, registers, scan."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from checks import check_hold_and_move, check_reads, check_register_round_trip, check_verify

from keyrobot.dynamixel.bus import DynamixelBus
from keyrobot.dynamixel.emulator import ServoSetup, emulated_bus
from keyrobot.dynamixel.joints import BusSettings, JointSpec
from keyrobot.dynamixel.records import BusCommError
from keyrobot.errors import CommError, ConfigError, InputError, ServoMismatchError


class Robot:
    """A RobotConfig-shaped stand-in: ``.joints`` and ``.bus``."""

    def __init__(self, joints, **bus):
        self.joints = tuple(joints)
        self.bus = BusSettings(**bus)


def test_shared_checks_pass_on_the_emulator(bus):
    check_verify(bus)
    check_reads(bus)
    check_register_round_trip(bus)
    check_hold_and_move(bus)


def test_verify_records_firmware_and_enables_fast_reads(bus):
    assert not bus.fast_read
    bus.verify()
    assert bus.firmware[1] == 46 and bus.fast_read


def test_verify_names_every_wrong_and_missing_servo(joints20):
    setups = [ServoSetup(j.servo_id, "XL430-W250" if j.servo_id == 5 else j.model) for j in joints20]
    with (
        emulated_bus([s for s in setups if s.servo_id != 9]) as emu,
        DynamixelBus(emu.port, joints20) as bus,
        pytest.raises(ServoMismatchError) as info,
    ):
        bus.verify()
    message = str(info.value)
    assert "servo 5 (r_el): model number 1060 (XL430-W250), configured XM430-W350 (1020)" in message
    assert "servo 9 (r_hip_roll): no answer (expected XM430-W350)" in message


def test_configure_writes_the_config_into_the_servos(joints20):
    robot = Robot(joints20, baud=1_000_000, return_delay_us=4, watchdog_ms=100)
    with emulated_bus(robot) as emu, DynamixelBus(emu.port, robot) as bus:
        emu.set_register(4, "drive_mode", 5)  # reverse direction + time-based profile, left by someone
        bus.configure()
        j = bus.joints[3]
        assert emu.register(j.servo_id, "drive_mode") == 0
        assert emu.register(j.servo_id, "operating_mode") == 3
        assert emu.register(j.servo_id, "return_delay_time") == 2
        assert emu.register(j.servo_id, "min_position_limit") == j.tick_low
        assert emu.register(j.servo_id, "max_position_limit") == j.tick_high
        assert emu.register(j.servo_id, "profile_velocity") == round(3.0 / (0.229 * 2 * math.pi / 60))
        assert emu.register(j.servo_id, "profile_acceleration") == round(
            20.0 / (214.577 * 2 * math.pi / 3600)
        )
        # the watchdog is left off: a slow setup must not trip it; playback arms it as streaming begins
        assert [emu.register(i, "bus_watchdog") for i in bus.servo_ids] == [0] * len(bus.servo_ids)
        assert emu.register(j.servo_id, "torque_enable") == 0
        bus.set_watchdog(100)  # every servo at once (one Sync Write), read back
        assert [emu.register(i, "bus_watchdog") for i in bus.servo_ids] == [5] * len(bus.servo_ids)


def test_torque_block_switches_off_even_on_error(bus, emu):
    with pytest.raises(RuntimeError), bus.torque():
        assert emu.register(1, "torque_enable") == 1
        raise RuntimeError("boom")
    assert emu.register(1, "torque_enable") == 0


def test_goal_positions_are_recorded_in_ticks(bus, emu):
    emu.clear_goal_record()
    q = np.linspace(-0.5, 0.5, 20)
    with bus.torque():
        clamped = bus.write_goal_positions(q)
    assert not clamped.any()
    record = emu.goal_record()
    expected = np.rint(2048 + q * 4096 / (2 * math.pi)).astype(int)
    assert [record[sid][-1][1] for sid in range(1, 21)] == expected.tolist()


def test_sign_and_offset_reach_the_wire():
    joints = [JointSpec("a", 1, sign=-1, offset_ticks=100), JointSpec("b", 2, sign=1, offset_ticks=-50)]
    with emulated_bus(joints) as emu, DynamixelBus(emu.port, joints) as bus:
        bus.write_goal_positions([0.1, 0.1])
        record = emu.goal_record()
        tpr = 4096 / (2 * math.pi)
        assert (record[1][-1][1], record[2][-1][1]) == (round(2148 - 0.1 * tpr), round(1998 + 0.1 * tpr))


def test_read_state_units(bus):
    state = bus.read_state()
    np.testing.assert_array_equal(state.voltage, np.full(20, 12.0))
    assert np.isfinite(state.current).all()
    np.testing.assert_array_equal(state.position, np.zeros(20))


def test_register_access_by_name(bus):
    assert bus.read_register("r_el", "model_number") == 1020
    assert bus.read_register(5, "id") == 5
    with pytest.raises(
        InputError, match=r"servo 1 \(r_sho_pitch\): XM430-W350 register 'present_position' is read-only"
    ):
        bus.write_register("r_sho_pitch", "present_position", 0)
    with pytest.raises(InputError, match=r"torque_enable=2 outside the register range 0..1"):
        bus.write_register("r_sho_pitch", "torque_enable", 2)
    with pytest.raises(InputError, match="no joint or servo id 'nose'"):
        bus.read_register("nose", "id")


def test_eeprom_write_with_torque_on_is_refused(bus):
    bus.set_torque(True)
    with pytest.raises(BusCommError) as info:
        bus.write_register("l_knee", "operating_mode", 1)
    assert info.value.error == 7 and info.value.servo_ids == (14,)
    assert "servo 14 (l_knee) refused WRITE operating_mode=1 (address 11): error 7 ACCESS" in str(info.value)
    assert isinstance(info.value, CommError) and isinstance(info.value, ConnectionError)
    bus.set_torque(False)
    bus.write_register("l_knee", "operating_mode", 3)


def test_mixed_models_use_bulk_reads_and_writes():
    joints = [JointSpec("a", 1), JointSpec("b", 2, model="XL-320"), JointSpec("c", 3, model="XL430-W250")]
    with emulated_bus(joints) as emu, DynamixelBus(emu.port, joints) as bus:
        bus.configure()
        with bus.torque():
            bus.write_goal_positions([0.2, 0.2, 0.2])
            deadline = time.monotonic() + 5
            while time.monotonic() < deadline:
                q = bus.read_present_positions()
                if np.abs(q - 0.2).max() < 0.01:
                    break
                time.sleep(0.01)
        np.testing.assert_allclose(q, 0.2, atol=0.01)
        assert emu.register(2, "goal_position") == round(512 + 0.2 * 1023 / math.radians(300))
        assert math.isnan(bus.read_state().current[2])


def test_scan_finds_servos_at_their_own_baud():
    setups = [
        ServoSetup(1, baud=57600),
        ServoSetup(2, baud=1_000_000),
        ServoSetup(3, model="XL-320", baud=1_000_000),
    ]
    joints = [JointSpec("a", 1), JointSpec("b", 2)]
    with emulated_bus(setups) as emu, DynamixelBus(emu.port, joints) as bus:
        found = bus.scan(ids=[1, 2, 3, 4], bauds=[57600, 1_000_000])
        assert [(r.baud, r.servo_id, r.model_name, r.joint, r.hardware_error) for r in found] == [
            (57600, 1, "XM430-W350", "a", 0),
            (1_000_000, 2, "XM430-W350", "b", 0),
            (1_000_000, 3, "XL-320", "", 0),
        ]
        assert [r.servo_id for r in bus.scan()] == [2, 3]  # broadcast ping at the bus baud
        with pytest.raises(InputError, match="baud 12345 is not a standard Dynamixel rate"):
            bus.scan(bauds=[12345])


def test_watchdog_trip_and_clear(bus, emu):
    with pytest.raises(InputError, match="multiple of 20 ms"):
        bus.set_watchdog(30)
    bus.set_torque(True)
    bus.set_watchdog(20)
    time.sleep(0.15)  # silence longer than 20 ms trips it
    assert bus.read_register(1, "bus_watchdog") == -1
    bus.set_watchdog(0)
    assert bus.read_register(1, "bus_watchdog") == 0
    bus.set_torque(False)


def test_close_switches_torque_off(emu, joints20):
    bus = DynamixelBus(emu.port, joints20).open()
    bus.set_torque(True)
    bus.close()
    assert emu.register(7, "torque_enable") == 0 and not bus.is_open


def test_constructor_validates():
    with pytest.raises(ConfigError, match="joints 'a' and 'b' share servo id 1"):
        DynamixelBus("/dev/null", [JointSpec("a", 1), JointSpec("b", 1)])
    with pytest.raises(InputError, match="baud 1234 is not a standard Dynamixel rate"):
        DynamixelBus("/dev/null", [JointSpec("a", 1)], baud=1234)
    with pytest.raises(ConfigError, match="outside the servo's Goal Position range"):
        DynamixelBus("/dev/null", [JointSpec("a", 1, min_position=-4.0)])


def test_opening_a_missing_port_is_a_comm_error():
    with pytest.raises(CommError, match="cannot open port '/nonexistent/tty'"):
        DynamixelBus("/nonexistent/tty", [JointSpec("a", 1)]).open()


def test_bus_settings_are_validated():
    joints = [JointSpec("a", 1)]
    with pytest.raises(ConfigError, match="Protocol 2.0 only"):
        DynamixelBus("/dev/null", Robot(joints, protocol=1.0))
    with pytest.raises(ConfigError, match="return_delay_us 3: must be even"):
        DynamixelBus("/dev/null", Robot(joints, return_delay_us=3))


def test_a_robot_config_from_the_loader_drives_the_emulator():
    from keyrobot.robot_config import load_robot_config

    robot = load_robot_config("op3")
    with emulated_bus(robot) as emu, DynamixelBus(emu.port, robot) as bus:
        assert bus.baud == robot.bus.baud == 2_000_000
        bus.configure()
        assert bus.joint_names == robot.joint_names
        j = bus.joint("l_knee")
        assert emu.register(j.servo_id, "min_position_limit") == j.tick_low
        assert emu.register(j.servo_id, "bus_watchdog") == 0
        np.testing.assert_allclose(bus.read_present_positions(), 0.0, atol=1e-12)


def test_default_latency_follows_the_port_kind(tmp_path, monkeypatch):
    from keyrobot.dynamixel import transport

    assert transport.default_latency_ms("/dev/pts/3") == 8.0
    assert transport.default_latency_ms(str(tmp_path / "ttyUSB7")) == 16.0  # no sysfs entry
    monkeypatch.setattr(transport, "adapter_latency_ms", lambda path: 1.0)
    assert transport.default_latency_ms("/dev/ttyUSB0") == 1.0


@pytest.mark.parametrize(("firmware", "fast"), [(44, False), (45, True)])
def test_fast_reads_only_with_firmware_that_has_them(firmware, fast):
    joints = [JointSpec("a", 1), JointSpec("b", 2)]
    setups = [ServoSetup(1, firmware=firmware), ServoSetup(2)]
    with emulated_bus(setups) as emu, DynamixelBus(emu.port, joints) as bus:
        bus.verify()
        assert bus.fast_read is fast
        np.testing.assert_allclose(bus.read_present_positions(), [0.0, 0.0])


def test_wire_timing_keeps_every_answer_with_the_default_return_delay(joints20):
    # 20 servos at 500 us return delay: a sync read takes > 13 ms of wire time at 1 Mbps
    with emulated_bus(joints20, wire_timing=True) as emu, DynamixelBus(emu.port, joints20) as bus:
        assert emu.register(1, "return_delay_time") == 250
        for fast in (False, True):
            bus._fast_preference = fast
            np.testing.assert_allclose(bus.read_present_positions(), np.zeros(20))
            assert bus.read_state().voltage.tolist() == [12.0] * 20
        assert bus.stats.failures == 0
