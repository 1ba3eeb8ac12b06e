"""The twin as the emulator's plant: one :class:`JointChannel` per servo on a shared :class:`TwinWorld`.

``make_plant`` is the factory the emulator process imports (``keyrobot.twin.plant:make_plant``,
named by :func:`keyrobot.twin.twin_plant_spec`); servo units (ticks, ticks/s, A) are converted
here with the robot config's sign, offset and the model's ticks per radian, current from the
actuator's torque through the model's torque constant.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from keyrobot.dynamixel.control_table import ServoModel
from keyrobot.dynamixel.emulator.plant import Drive
from keyrobot.dynamixel.joints import resolve_joints
from keyrobot.errors import InputError
from keyrobot.robot_config import load_robot_config
from keyrobot.twin.start import load_scene_motion, start_qpos, twin_scene
from keyrobot.twin.world import TwinWorld

IN_PACKET_LAG_STEPS = 25  # a packet finding the world further behind (50 ms: a starved loop) steps it first


class JointChannel:
    """One servo's plant: its joint ``j`` of the world, in servo units."""

    def __init__(self, world: TwinWorld, j: int) -> None:
        self.world, self.j = world, j
        self._tpr = float(world.tpr[j])
        self._centre = float(world.centre[j])
        self._sign = float(world.sign[j])
        self._kt = world.joints[j].model.torque_constant

    @property
    def position(self) -> float:
        """Present position [ticks]."""
        return self.world.ticks[self.j]

    @property
    def velocity(self) -> float:
        """Present velocity [ticks/s]."""
        return self.world.ticks_per_s[self.j]

    @property
    def current(self) -> float:
        """Motor current [A] in the servo's direction: actuator torque over the torque constant."""
        return self.world.current[self.j]

    @property
    def stalled(self) -> bool:
        """The joint is blocked where it is."""
        return bool(self.world.locked[self.j])

    @stalled.setter
    def stalled(self, on: bool) -> None:
        self.world.lock(self.j, bool(on))

    def _radians(self, ticks: float) -> float:
        return (ticks - self._centre) * self._sign / self._tpr

    def drive(self, drive: Drive) -> None:
        """Hand the firmware's commands to the joint (force limit: Current Limit x torque constant)."""
        force = float(self.world.force_mjcf[self.j])
        if self._kt is not None and drive.max_current > 0:
            force = min(force, drive.max_current * self._kt)
        self.world.set_drive(
            self.j, drive.torque_on, self._radians(drive.goal), drive.max_velocity / self._tpr,
            drive.max_acceleration / self._tpr, p_gain=drive.p_gain, i_gain=drive.i_gain, d_gain=drive.d_gain,
            p_default=drive.p_default, force_limit=force,
        )  # fmt: skip

    def set_goal(self, goal: float) -> None:
        """A new Goal Position [ticks]."""
        self.world.goal[self.j] = self._radians(goal)

    def advance(self, now: float, span: float) -> None:
        """Catch the shared world up when it is ``IN_PACKET_LAG_STEPS`` steps behind ``now``; otherwise the
        emulator's loop steps it between packets, which keeps the packet path short."""
        world = self.world
        if now - world.t0 - world.steps * world.dt > IN_PACKET_LAG_STEPS * world.dt:
            world.step_to(now)

    def place(self, position: float) -> None:
        """Ignored: a joint of the twin is where the physics put it."""


class TwinPlant:
    """The plant of every servo on the twin's bus."""

    def __init__(self, world: TwinWorld) -> None:
        self.world = world
        self._by_id = {j.servo_id: k for k, j in enumerate(world.joints)}

    def attach(self, servo_id: int, model: ServoModel, position: float | None, now: float) -> JointChannel:
        """The channel of the joint whose servo has ``servo_id`` (its model must be the config's)."""
        if servo_id not in self._by_id:
            raise InputError(
                f"servo id {servo_id} is no joint of the twin's robot; its ids: {sorted(self._by_id)}"
            )
        j = self._by_id[servo_id]
        if self.world.joints[j].model.name != model.name:
            raise InputError(f"servo id {servo_id}: the bus emulates a {model.name}, the robot config a "
                             f"{self.world.joints[j].model.name}")  # fmt: skip
        self.world.on_bus[j] = True
        return JointChannel(self.world, j)

    def next_due(self) -> float:
        """When the next 2 ms step is due."""
        return self.world.next_due()

    def step_to(self, now: float) -> None:
        """Step the world to the wall clock."""
        self.world.step_to(now)

    def control(self, command: str, *args: Any) -> Any:
        """``pose``, ``stats``, ``reset_stats``, ``recording`` (times [s], qpos rows), ``joints`` (per joint: torque,
        goal, setpoint, position [rad], actuator torque [N m], kp), ``release`` (the harness lets go), ``hang``
        (lift [m], default 0.05: the harness holds the base that high above its start for good)."""
        w = self.world
        w.step_to(time.monotonic())
        if command == "pose":
            return w.pose()
        if command == "stats":
            return w.stats()
        if command == "reset_stats":
            return w.reset_stats()
        if command == "recording":
            return np.asarray(w.rec_t), np.asarray(w.rec_q)
        if command == "joints":
            return {"torque": w.torque.tolist(), "goal_rad": w.goal.tolist(), "setpoint_rad": w.prof_q.tolist(),
                    "position_rad": w.data.qpos[w.qadr].tolist(), "torque_nm": w.data.actuator_force[w.act].tolist(),
                    "kp": w.model.actuator_gainprm[w.act, 0].tolist()}  # fmt: skip
        if command == "release":
            w.held = w.hanging = False
            return None
        if command == "hang":
            w.hang(float(args[0]) if args else 0.05)
            return None
        raise ValueError(
            f"the twin has no command '{command}'; it has: pose, stats, reset_stats, recording, joints, release, hang"
        )

    def close(self) -> None:
        """Close the viewer."""
        self.world.close()


def make_plant(
    robot: str, scene: str | None = None, start: str = "stand", view: bool = False, record: bool = True,
    timestep: float = 0.002, harness: bool = True,
) -> TwinPlant:  # fmt: skip
    """The twin of robot config ``robot`` in the scene of motion ``scene`` (floor alone when None);
    ``harness`` False: the base is free from the start (a limp robot falls)."""
    config = load_robot_config(robot)
    motion = load_scene_motion(scene)
    built = twin_scene(config, motion)
    qpos = start_qpos(built, motion, start)
    world = TwinWorld(built, qpos, resolve_joints(config), timestep=timestep, record=record)
    if view:
        world.open_viewer()
    world.held = harness
    world.t0 = time.monotonic()
    world.steps = 0
    return TwinPlant(world)
