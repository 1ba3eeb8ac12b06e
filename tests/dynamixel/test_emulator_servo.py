"""The emulated servos in-process: access rules, instructions, physics and faults (no pty)."""

from __future__ import annotations

import pytest

from keyrobot.dynamixel.emulator.server import BusServer, ServoSetup
from keyrobot.dynamixel.emulator.servo import PUBLISHED, EmulatedServo, PhysicsOptions
from keyrobot.dynamixel.models import MODELS
from keyrobot.dynamixel.protocol import BROADCAST_ID, PacketParser, build_instruction, parse_packet


def server(n: int = 3, **kw) -> BusServer:
    setups = [ServoSetup(i, **kw) for i in range(1, n + 1)]
    return BusServer(setups, physics=PhysicsOptions(overload_after_s=0.1), now=0.0)


def send(srv: BusServer, packet: bytes, now: float = 100.0) -> list:
    replies = []
    for p in srv.parser.feed(packet):
        replies += [parse_packet(raw) for _, raw in srv.handle(p, now)]
    return replies


def write(sid: int, address: int, data: bytes) -> bytes:
    return build_instruction(sid, 0x03, address.to_bytes(2, "little") + data)


def read(sid: int, address: int, length: int) -> bytes:
    return build_instruction(sid, 0x02, address.to_bytes(2, "little") + length.to_bytes(2, "little"))


def test_read_only_register_refused_with_access_error():
    srv = server()
    (r,) = send(srv, write(1, 0, b"\x01\x00"))  # model number
    assert r.error == 7


def test_eeprom_write_with_torque_on_refused_then_allowed_with_torque_off():
    srv = server()
    assert send(srv, write(1, 64, b"\x01"))[0].error == 0
    assert send(srv, write(1, 11, b"\x01"))[0].error == 7  # operating mode (EEPROM)
    assert send(srv, write(1, 64, b"\x00"))[0].error == 0
    assert send(srv, write(1, 11, b"\x01"))[0].error == 0
    assert srv.servos[1].get("operating_mode") == 1


def test_out_of_range_and_partial_writes():
    srv = server()
    assert send(srv, write(1, 64, b"\x02"))[0].error == 4  # torque enable 0..1
    assert send(srv, write(1, 118, b"\x00\x00"))[0].error == 5  # second half of goal position
    assert send(srv, write(1, 116, (5000).to_bytes(4, "little")))[0].error == 4  # beyond max position limit
    assert send(srv, write(1, 400, b"\x00"))[0].error == 7  # outside the table


def test_read_returns_control_table_bytes():
    srv = server()
    (r,) = send(srv, read(2, 0, 8))
    # model number 1020, model information (4 B), firmware 46 at address 6, ID 2 at address 7
    assert (r.servo_id, r.error, r.params) == (2, 0, bytes([0xFC, 0x03, 0, 0, 0, 0, 46, 2]))


def test_reg_write_waits_for_action():
    srv = server()
    send(srv, write(1, 64, b"\x01"))
    send(srv, build_instruction(1, 0x04, (116).to_bytes(2, "little") + (2100).to_bytes(4, "little")))
    assert srv.servos[1].get("goal_position") == 2048
    assert srv.servos[1].get("registered_instruction") == 1
    assert send(srv, build_instruction(BROADCAST_ID, 0x05)) == []
    assert srv.servos[1].get("goal_position") == 2100
    assert srv.servos[1].get("registered_instruction") == 0


def test_sync_write_and_bulk_write_reach_each_servo():
    srv = server()
    params = (104).to_bytes(2, "little") + (4).to_bytes(2, "little")
    for sid in (1, 2, 3):
        params += bytes([sid]) + (10 * sid).to_bytes(4, "little")
    assert send(srv, build_instruction(BROADCAST_ID, 0x83, params)) == []
    assert [srv.servos[i].get("goal_velocity") for i in (1, 2, 3)] == [10, 20, 30]
    bulk = bytes([1]) + (65).to_bytes(2, "little") + (1).to_bytes(2, "little") + b"\x01"
    bulk += bytes([3]) + (104).to_bytes(2, "little") + (4).to_bytes(2, "little") + (7).to_bytes(4, "little")
    send(srv, build_instruction(BROADCAST_ID, 0x93, bulk))
    assert srv.servos[1].get("led") == 1 and srv.servos[3].get("goal_velocity") == 7


def test_broadcast_ping_answers_in_id_order():
    srv = server(4)
    replies = send(srv, build_instruction(BROADCAST_ID, 0x01))
    assert [r.servo_id for r in replies] == [1, 2, 3, 4]


def test_status_return_level_zero_answers_only_ping():
    srv = server()
    send(srv, write(1, 68, b"\x00"))
    assert send(srv, read(1, 132, 4)) == []
    assert len(send(srv, build_instruction(1, 0x01))) == 1


def test_corrupted_packet_gets_no_reply():
    srv = server()
    bad = bytearray(read(1, 132, 4))
    bad[-1] ^= 0xFF
    assert send(srv, bytes(bad)) == []
    assert srv.parser.crc_errors == 1


def test_unknown_instruction_gets_instruction_error():
    assert send(server(), build_instruction(1, 0x42))[0].error == 2


def test_reply_is_byte_stuffed():
    srv = server()
    srv.servos[1].set("homing_offset", 0)
    srv.servos[1].memory[24:28] = bytes([0xFF, 0xFF, 0xFD, 0x00])  # moving threshold bytes, forced
    raw = srv.handle(PacketParser().feed(read(1, 24, 4))[0], 100.0)[0][1]
    assert bytes([0xFF, 0xFF, 0xFD, 0xFD]) in raw[7:]
    assert parse_packet(raw).params == bytes([0xFF, 0xFF, 0xFD, 0x00])


def test_motion_follows_goal_within_the_profile_velocity():
    srv = server(1)
    s = srv.servos[1]
    send(srv, write(1, 112, (100).to_bytes(4, "little")), now=0.0)  # 100 x 0.229 rpm = 2.398 rad/s
    send(srv, write(1, 64, b"\x01"), now=0.0)
    send(srv, write(1, 116, (3048).to_bytes(4, "little")), now=0.0)
    s.update(0.5)
    moved = s.position - 2048
    expected = 100 * 0.229 / 60 * 4096 * 0.5  # ticks in 0.5 s at the profile velocity
    assert abs(moved - expected) < 5
    assert s.get("present_velocity") == 100 and s.get("moving") == 1
    s.update(3.0)
    assert s.get("present_position") == 3048 and s.get("moving") == 0


def test_overload_after_a_sustained_stall_then_reboot_clears():
    srv = server(1)
    s = srv.servos[1]
    s.stalled = True
    send(srv, write(1, 64, b"\x01"), now=0.0)
    send(srv, write(1, 116, (2500).to_bytes(4, "little")), now=0.0)
    s.update(0.05)
    assert s.hardware_error == 0 and s.get("present_current") > 1000
    s.update(0.5)
    assert s.hardware_error == 0x20 and not s.torque_on
    (r,) = send(srv, read(1, 132, 4), now=0.5)
    assert r.error == 0x80  # alert bit
    assert send(srv, write(1, 64, b"\x01"), now=0.5)[0].error == 0x81  # torque on refused, alert
    send(srv, build_instruction(1, 0x08), now=0.6)
    assert s.hardware_error == 0 and not s.torque_on


def test_temperature_rises_under_load():
    srv = server(1)
    s = srv.servos[1]
    s.stalled = True
    send(srv, write(1, 64, b"\x01"), now=0.0)
    send(srv, write(1, 116, (2500).to_bytes(4, "little")), now=0.0)
    t0 = s.temperature
    s.update(0.09)
    assert s.temperature > t0 + 0.1


def test_bus_watchdog_trips_and_refuses_goals_until_cleared():
    srv = server(1)
    s = srv.servos[1]
    send(srv, write(1, 98, b"\x05"), now=0.0)  # 100 ms
    send(srv, write(1, 64, b"\x01"), now=0.0)
    send(srv, write(1, 116, (2100).to_bytes(4, "little")), now=0.05)
    s.update(0.3)
    assert s.get("bus_watchdog") == -1
    assert send(srv, write(1, 116, (2200).to_bytes(4, "little")), now=0.31)[0].error == 4
    send(srv, write(1, 98, b"\x00"), now=0.32)
    assert send(srv, write(1, 116, (2200).to_bytes(4, "little")), now=0.33)[0].error == 0


def test_factory_reset_keeps_id_with_option_1():
    srv = server()
    send(srv, write(2, 9, b"\x05"))
    send(srv, build_instruction(2, 0x06, b"\x01"))
    assert srv.servos[2].get("return_delay_time") == 250 and srv.servos[2].servo_id == 2


def test_servo_on_another_baud_does_not_hear():
    srv = BusServer([ServoSetup(1, baud=57600), ServoSetup(2, baud=1_000_000)])
    srv.host_baud = 1_000_000
    replies = send(srv, build_instruction(BROADCAST_ID, 0x01))
    assert [r.servo_id for r in replies] == [2]


def test_wire_time_schedule():
    srv = server(2)
    srv.wire_timing = True
    srv.host_baud = 1_000_000
    srv.bus_free = 0.0
    for s in srv.servos.values():
        s.set("return_delay_time", 0)
    request = read(1, 132, 4)
    packet = srv.parser.feed(request)[0]
    replies = srv.handle(packet, 10.0)
    ((t, raw),) = srv.schedule(len(request), replies, 10.0)
    assert abs(t - (10.0 + (len(request) + len(raw)) * 10e-6)) < 1e-9


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.name)
def test_every_published_register_shows_the_physical_state_when_read(model):
    # The present-value registers are written lazily, in runs of adjacent registers: each one
    # must still land at its own address with its own width, for every model's layout.
    servo = EmulatedServo(1, model, now=0.0)
    servo.position, servo.velocity, servo.temperature, servo.effort = 700.0, 0.0, 41.4, 0.0
    servo.update(5.0)  # torque off: the model holds position and cools a little
    expected = {"present_position": 700, "present_velocity": 0, "moving": 0}
    for name, value in expected.items():
        if model.has(name):
            assert servo.get(name) == value, name
    if model.has("present_temperature"):
        assert servo.get("present_temperature") == round(servo.temperature)
    if model.has("realtime_tick"):
        assert servo.get("realtime_tick") == 5000
    reg = model.register("present_position")
    error, raw = servo.read(reg.address, reg.size, 5.0)
    assert error == 0 and reg.decode(raw) == 700
    # nothing outside the published registers changed
    published = {(r.address + k) for r in model.registers if r.name in PUBLISHED for k in range(r.size)}
    fresh = EmulatedServo(1, model, now=0.0)
    fresh.update(5.0)
    fresh.get("id")
    differs = {a for a in range(servo.size) if servo.memory[a] != fresh.memory[a]}
    assert differs <= published
