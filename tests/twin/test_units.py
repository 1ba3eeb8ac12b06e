"""The twin's small parts: the gain mapping, the gap figure, the plant's checks, the world in-process."""

from __future__ import annotations

import time

import numpy as np
import pytest

from keyrobot.dynamixel.emulator.plant import Drive
from keyrobot.dynamixel.models import model_by_name
from keyrobot.errors import InputError
from keyrobot.twin.gains import actuator_gains
from keyrobot.twin.gap import sim_gap
from keyrobot.twin.plant import make_plant


def test_stock_p_gain_is_the_mjcf_kp_and_gains_scale_linearly():
    assert actuator_gains(21.1, 0.0, 800, 0, 0, 800).kp == pytest.approx(21.1)
    assert actuator_gains(21.1, 0.0, 400, 0, 0, 800).kp == pytest.approx(10.55)
    g = actuator_gains(21.1, 0.0, 800, 640, 160, 800)
    assert g.kv == pytest.approx(3.376 * 160 / 16 * 0.001)  # 3.376 N m/rad per KPP unit, KPD = D/16, 1 ms
    assert g.ki == pytest.approx(3.376 * 640 / 65536 / 0.001)


def test_xm430_torque_constant_from_stall_torque_and_current():
    assert model_by_name("XM430-W350").torque_constant == pytest.approx(4.1 / 2.3)
    assert model_by_name("XL-320").torque_constant is None


def test_gap_is_rms_and_worst_joint_of_measured_minus_simulated():
    times = np.arange(0.0, 1.0001, 0.002)
    simulated = np.stack([np.sin(times), np.zeros_like(times)], axis=1)
    slots = np.arange(0, 125)
    measured = np.stack([np.sin(slots / 125.0), np.zeros(125)], axis=1)
    measured[:, 1] += 0.01
    measured[10, 1] = 0.05
    measured[3] = np.nan  # a cycle without a read is left out
    log = {"joint_names": np.array(["a", "b"]), "slot": slots, "rate_hz": 125.0, "measured": measured}
    gap = sim_gap(log, times, simulated)
    assert gap["compared_cycles"] == 124
    assert gap["worst_joint"] == "b" and gap["worst_error_rad"] == pytest.approx(0.05)
    assert gap["worst_time_s"] == pytest.approx(10 / 125.0)
    assert gap["per_joint_rms_rad"]["a"] < 1e-6
    expected_b = np.sqrt((123 * 0.01**2 + 0.05**2) / 124)
    assert gap["per_joint_rms_rad"]["b"] == pytest.approx(expected_b)
    assert gap["rms_rad"] == pytest.approx(np.sqrt(expected_b**2 / 2), rel=1e-6)


def test_start_states_without_a_scene_motion_are_refused():
    with pytest.raises(InputError, match="--start first_frame needs --scene"):
        make_plant("op3", start="first_frame")
    with pytest.raises(InputError, match="allowed: stand, first_frame, seated"):
        make_plant("op3", start="lying")


@pytest.fixture(scope="module")
def plant():
    return make_plant("op3", record=False)


def test_a_servo_id_the_robot_lacks_is_refused(plant):
    with pytest.raises(InputError, match="servo id 42 is no joint"):
        plant.attach(42, model_by_name("XM430-W350"), None, time.monotonic())
    with pytest.raises(InputError, match="the bus emulates a XL-320"):
        plant.attach(1, model_by_name("XL-320"), None, time.monotonic())


def test_torque_on_holds_and_the_harness_lets_go_only_when_every_servo_has_torque(plant):
    world = plant.world
    xm = model_by_name("XM430-W350")
    channels = [plant.attach(j.servo_id, xm, None, 0.0) for j in world.joints]
    for c in channels[:-1]:
        c.drive(Drive(torque_on=True, goal=c.position, max_current=3.2))
    assert world.held
    channels[-1].drive(Drive(torque_on=True, goal=channels[-1].position, max_current=3.2))
    assert not world.held
    start = np.array(world.data.qpos[world.qadr])
    for _ in range(250):  # 0.5 s standing on its own
        world._step()
    world._publish()
    assert world.pose()["tilt_rad"] < 0.05
    np.testing.assert_allclose(world.data.qpos[world.qadr], start, atol=0.05)  # held, within its compliance
    knee = world.scene.joint_names.index("l_knee")
    assert abs(channels[knee].current) > 0.05  # the knee carries the body


def test_a_hung_robot_stays_in_the_harness_with_its_feet_off_the_floor_and_its_joints_unloaded(plant):
    world = plant.world
    xm = model_by_name("XM430-W350")
    plant.control("hang", 0.05)
    channels = [plant.attach(j.servo_id, xm, None, 0.0) for j in world.joints]
    for c in channels:
        c.drive(Drive(torque_on=True, goal=c.position, max_current=3.2))
    assert world.held  # every servo has torque, and the harness still holds
    for _ in range(250):
        world._step()
    world._publish()
    pose = world.pose()
    assert abs(pose["height_m"] - world.start_height - 0.05) < 1e-9 and pose["tilt_rad"] < 1e-6
    knee = world.scene.joint_names.index("l_knee")
    assert abs(channels[knee].current) < 0.05  # nothing to carry
    plant.control("release")
    assert not world.held


class FakeViewer:
    """Stands in for MuJoCo's passive viewer window (no display here): counts syncs, can be closed by the user."""

    def __init__(self, model, data) -> None:
        self.model, self.data, self.syncs, self.closed, self.running = model, data, 0, False, True

    def is_running(self) -> bool:
        return self.running

    def sync(self) -> None:
        self.syncs += 1

    def close(self) -> None:
        self.closed = True


def test_view_syncs_the_window_at_most_60_times_a_second_and_survives_the_user_closing_it(monkeypatch):
    import mujoco.viewer

    opened: list[FakeViewer] = []
    monkeypatch.setattr(
        mujoco.viewer, "launch_passive", lambda m, d: opened.append(FakeViewer(m, d)) or opened[-1]
    )
    plant = make_plant("op3", view=True, record=False)
    world = plant.world
    assert len(opened) == 1 and opened[0].data is world.data
    t0 = world.t0
    for k in range(1, 501):  # one simulated second, stepped in 2 ms calls
        plant.step_to(t0 + k * 0.002)
    viewer = opened[0]
    assert 30 <= viewer.syncs <= 61, viewer.syncs
    viewer.running = False  # the user closed the window: the bus keeps stepping, the viewer is let go
    plant.step_to(t0 + 1.1)
    assert world.viewer is None and world.steps > 500
    plant.close()
    assert not viewer.closed  # already gone: nothing to close
