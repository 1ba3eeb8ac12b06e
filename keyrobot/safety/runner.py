"""Playback in simulation as on hardware: the shared command stream, held between command instants.

The command stream is built with ``keyrobot.streaming`` exactly as ``play`` builds
it: a settle at the start pose (the first frame, or the ``stand`` key-frame), the
``soft_start`` ramp from that pose to the first frame (``play`` ramps from the pose
it measures, which its gate holds to the report's start pose), then the motion
resampled at the streaming rate (``command_times`` + ``sample_positions``), clamped to the configured joint limits like
the servo bus clamps goals, and held constant between command instants
(zero-order hold, as servos receive goal positions). Physics runs at a fixed
time step with ``mujoco.rollout`` so no Python runs per step; every step's
state and sensor data are recorded for the checks.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np
from mujoco import rollout

from keyrobot.character.rotations import quat_to_matrix, yaw_of, yaw_quat
from keyrobot.errors import InputError
from keyrobot.motion import Motion
from keyrobot.robot_config import RobotConfig
from keyrobot.safety.options import STARTS
from keyrobot.safety.scene import FLOOR, Scene
from keyrobot.streaming import command_times, sample_positions, soft_start

_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


@dataclass
class Trace:
    """Everything recorded during one dry-run. N physics steps, J joints.

    Times are on the motion clock: 0 is the motion's first frame, the settle /
    soft start before it is negative.

    Attributes:
        dt: physics time step [s].
        t: (N,) time of the state after each step [s]; sensor rows are computed at ``t - dt``.
        qpos, qvel: (N, nq), (N, nv) states after each step.
        sensordata: (N, nsensordata) sensor values of each step.
        ctrl: (N, J) goal positions applied during each step (clamped) [rad].
        command_t: (K,) command instants [s]; command_q: (K, J) goals before clamping [rad].
        pre_time: length of the settle / soft start before the motion [s].
        soft_start: (start, end) of the soft-start ramp [s] (always streamed, as ``play`` does).
        z_offset: simulated minus planned base height once resting on the floor at the first frame [m].
        initial_qpos: the state the run starts from.
        start: the start procedure; start_pose: (J,) its joints [rad], where the soft start begins.
        settle_rows, ramp_rows: command rows of the settle and of the soft start.
        placement: how the first frame had to be lifted out of scene objects it penetrates.
    """

    dt: float
    t: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    sensordata: np.ndarray
    ctrl: np.ndarray
    command_t: np.ndarray
    command_q: np.ndarray
    pre_time: float
    soft_start: tuple[float, float]
    z_offset: float
    initial_qpos: np.ndarray
    placement: Placement
    start: str = "first_frame"
    start_pose: np.ndarray | None = None
    settle_rows: int = 0
    ramp_rows: int = 0


def _lowest_point(model: mujoco.MjModel, data: mujoco.MjData, geoms: np.ndarray) -> float:
    """Lowest world z [m] of the given geoms at the current kinematics."""
    lowest = np.inf
    for g in geoms:
        R = data.geom_xmat[g].reshape(3, 3)
        z, size, kind = data.geom_xpos[g, 2], model.geom_size[g], model.geom_type[g]
        if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            low = z - size[0]
        elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            low = z - abs(R[2, 2]) * size[1] - size[0]
        elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
            low = z - abs(R[2, 2]) * size[1] - size[0] * np.sqrt(max(0.0, 1 - R[2, 2] ** 2))
        elif kind == mujoco.mjtGeom.mjGEOM_BOX:
            low = z - np.abs(R[2, :]) @ size
        else:
            half = model.geom_aabb[g, 3:]
            low = z + R[2, :] @ model.geom_aabb[g, :3] - np.abs(R[2, :]) @ half
        lowest = min(lowest, float(low))
    return lowest


def robot_geoms(scene: Scene) -> np.ndarray:
    """Collision geoms of the robot's bodies."""
    m = scene.model
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in scene.bodies]
    return np.array(
        [
            g
            for g in range(m.ngeom)
            if m.geom_bodyid[g] in ids and (m.geom_contype[g] or m.geom_conaffinity[g])
        ]
    )


class Placement(NamedTuple):
    """A starting pose: ``qpos``; ``lift`` [m], how far it was raised out of the objects it is planned to rest on
    (a seat); ``depth`` [m], how deep the planned pose penetrated scene objects (0 when it penetrated nothing)
    and ``where`` (``body/object``) that was."""

    qpos: np.ndarray
    lift: float
    depth: float
    where: str


MAX_LIFT_M = 0.02  # never raise a start pose by more: deeper overlaps are left to the penetration check


def _object_penetrations(
    model: mujoco.MjModel, data: mujoco.MjData, geoms: np.ndarray
) -> list[tuple[float, str, str]]:
    """(distance [m], robot body, object or floor) of every robot-environment contact at the current state."""
    out = []
    for i in range(data.ncon):
        g1, g2 = data.contact.geom[i]
        if (g1 in geoms) == (g2 in geoms):
            continue
        robot, other = (g1, g2) if g1 in geoms else (g2, g1)
        other_body = model.geom_bodyid[other]
        name = model.body(other_body).name if other_body else model.geom(other).name
        out.append((float(data.contact.dist[i]), model.body(model.geom_bodyid[robot]).name, name))
    return out


def rest_on_floor(
    scene: Scene,
    data: mujoco.MjData,
    qpos: np.ndarray,
    to_floor: bool,
    supports: frozenset[tuple[str, str]] = frozenset(),
) -> Placement:
    """``qpos`` moved vertically so the robot rests on the floor (``to_floor``), then raised (at most
    ``MAX_LIFT_M``) out of the objects it is planned to rest on: ``supports`` holds (robot body, object) pairs."""
    model = scene.model
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, scene.base_body)
    zadr = model.jnt_qposadr[model.body_jntadr[base]] + 2
    qpos = qpos.copy()
    geoms = robot_geoms(scene)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    if to_floor:
        qpos[zadr] -= _lowest_point(model, data, geoms)
    floor_z = qpos[zadr]
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    initial = [p for p in _object_penetrations(model, data, geoms) if p[2] != FLOOR]
    for _ in range(3):
        resting = [p for p in _object_penetrations(model, data, geoms) if (p[1], p[2]) in supports]
        if not resting or min(resting)[0] >= -1e-4 or qpos[zadr] - floor_z >= MAX_LIFT_M:
            break
        qpos[zadr] = min(qpos[zadr] - min(resting)[0], floor_z + MAX_LIFT_M)
        data.qpos[:] = qpos
        mujoco.mj_forward(model, data)
    deepest = min(initial, default=(0.0, "", ""))
    return Placement(
        qpos,
        float(qpos[zadr] - floor_z),
        max(0.0, -deepest[0]),
        f"{deepest[1]}/{deepest[2]}" if deepest[1] else "",
    )


def _first_frame_qpos(
    scene: Scene, motion_q0: np.ndarray, root_pos: np.ndarray, root_quat: np.ndarray
) -> np.ndarray:
    model = scene.model
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, scene.base_body)
    jnt = model.body_jntadr[base]
    if jnt < 0 or model.jnt_type[jnt] != mujoco.mjtJoint.mjJNT_FREE:
        raise InputError(
            f"base body '{scene.base_body}' has no free joint: the dry-run needs a floating base"
        )
    qpos = model.qpos0.copy()
    adr = model.jnt_qposadr[jnt]
    qpos[adr : adr + 3] = root_pos
    qpos[adr + 3 : adr + 7] = root_quat
    qpos[scene.qpos_adr] = motion_q0
    return qpos


class CommandPlan(NamedTuple):
    """The goals a robot receives, one row per command period, as ``play`` streams them.

    ``times`` (K,) on the motion clock [s] (row i of the motion at i / rate, the settle and soft start
    before 0), ``goals`` (K, J) [rad] unclamped in config joint order, ``pre_time`` [s] (settle + soft
    start), ``ramp`` (start, end) of the soft start [s], ``start_pose`` (J,) [rad] the pose the soft start
    begins from, ``settle_rows`` and ``ramp_rows`` the number of rows of each.
    """

    times: np.ndarray
    goals: np.ndarray
    pre_time: float
    ramp: tuple[float, float]
    start_pose: np.ndarray
    settle_rows: int
    ramp_rows: int


def motion_rows(motion: Motion, joint_names: tuple[str, ...], rate_hz: float) -> np.ndarray:
    """(K, J) the motion resampled at ``rate_hz`` as playback resamples it (the last row is the last frame)."""
    order = [motion.joint_names.index(n) for n in joint_names]
    q = motion.joint_positions[:, order]
    t_motion = command_times(motion.duration, rate_hz)
    rows = np.asarray(sample_positions(motion.times - motion.times[0], q, t_motion), float)
    rows = rows.reshape(len(t_motion), len(order))
    rows[-1] = q[-1]
    return rows


def ramp_rows(start_pose: np.ndarray, first: np.ndarray, config: RobotConfig, rate_hz: float) -> np.ndarray:
    """(M, J) the soft start from ``start_pose`` to ``first`` as playback streams it: the start clamped to
    the limits, ``streaming.soft_start``, ending exactly on ``first``."""
    start = np.clip(np.asarray(start_pose, float), config.lower, config.upper)
    samples = np.asarray(soft_start(start, first, config.max_velocity, rate_hz).positions, float)
    if samples.shape[0] == 0 or not np.allclose(samples[-1], first):
        samples = np.vstack([samples, first])
    return samples


def plan_commands(
    motion: Motion,
    config: RobotConfig,
    scene: Scene,
    start_pose: np.ndarray,
    rate_hz: float,
    settle: float,
) -> CommandPlan:
    """The settle at ``start_pose`` (whole command periods), the soft start to the first frame, the motion.

    Every row is due one command period after the previous one, as on the bus, so the dry-run's goals
    are playback's goals row for row (``tests/safety/test_stream_match.py``).
    """
    motion_q = motion_rows(motion, scene.joint_names, rate_hz)
    ramp = ramp_rows(start_pose, motion_q[0], config, rate_hz)
    n_settle = round(settle * rate_hz)
    goals = np.vstack([np.repeat(np.asarray(start_pose, float)[None], n_settle, 0), ramp, motion_q])
    pre_rows = n_settle + len(ramp)
    times = (np.arange(len(goals)) - pre_rows) / rate_hz
    return CommandPlan(
        times, goals, pre_rows / rate_hz, (-len(ramp) / rate_hz, 0.0), np.asarray(start_pose, float),
        n_settle, len(ramp),
    )  # fmt: skip


def planned_supports(scene: Scene, motion: Motion) -> frozenset[tuple[str, str]]:
    """(robot body, object) pairs the first frame plans to rest on (an effector on ``chair.seat``)."""
    pairs: set[tuple[str, str]] = set()
    targets = np.asarray(motion.contact_targets)
    for c, effector in enumerate(motion.contact_names):
        target = targets[0, c]
        if target < 0 or motion.target_names[target] == "ground":
            continue
        obj = motion.target_names[target].split(".", 1)[0]
        pairs.update((scene.bodies[b], obj) for b in scene.effector_bodies.get(effector, []))
    return frozenset(pairs)


class Start(NamedTuple):
    """Initial state of a run: ``qpos``, ``z_offset`` (base height resting on the floor at the first frame minus
    the planned one [m]), ``pose`` (J,) the joints the run starts at (the soft start begins there) [rad],
    config joint order, and the ``placement`` of the first frame."""

    qpos: np.ndarray
    z_offset: float
    pose: np.ndarray
    placement: Placement


MAX_LEVEL_RAD = 0.1  # never rotate a start pose by more: a plan further off its soles is left as planned


def _grounded_feet(scene: Scene, motion: Motion) -> list[str]:
    """Foot effectors (with a sole polygon) planned on the ground at the first frame."""
    if "ground" not in motion.target_names:
        return []
    ground = motion.target_names.index("ground")
    first = np.asarray(motion.contact_targets)[0]
    return [
        effector
        for c, effector in enumerate(motion.contact_names)
        if first[c] == ground and effector in scene.foot_polygons
    ]


def level_on_soles(scene: Scene, data: mujoco.MjData, qpos: np.ndarray, feet: list[str]) -> np.ndarray:
    """``qpos`` rotated as a rigid body about the centre of the ``feet`` soles so that their mean sole normal
    is vertical: a robot put down on its feet stands on its soles, whatever tilt (a degree or two) the
    planned first frame's soles have. Rotations above ``MAX_LEVEL_RAD`` are not applied."""
    if not feet:
        return qpos
    model = scene.model
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    normals, centres = [], []
    for effector in feet:
        rotation = np.zeros(9)
        mujoco.mju_quat2Mat(rotation, data.sensor(f"foot_quat/{effector}").data)
        normals.append(rotation.reshape(3, 3)[:, 2])
        centres.append(data.sensor(f"foot_pos/{effector}").data.copy())
    normal = np.mean(normals, axis=0)
    normal /= np.linalg.norm(normal)
    axis = np.cross(normal, [0.0, 0.0, 1.0])
    angle = float(np.arctan2(np.linalg.norm(axis), normal[2]))
    if angle < 1e-6 or angle > MAX_LEVEL_RAD:
        return qpos
    turn = np.zeros(4)
    mujoco.mju_axisAngle2Quat(turn, axis / np.linalg.norm(axis), angle)
    matrix = np.zeros(9)
    mujoco.mju_quat2Mat(matrix, turn)
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, scene.base_body)
    adr = model.jnt_qposadr[model.body_jntadr[base]]
    out = qpos.copy()
    centre = np.mean(centres, axis=0)
    out[adr : adr + 3] = centre + matrix.reshape(3, 3) @ (qpos[adr : adr + 3] - centre)
    mujoco.mju_mulQuat(out[adr + 3 : adr + 7], turn, qpos[adr + 3 : adr + 7].copy())
    return out


def expected_first_pose(motion: Motion) -> np.ndarray:
    """(J,) [rad] the joints the robot holds at the first frame, in ``motion.joint_names`` order: with sag
    compensation the pose its load bends the commanded goals into (the retarget's plan), else the goals.

    The robot starts there, standing on its planned stance. Placed in the commanded (pre-bent) pose
    instead, its unloaded legs put the soles where that pose reaches and kept them there when the weight
    came on: op3/chair_sit stood 7.3 mm narrower and 2.6 mm further forward than planned on every frame,
    and a foot shifted toward the chair's front leg touched it before the motion began."""
    sag = motion.metadata.get("sag_compensation") or {}
    planned = sag.get("planned_joint_positions")
    if planned is None:
        return np.asarray(motion.joint_positions[0], float)
    first = np.asarray(planned[0], float)
    if first.shape != motion.joint_positions[0].shape or not np.all(np.isfinite(first)):
        return np.asarray(motion.joint_positions[0], float)
    return first


def initial_qpos(scene: Scene, motion: Motion, start: str) -> Start:
    """Where the robot starts: at the first frame (``first_frame``) or the ``stand`` key frame (``stand``)."""
    order = [motion.joint_names.index(n) for n in scene.joint_names]
    data = mujoco.MjData(scene.model)
    ground = motion.target_names.index("ground") if "ground" in motion.target_names else -2
    targets = np.asarray(motion.contact_targets)
    on_floor = bool(np.any(targets[0] == ground)) or targets.shape[1] == 0
    root_pos, root_quat = motion.root_position[0], motion.root_orientation[0]
    planned = _first_frame_qpos(scene, expected_first_pose(motion)[order], root_pos, root_quat)
    first = rest_on_floor(
        scene, data, level_on_soles(scene, data, planned, _grounded_feet(scene, motion)), on_floor,
        planned_supports(scene, motion),
    )  # fmt: skip
    base = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_BODY, scene.base_body)
    zadr = scene.model.jnt_qposadr[scene.model.body_jntadr[base]] + 2
    z_offset = float(first.qpos[zadr] - first.lift - root_pos[2])
    if start == "first_frame":  # placed in the pose the load gives, commanded the first frame's goals
        return Start(first.qpos, z_offset, motion.joint_positions[0, order].copy(), first)
    if start != "stand":
        raise InputError(f"start '{start}' is unknown; allowed: {', '.join(STARTS)}")
    if scene.stand_qpos is None:
        names = [scene.model.key(k).name for k in range(scene.model.nkey)]
        raise InputError(
            "--start stand needs a 'stand' keyframe in the robot MJCF or a [retarget.joints] mapping; "
            f"the MJCF has keyframes: {', '.join(names) or 'none'}"
        )
    qpos = scene.stand_qpos.copy()
    adr = zadr - 2
    qpos[adr : adr + 2] = root_pos[:2]
    yaw = yaw_quat(yaw_of(quat_to_matrix(root_quat)))  # the first frame's heading, about world z
    mujoco.mju_mulQuat(qpos[adr + 3 : adr + 7], yaw, qpos[adr + 3 : adr + 7].copy())
    return Start(rest_on_floor(scene, data, qpos, True).qpos, z_offset, qpos[scene.qpos_adr].copy(), first)


def simulate(
    scene: Scene,
    motion: Motion,
    config: RobotConfig,
    *,
    start: str = "first_frame",
    rate_hz: float = 125.0,
    timestep: float = 0.002,
    settle: float = 0.5,
    tail: float = 0.5,
    delay_cycles: int = 0,
    model: mujoco.MjModel | None = None,
    qpos0: np.ndarray | None = None,
) -> Trace:
    """Run the motion in simulation and record every step. ``model``/``qpos0`` override the scene's (robust variants)."""
    if not (timestep > 0 and np.isfinite(timestep)):
        raise InputError(f"timestep is {timestep} s, allowed: > 0")
    model = model if model is not None else scene.model
    model.opt.timestep = timestep
    begin = initial_qpos(scene, motion, start)
    qpos_init = begin.qpos if qpos0 is None else qpos0
    plan = plan_commands(motion, config, scene, begin.pose, rate_hz, settle)
    cmd_t, cmd_q, pre = plan.times, plan.goals, plan.pre_time
    steps = int(np.ceil((pre + float(cmd_t[-1]) + tail) / timestep - 1e-9))
    step_start = np.arange(steps) * timestep - pre
    index = np.searchsorted(cmd_t, step_start - delay_cycles / rate_hz + 1e-9, side="right") - 1
    goals = np.clip(cmd_q, config.lower, config.upper)
    ctrl_joint = goals[np.clip(index, 0, len(cmd_t) - 1)]
    if delay_cycles:
        ctrl_joint[index < 0] = goals[0]
    control = np.zeros((steps, model.nu))
    control[:, scene.actuator_ids] = ctrl_joint
    data = mujoco.MjData(model)
    data.qpos[:] = qpos_init
    data.ctrl[scene.actuator_ids] = ctrl_joint[0]
    mujoco.mj_forward(model, data)
    state0 = np.zeros(mujoco.mj_stateSize(model, _STATE))
    mujoco.mj_getState(model, data, state0, _STATE)
    state, sensordata = rollout.rollout(model, data, state0, control[None], nstep=steps)
    qadr = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_TIME)
    vadr = qadr + model.nq
    return Trace(
        dt=timestep,
        t=step_start + timestep,
        qpos=state[0, :, qadr:vadr],
        qvel=state[0, :, vadr : vadr + model.nv],
        sensordata=sensordata[0],
        ctrl=ctrl_joint,
        command_t=cmd_t,
        command_q=cmd_q,
        pre_time=pre,
        soft_start=plan.ramp,
        z_offset=begin.z_offset,
        placement=begin.placement,
        initial_qpos=qpos_init,
        start=start,
        start_pose=plan.start_pose,
        settle_rows=plan.settle_rows,
        ramp_rows=plan.ramp_rows,
    )
