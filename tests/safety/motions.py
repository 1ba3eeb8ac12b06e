"""Robot motions built from the model for the dry-run tests and the benchmark (no retarget needed)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from keyrobot.motion import Motion, save_motion
from keyrobot.robot_config import RobotConfig

FPS = 50.0


def stand_qpos(config: RobotConfig) -> tuple[mujoco.MjModel, np.ndarray]:
    """The model of ``config`` and its ``stand`` key-frame qpos."""
    model = mujoco.MjModel.from_xml_path(str(config.mjcf_path))
    return model, model.key("stand").qpos.copy()


def joint_columns(model: mujoco.MjModel, config: RobotConfig) -> np.ndarray:
    """qpos address of each config joint."""
    return np.array([model.joint(n).qposadr[0] for n in config.joint_names])


def robot_motion(
    config: RobotConfig,
    joints: np.ndarray,
    root: np.ndarray,
    quat: np.ndarray | None = None,
    contacts: np.ndarray | None = None,
    metadata: dict[str, Any] | None = None,
) -> Motion:
    """A robot motion at ``FPS`` from (T, J) joints and (T, 3) root positions; both feet on the ground by default."""
    frames = len(joints)
    if contacts is None:
        contacts = np.zeros((frames, 2), np.int32)
    meta = {
        "robot": {"name": config.name, "config_sha256": config.sha256, "scale": 1.0},
        "scene": {"objects": []},
    }
    meta.update(metadata or {})
    return Motion(
        kind="robot",
        fps=FPS,
        joint_names=config.joint_names,
        times=np.arange(frames) / FPS,
        joint_positions=joints,
        root_position=root,
        root_orientation=np.tile([1.0, 0, 0, 0], (frames, 1)) if quat is None else quat,
        contact_names=("l_foot", "r_foot"),
        target_names=("ground",),
        contact_targets=contacts,
        provenance={"tool_version": "test", "robot_config": str(config.path)},
        metadata=meta,
    )


def hold_stand(config: RobotConfig, seconds: float = 2.0) -> Motion:
    """Hold the ``stand`` key-frame for ``seconds``."""
    model, qpos = stand_qpos(config)
    frames = int(seconds * FPS) + 1
    joints = np.tile(qpos[joint_columns(model, config)], (frames, 1))
    return robot_motion(config, joints, np.tile(qpos[:3], (frames, 1)), np.tile(qpos[3:7], (frames, 1)))


def leg_pose(model: mujoco.MjModel, config: RobotConfig, qpos: np.ndarray, knee: float) -> np.ndarray:
    """Joints of ``stand`` with both knees at ``knee`` [rad], hips and ankles keeping the torso upright and the
    feet flat (hip = ankle = -knee/2 ... with stand's split)."""
    cols = joint_columns(model, config)
    joints = qpos[cols].copy()
    names = config.joint_names
    for side in ("l", "r"):
        hip, kn, ank = (names.index(f"{side}_{j}") for j in ("hip_pitch", "knee", "ank_pitch"))
        joints[hip], joints[kn], joints[ank] = -knee * 0.5, knee, -knee * 0.5
    return joints


def squat(config: RobotConfig, seconds: float = 3.0, depth: float = 1.4) -> Motion:
    """A slow squat: knees from the stand value to ``depth`` [rad] and back, minimum-jerk, feet flat."""
    model, qpos = stand_qpos(config)
    names = config.joint_names
    knee0 = qpos[joint_columns(model, config)][names.index("l_knee")]
    frames = int(seconds * FPS) + 1
    u = np.linspace(0, 1, frames)
    s = np.sin(np.pi * u) ** 2
    knees = knee0 + (depth - knee0) * s
    joints = np.array([leg_pose(model, config, qpos, k) for k in knees])
    data = mujoco.MjData(model)
    root = np.zeros((frames, 3))
    for i, row in enumerate(joints):
        data.qpos[:] = qpos
        data.qpos[joint_columns(model, config)] = row
        mujoco.mj_kinematics(model, data)
        root[i] = qpos[:3] - [0, 0, data.site("l_sole").xpos[2]]
    return robot_motion(config, joints, root, metadata={"quasi_static": [[0.0, seconds]]})


def feet_fixed_roots(
    model: mujoco.MjModel, config: RobotConfig, joints: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(T, 3) root positions and (T, 4) quaternions keeping the left sole where it is in ``stand``."""
    _, qpos = stand_qpos(config)
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    sole_pos, sole_mat = data.site("l_sole").xpos.copy(), data.site("l_sole").xmat.reshape(3, 3).copy()
    cols = joint_columns(model, config)
    positions, quats = np.zeros((len(joints), 3)), np.zeros((len(joints), 4))
    for i, row in enumerate(joints):
        data.qpos[:] = qpos
        data.qpos[:3], data.qpos[3:7] = 0.0, [1, 0, 0, 0]
        data.qpos[cols] = row
        mujoco.mj_kinematics(model, data)
        rel_pos, rel_mat = data.site("l_sole").xpos.copy(), data.site("l_sole").xmat.reshape(3, 3)
        root_mat = sole_mat @ rel_mat.T
        positions[i] = sole_pos - root_mat @ rel_pos
        mujoco.mju_mat2Quat(quats[i], root_mat.reshape(-1))
    return positions, quats


def _blend(
    start: np.ndarray, goal: np.ndarray, seconds: float, hold: float = 0.5, lead: float = 0.3
) -> np.ndarray:
    """(T, J) joints: ``lead`` s at ``start``, a minimum-jerk move to ``goal`` in ``seconds``, ``hold`` s at goal."""
    n_lead, n_move, n_hold = int(lead * FPS), max(2, int(seconds * FPS) + 1), int(hold * FPS)
    u = np.linspace(0.0, 1.0, n_move)[:, None]
    s = u**3 * (10 - 15 * u + 6 * u * u)
    return np.vstack(
        [np.repeat(start[None], n_lead, 0), start + (goal - start) * s, np.repeat(goal[None], n_hold, 0)]
    )


def _posed(config: RobotConfig, **joints: float) -> tuple[mujoco.MjModel, np.ndarray, np.ndarray]:
    model, qpos = stand_qpos(config)
    start = qpos[joint_columns(model, config)]
    goal = start.copy()
    for name, value in joints.items():
        goal[config.joint_names.index(name)] = value
    return model, start, goal


def feet_fixed_motion(config: RobotConfig, joints: np.ndarray, **kw: Any) -> Motion:
    """A motion of (T, J) joints whose root keeps the left sole fixed on the ground."""
    model, _ = stand_qpos(config)
    root, quat = feet_fixed_roots(model, config, joints)
    return robot_motion(config, joints, root, quat, **kw)


def beyond_limit(config: RobotConfig) -> Motion:
    """Turn the head to 0.25 rad past its configured limit, slowly."""
    high = config.joint("head_pan").max_position
    _, start, goal = _posed(config, head_pan=high + 0.25)
    return feet_fixed_motion(config, _blend(start, goal, 1.0))


def too_fast(config: RobotConfig) -> Motion:
    """Swing the head 0.6 rad in 0.15 s (peak ~7.5 rad/s against 3.37 rad/s)."""
    _, start, goal = _posed(config, head_pan=0.6)
    return feet_fixed_motion(config, _blend(start, goal, 0.15))


def self_colliding(config: RobotConfig) -> Motion:
    """Fold both forearms across each other in front of the torso."""
    _, start, goal = _posed(
        config, l_sho_pitch=-1.5, l_sho_roll=-1.62, l_el=-0.79, r_sho_pitch=-1.5, r_sho_roll=1.62, r_el=0.79
    )
    return feet_fixed_motion(config, _blend(start, goal, 1.5))


def ankle_lean(config: RobotConfig, lean: float, seconds: float = 1.5, hold: float = 1.5) -> Motion:
    """Lean the whole robot forward by ``lean`` [rad] about the ankles (feet flat), quasi-static."""
    _, start, _ = _posed(config)
    goal = start.copy()
    for side in ("l", "r"):
        goal[config.joint_names.index(f"{side}_ank_pitch")] -= lean
    joints = _blend(start, goal, seconds, hold)
    return feet_fixed_motion(config, joints, metadata={"quasi_static": [[0.0, len(joints) / FPS]]})


def press_bar(config: RobotConfig, push: float = 0.4, hold: float = 0.8) -> Motion:
    """Arms forward under a fixed bar, then commanded ``push`` [rad] further up: the shoulders stall."""
    model, start, reach = _posed(
        config, l_sho_pitch=-1.45, l_sho_roll=-1.45, l_el=0.0, r_sho_pitch=-1.45, r_sho_roll=1.45, r_el=0.0
    )
    data = mujoco.MjData(model)
    data.qpos[:] = stand_qpos(config)[1]
    data.qpos[joint_columns(model, config)] = reach
    mujoco.mj_kinematics(model, data)
    hand = data.site("l_hand").xpos
    radius = 0.015
    bar = {
        "name": "bar",
        "kind": "bar",
        "params": {},
        "position": [float(hand[0]) - 0.03, 0.0, float(hand[2])],
        "yaw": 0.0,
        "targets": {"bar.grip": {"pos": [float(hand[0]), 0.0, float(hand[2])], "normal": [0, 0, -1]}},
        "geoms": [
            {
                "name": "bar/grip",
                "type": "capsule",
                "size": [radius, 0.2],
                "pos": [float(hand[0]) - 0.03, 0.0, float(hand[2]) + 0.012 + radius + 0.002],
                "quat": [0.7071068, 0.7071068, 0.0, 0.0],
                "friction": 0.8,
            }
        ],
    }
    goal = reach.copy()
    for side in ("l", "r"):
        goal[config.joint_names.index(f"{side}_sho_pitch")] -= push
    joints = np.vstack([_blend(start, reach, 1.5, hold=0.2), _blend(reach, goal, 0.8, hold=hold, lead=0.0)])
    frames = len(joints)
    contacts = np.zeros((frames, 4), np.int32)
    contacts[:, 2:] = -1
    contacts[int(1.7 * FPS) :, 2:] = 1
    motion = feet_fixed_motion(config, joints, metadata={"scene": {"objects": [bar]}})
    return Motion(
        **{
            **_fields(motion),
            "contact_names": ("l_foot", "r_foot", "l_hand", "r_hand"),
            "target_names": ("ground", "bar.grip"),
            "contact_targets": contacts,
        }
    )


def arm_into_box(config: RobotConfig) -> Motion:
    """Swing the left arm forward into a box that hangs in its path (no hand contact is planned)."""
    model, start, goal = _posed(config, l_sho_pitch=-1.2)
    data = mujoco.MjData(model)
    data.qpos[:] = stand_qpos(config)[1]
    hit = goal.copy()
    hit[config.joint_names.index("l_sho_pitch")] = -1.05
    data.qpos[joint_columns(model, config)] = hit
    mujoco.mj_kinematics(model, data)
    hand = data.site("l_hand").xpos
    box = {
        "name": "box",
        "kind": "box",
        "params": {},
        "position": [float(hand[0]) + 0.03, float(hand[1]), 0.0],
        "yaw": 0.0,
        "targets": {},
        "geoms": [
            {
                "name": "box/body",
                "type": "box",
                "size": [0.02, 0.03, 0.04],
                "pos": [float(hand[0]) + 0.012 + 0.02, float(hand[1]), float(hand[2])],
                "quat": [1, 0, 0, 0],
                "friction": 0.8,
            }
        ],
    }
    return feet_fixed_motion(config, _blend(start, goal, 1.2), metadata={"scene": {"objects": [box]}})


def topple_forward(config: RobotConfig) -> Motion:
    """Lean on the toes and fold the hips forward: the robot falls on its face."""
    _, start, _ = _posed(config)
    goal = start.copy()
    for side in ("l", "r"):
        goal[config.joint_names.index(f"{side}_ank_pitch")] = config.joint(f"{side}_ank_pitch").min_position
        goal[config.joint_names.index(f"{side}_hip_pitch")] -= 0.9
    return feet_fixed_motion(config, _blend(start, goal, 1.0, hold=1.5))


def deep_squat_hold(config: RobotConfig, knee: float = 1.8, hold: float = 4.0) -> Motion:
    """Squat to ``knee`` [rad] with the ankles at their dorsiflexion limit and hold it: high sustained knee torque."""
    _, start, _ = _posed(config)
    goal = start.copy()
    for side in ("l", "r"):
        ankle = config.joint(f"{side}_ank_pitch").min_position + 0.01
        goal[config.joint_names.index(f"{side}_knee")] = knee
        goal[config.joint_names.index(f"{side}_ank_pitch")] = ankle
        goal[config.joint_names.index(f"{side}_hip_pitch")] = -knee - ankle
    joints = _blend(start, goal, 1.5, hold=hold)
    return feet_fixed_motion(config, joints, metadata={"quasi_static": [[0.0, len(joints) / FPS]]})


def sit_on_stool(config: RobotConfig, hold: float = 2.0, gap: float = 0.0005) -> Motion:
    """Crouched with the torso's underside resting on a stool behind the heels (planned pelvis contact on
    ``stool.seat``) and held: a planned contact with a scene object that must not count as unplanned."""
    model, _, _ = _posed(config)
    pose = deep_squat_hold(config, knee=1.5, hold=0.0).joint_positions[-1]
    joints = np.repeat(pose[None], int(hold * FPS) + 1, 0)
    root, quat = feet_fixed_roots(model, config, joints[:1])
    data = mujoco.MjData(model)
    data.qpos[:] = stand_qpos(config)[1]
    data.qpos[:3], data.qpos[3:7] = root[0], quat[0]
    data.qpos[joint_columns(model, config)] = pose
    mujoco.mj_forward(model, data)
    torso = model.geom("body_collision").id
    R, size = data.geom_xmat[torso].reshape(3, 3), model.geom_size[torso]
    bottom = data.geom_xpos[torso, 2] - np.abs(R[2]) @ size
    rear = data.geom_xpos[torso, 0] - np.abs(R[0]) @ size
    heel = min(
        data.geom_xpos[g, 0] - np.abs(data.geom_xmat[g].reshape(3, 3)[0]) @ model.geom_size[g]
        for g in (model.geom("l_foot_collision").id, model.geom("l_ank_pitch_collision").id)
    )
    front = heel - 0.005
    depth = max(0.01, (front - rear) / 2)
    top = bottom - gap
    stool = {
        "name": "stool",
        "kind": "box",
        "params": {},
        "position": [float(front - depth), 0.0, 0.0],
        "yaw": 0.0,
        "targets": {"stool.seat": {"pos": [float(front - depth), 0.0, float(top)], "normal": [0, 0, 1]}},
        "geoms": [
            {
                "name": "stool/seat",
                "type": "box",
                "size": [float(depth), 0.05, float(top / 2)],
                "pos": [float(front - depth), 0.0, float(top / 2)],
                "quat": [1, 0, 0, 0],
                "friction": 0.8,
            }
        ],
    }
    frames = len(joints)
    contacts = np.zeros((frames, 3), np.int32)
    contacts[:, 2] = 1
    motion = robot_motion(
        config,
        joints,
        np.repeat(root, frames, 0),
        np.repeat(quat, frames, 0),
        metadata={"scene": {"objects": [stool]}, "quasi_static": [[0.0, hold]]},
    )
    return Motion(
        **{
            **_fields(motion),
            "contact_names": ("l_foot", "r_foot", "pelvis"),
            "target_names": ("ground", "stool.seat"),
            "contact_targets": contacts,
        }
    )


def _fields(motion: Motion) -> dict[str, Any]:
    names = (
        "kind",
        "fps",
        "joint_names",
        "times",
        "joint_positions",
        "root_position",
        "root_orientation",
        "contact_names",
        "target_names",
        "contact_targets",
        "provenance",
        "metadata",
    )
    return {n: getattr(motion, n) for n in names}


def save(motion: Motion, folder: Path, name: str) -> Path:
    """Save ``motion`` as ``folder/name.npz``."""
    return save_motion(motion, folder / f"{name}.npz")


def topple_with_hand_planned(config: RobotConfig) -> Motion:
    """``topple_forward`` with a left hand planned on the ground throughout (a multi-contact plan): the fall
    leaves the planned contacts carrying less than the robot's weight."""
    motion = topple_forward(config)
    frames = motion.num_frames
    contacts = np.zeros((frames, 3), np.int32)
    return Motion(
        **{**_fields(motion), "contact_names": ("l_foot", "r_foot", "l_hand"), "contact_targets": contacts}
    )
