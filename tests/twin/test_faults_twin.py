"""The servo firmware's protections on the twin: overload and heating from the simulated actuator's torque."""

from __future__ import annotations

import time

from keyrobot.dynamixel.bus import DynamixelBus
from keyrobot.dynamixel.emulator import PhysicsOptions
from keyrobot.twin import twin_bus


def test_a_blocked_joint_pushing_at_full_torque_heats_and_trips_overload(op3):
    sid = 4  # l_sho_roll
    with (
        twin_bus(op3, physics=PhysicsOptions(overload_after_s=0.2)) as emu,
        DynamixelBus(emu.port, op3) as bus,
    ):
        present = bus.read_register(sid, "present_position")
        bus.write_register(sid, "goal_position", present)
        bus.write_register(sid, "torque_enable", 1)
        emu.stall(sid)  # the arm is blocked where it hangs: the actuator pushes against it
        cool = emu.state(sid)["temperature"]
        bus.write_register(
            sid, "goal_position", present - 300
        )  # 0.46 rad away: kp x error beyond the 5 N m range
        time.sleep(0.05)
        current = abs(bus.read_register(sid, "present_current")) * 0.00269  # A
        deadline = time.monotonic() + 3.0
        while not bus.read_register(sid, "hardware_error_status") and time.monotonic() < deadline:
            time.sleep(0.02)
        assert bus.read_register(sid, "hardware_error_status") == 0x20  # overload, from the simulated load
        assert bus.read_register(sid, "torque_enable") == 0
        assert current > 0.9 * 2.3  # 5 N m / 1.78 N m/A = 2.8 A, above 90 % of the 2.3 A stall current
        assert emu.state(sid)["temperature"] > cool + 0.1  # heated by (I / I_stall)^2
