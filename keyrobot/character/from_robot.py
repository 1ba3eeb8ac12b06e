"""A planning character with a robot's own body: its proportions, masses and joint ranges.

``keyrobot synth --robot op3`` plans on this character instead of a scaled human, so reach, foot
size and balance are the robot's from the first key-pose on (docs/method.md, "Planning on a
robot's body"). Everything comes from :func:`keyrobot.robot_body.robot_body` (the MJCF measured)
and the robot config's ``[retarget.joints]`` (which robot joint moves which character DOF):

* lengths: hips, thigh, shank, ankle height, sole rectangle and its offset from the ankle,
  shoulders, upper arm, elbow to the hand point, the seat point under the hips and its support patch
  (those the retargeting holds on a seat: the config's, where ``[retarget]`` overrides the measured
  ones), the neck at the top of the torso;
* masses: every robot body is lumped into the character segment its joint moves (hip joints ->
  thigh, knee -> shank, ankle -> foot, shoulder -> upper arm, elbow and beyond -> forearm, the
  torso and anything else on it -> pelvis, the head's bodies -> head), its centre of mass carried
  into the segment frame of the character's neutral pose (limbs hanging);
* limits: a DOF driven by a robot joint gets that joint's range minus the config's joint margin,
  through the joint's sign and the angle between the robot's zero pose and the character's neutral
  pose (the OP3's arms point sideways at zero: 90 degrees of shoulder roll);
* fixed DOFs: what the robot lacks (spine, chest, neck lateral bend, wrists, toes) stays at zero.
  The shoulder's axial rotation is the one exception: the character keeps it to choose its elbow
  plane, a planning device only; the robot's own arm (pitch, roll, elbow) reaches the same hand
  point with its own elbow, and only hand points are carried to the robot.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from keyrobot.character.anthropometry import Dimensions
from keyrobot.character.body import CharacterBody
from keyrobot.character.segments import build_segments
from keyrobot.errors import ConfigError
from keyrobot.joint_mapping import configured_mappings, mapping_for_axis
from keyrobot.motion import sha256_file
from keyrobot.robot_body import RobotBody, file_state, robot_body
from keyrobot.robot_config import RobotConfig

TOE_STUB = 0.002
"""[m] length of the character's toe segment on a rigid robot foot: its tip-toe pivot is the sole's
front edge, the toe segment a stub that moves nothing."""
HAND_STUB = 0.01
"""[m] the character's hand segment on a robot without hands: the hand point is the forearm's tip."""
FREE_WITHOUT_ROBOT_JOINT = ("l_sho_rot", "r_sho_rot")
"""DOFs the character keeps although no robot joint drives them (module docstring)."""


def _joint_map(config: RobotConfig, body: RobotBody | None = None) -> dict[str, tuple[str, float]]:
    """Character DOF -> (robot joint, sign) from ``[retarget.joints]``, the sign mirrored where the model's
    axis points the other way (``keyrobot.joint_mapping``, given the ``body``); ConfigError naming a bad entry."""
    out: dict[str, tuple[str, float]] = {}
    for joint, (source, sign, _) in configured_mappings(config).items():
        if abs(abs(sign) - 1.0) > 1e-9:
            raise ConfigError(f"{config.path}: key 'retarget.joints.{joint}.sign': is {sign!r}, allowed: 1 or -1")
        if body is not None and joint in body.joints:
            sign, _ = mapping_for_axis(body.joints[joint].axis_base, source, sign, 0.0)
        out[source] = (joint, sign)
    return out


def _rotation_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector u onto unit vector v (Rodrigues)."""
    axis = np.cross(u, v)
    s, c = float(np.linalg.norm(axis)), float(np.dot(u, v))
    if s < 1e-9:
        if c > 0:
            return np.eye(3)
        perp = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
        perp /= np.linalg.norm(perp)
        return 2.0 * np.outer(perp, perp) - np.eye(3)
    k = axis / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def _hand_depth(model: mujoco.MjModel, body: RobotBody) -> float:
    """[m] how deep the hand point lies inside its body's collision geoms (capsule, sphere, cylinder, box): how far
    the hand point stays from what the forearm presses. The derived hand point, and the OP3's ``l_hand`` site, are
    the forearm capsule's tip, on its surface: 0. (With the capsule's radius, 12 mm, the OP3's forearms hovered
    10 mm over the handlebars in op3/bicycle_mount, and the robot fell forward onto them.)"""
    depths = [0.0]
    for arm in body.arms.values():
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, arm.hand_body)
        point = np.asarray(arm.hand_pos_body, float)
        for g in range(model.ngeom):
            if model.geom_bodyid[g] != b or not (model.geom_contype[g] or model.geom_conaffinity[g]):
                continue
            R = np.zeros(9)
            mujoco.mju_quat2Mat(R, model.geom_quat[g])
            local = R.reshape(3, 3).T @ (point - model.geom_pos[g])  # the point in the geom's frame
            kind, size = int(model.geom_type[g]), model.geom_size[g]
            if kind == int(mujoco.mjtGeom.mjGEOM_SPHERE):
                depth = size[0] - np.linalg.norm(local)
            elif kind == int(mujoco.mjtGeom.mjGEOM_CAPSULE):
                axial = np.clip(local[2], -size[1], size[1])
                depth = size[0] - np.linalg.norm(local - [0.0, 0.0, axial])
            elif kind == int(mujoco.mjtGeom.mjGEOM_CYLINDER):
                depth = min(size[0] - np.hypot(local[0], local[1]), size[1] - abs(local[2]))
            elif kind == int(mujoco.mjtGeom.mjGEOM_BOX):
                depth = float(np.min(size[:3] - np.abs(local)))
            else:
                continue
            depths.append(float(depth))
    return max(depths)


def _body_coms(model: mujoco.MjModel, body: RobotBody) -> dict[str, np.ndarray]:
    """Centre of mass (3,) of every body of the base's subtree, base frame at the zero pose [m]."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body.base_body)
    R, p = data.xmat[base].reshape(3, 3), data.xpos[base]
    return {name: R.T @ (data.xipos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)] - p)
            for name in body.body_masses}  # fmt: skip


def _dimensions(body: RobotBody, seat: np.ndarray) -> Dimensions:
    """The character's segment dimensions from the robot's measured geometry; ``seat`` (3,) [m]: the
    seat point relative to the hip centres."""
    leg, arm = body.legs["l"], body.arms["l"]
    sole = leg.sole
    forward = float(sole.offset_from_ankle[0])
    shoulder = 0.5 * (body.arms["l"].shoulder + body.arms["r"].shoulder) - body.pelvis
    shoulder_half = 0.5 * float(body.arms["l"].shoulder[1] - body.arms["r"].shoulder[1])
    torso_top = body.torso_top - (body.pelvis[2] - body.sole_plane_z)  # neck above the hip centres
    neck = max(torso_top, float(shoulder[2]) + 0.01)
    lower, middle = 0.3 * float(shoulder[2]), 0.4 * float(shoulder[2])
    return Dimensions(
        height=float(body.height),
        ankle_height=float(leg.ankle_height),
        shank=float(leg.shank_length),
        thigh=float(leg.thigh_length),
        hip_half_width=0.5 * float(body.legs["l"].hip[1] - body.legs["r"].hip[1]),
        lumbar_back=0.0,
        lower_trunk=lower,
        middle_trunk=middle,
        upper_trunk=neck - lower - middle,
        head=max(float(body.height) - (body.pelvis[2] - body.sole_plane_z) - neck, 0.02),
        shoulder_half_width=shoulder_half,
        shoulder_above_chest=float(shoulder[2]) - lower - middle,
        upper_arm=float(arm.upper_arm_length),
        forearm=float(arm.forearm_length),
        hand=HAND_STUB,
        palm=0.0,
        foot_length=2.0 * float(sole.half_length),
        foot_breadth=2.0 * float(sole.half_width),
        heel_back=float(sole.half_length) - forward,
        ball_front=forward + float(sole.half_length) - TOE_STUB,
        seat_down=-float(seat[2]),
        seat_back=-float(seat[0]),
    )


def _segment_of_joint(body: RobotBody) -> dict[str, str]:
    """Robot joint -> the character segment it moves (legs and arms; other joints: head or pelvis)."""
    out: dict[str, str] = {}
    for side, leg in body.legs.items():
        out.update({j: f"{side}_thigh" for j in leg.hip_joints})
        out.update({j: f"{side}_shank" for j in leg.knee_joints})
        out.update({j: f"{side}_foot" for j in leg.ankle_joints})
    for side, arm in body.arms.items():
        out.update({j: f"{side}_upperarm" for j in arm.shoulder_joints})
        out.update({j: f"{side}_forearm" for j in arm.joints if j not in arm.shoulder_joints})
    return out


def _masses(model: mujoco.MjModel, body: RobotBody, dims: Dimensions) -> tuple[dict[str, float], dict[str, Any]]:
    """Segment masses [kg] and centres of mass (segment frame, neutral pose) from the robot's bodies."""
    coms = _body_coms(model, body)
    joint_segment = _segment_of_joint(body)
    body_segment: dict[str, str] = {}
    for joint in body.joints.values():
        body_segment[joint.body] = joint_segment.get(joint.name, "head")
    # Bodies without a joint ride on their parent's segment: the lookup falls back to the pelvis
    # (the torso and what is welded to it); the head's bodies are those moved by non-limb joints.
    segments = {s.name: s for s in build_segments(dims)}
    origin: dict[str, np.ndarray] = {"pelvis": body.pelvis, "head": body.pelvis + np.array(
        [0.0, 0.0, dims.lower_trunk + dims.middle_trunk + dims.upper_trunk])}  # fmt: skip
    rotation: dict[str, np.ndarray] = {"pelvis": np.eye(3), "head": np.eye(3)}
    for side, leg in body.legs.items():
        down = _rotation_between((leg.knee - leg.hip) / np.linalg.norm(leg.knee - leg.hip), np.array([0, 0, -1.0]))
        origin.update({f"{side}_thigh": leg.hip, f"{side}_shank": leg.knee, f"{side}_foot": leg.ankle})
        rotation.update({f"{side}_thigh": down, f"{side}_shank": down, f"{side}_foot": np.eye(3)})
    for side, arm in body.arms.items():
        u = (arm.elbow - arm.shoulder) / np.linalg.norm(arm.elbow - arm.shoulder)
        down = _rotation_between(u, np.array([0, 0, -1.0]))
        origin.update({f"{side}_upperarm": arm.shoulder, f"{side}_forearm": arm.elbow, f"{side}_hand": arm.hand})
        rotation.update({f"{side}_upperarm": down, f"{side}_forearm": down, f"{side}_hand": down})
    mass = dict.fromkeys(segments, 0.0)
    moment = {name: np.zeros(3) for name in segments}
    for name, m in body.body_masses.items():
        seg = body_segment.get(name, "pelvis")
        mass[seg] += m
        moment[seg] += m * (rotation[seg] @ (coms[name] - origin[seg]))
    com = {name: tuple(float(v) for v in (moment[name] / mass[name] if mass[name] > 0 else np.zeros(3)))
           for name in segments}  # fmt: skip
    return mass, com


def _zero_pose_offset(body: RobotBody, joint: str, sign: float) -> float:
    """[rad] robot joint angle at the character's neutral pose: nonzero for a shoulder joint whose axis
    turns the robot's zero-pose upper arm down (the OP3's arms point sideways at zero)."""
    for arm in body.arms.values():
        if joint not in arm.shoulder_joints:
            continue
        u = (arm.elbow - arm.shoulder) / np.linalg.norm(arm.elbow - arm.shoulder)
        axis = np.asarray(body.joints[joint].axis_base, float)
        down = np.array([0.0, 0.0, -1.0])
        if abs(float(np.dot(axis, u))) > 0.2 or abs(float(np.dot(axis, down))) > 0.2:
            return 0.0  # this joint does not swing the arm in the plane of u and down
        return float(math.atan2(np.dot(np.cross(u, down), axis), np.dot(u, down)))
    return 0.0


def _limits(
    body: RobotBody, config: RobotConfig, dofs: list[str]
) -> tuple[dict[str, tuple[float, float]], tuple[str, ...]]:
    """Character DOF ranges (of ``dofs``) from the robot joints that drive them, and the DOFs no joint drives."""
    mapping = _joint_map(config, body)
    unknown = sorted(j for j, _ in mapping.values() if j not in body.joints)
    if unknown:
        raise ConfigError(f"{config.path}: [retarget.joints] names joints the MJCF lacks: {', '.join(unknown)}")
    limits: dict[str, tuple[float, float]] = {}
    for dof, (joint, sign) in mapping.items():
        if dof not in dofs:
            raise ConfigError(f"{config.path}: key 'retarget.joints.{joint}.source': unknown character DOF '{dof}'")
        geometry = body.joints[joint]
        offset = _zero_pose_offset(body, joint, sign)
        a, b = (geometry.lower - offset) / sign, (geometry.upper - offset) / sign
        limits[dof] = (min(a, b), max(a, b))
    fixed = tuple(d for d in dofs if d not in mapping and d not in FREE_WITHOUT_ROBOT_JOINT)
    return limits, fixed


def dofs_of(dims: Dimensions) -> list[str]:
    """Every character DOF, in order."""
    return [dof for s in build_segments(dims) for dof in s.dofs]


_CACHE: dict[tuple[str, str, str, int], CharacterBody] = {}


def robot_character_body(config: RobotConfig) -> CharacterBody:
    """The :class:`CharacterBody` of ``config``'s robot (module docstring), bound to the config file.

    Built once per config and MJCF file state (cached like ``robot_body``; treat it as read-only): a
    robot-scale plan of two seconds costs less than compiling the MJCF."""
    key = file_state(config)
    if key not in _CACHE:
        _CACHE[key] = _build_character_body(config)
    return _CACHE[key]


def _build_character_body(config: RobotConfig) -> CharacterBody:
    body = robot_body(config)
    model = mujoco.MjModel.from_xml_path(str(config.mjcf_path))
    # the measured seat (body.seat: the rear strip of the thighs' underside), not the config's [retarget] sit site,
    # which is tuned for scaled-human plans; the retargeting of an own-body plan holds the same measured seat
    # (RetargetConfig.measured_effectors), so plan and robot sit on one geometry
    seat_point = body.seat.from_pelvis
    seat = (float(body.seat.half_length), float(body.seat.half_width))
    dims = _dimensions(body, seat_point)
    dofs = dofs_of(dims)
    masses, coms = _masses(model, body, dims)
    limits, fixed = _limits(body, config, dofs)
    leg_reach = None
    if body.stand_pelvis_height is not None:
        leg = body.legs["l"]
        leg_reach = min(1.0, (body.stand_pelvis_height - leg.ankle_height) / (leg.thigh_length + leg.shank_length))
    planning_only = tuple(d for d in FREE_WITHOUT_ROBOT_JOINT if d in dofs)
    return CharacterBody(dims, masses, coms, limits, fixed, config.name, str(config.path), sha256_file(config.path),
                         leg_reach, seat, _hand_depth(model, body), planning_only,
                         hip_sequence(body, config))  # fmt: skip


_DOF_AXIS = {"hip_flex": "y", "hip_abd": "x", "hip_rot": "z"}


def hip_sequence(body: RobotBody, config: RobotConfig) -> str:
    """The character hip's composition order that makes its angles the robot's joint angles: the axes of the
    character DOFs the left hip's joints drive, in the MJCF's chain order from the pelvis (the OP3: yaw,
    roll, pitch, ``"zxy"``), then any axis no joint drives (a DOF held at zero, wherever it composes).

    With the human order (flexion first) the same three angles were another rotation than the robot's (up to
    0.89 apart in the matrix): the planner checked the robot's ranges on angles its servos never take, and
    the retarget's posture prior copied them onto the robot's joints."""
    driven = {joint: dof for dof, (joint, _) in _joint_map(config).items()}
    axes = [_DOF_AXIS[driven[j][2:]] for j in body.legs["l"].hip_joints if driven.get(j, "")[2:] in _DOF_AXIS]
    return "".join(axes) + "".join(a for a in "yxz" if a not in axes)
