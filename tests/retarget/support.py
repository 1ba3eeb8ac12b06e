"""Character test motions built with the character library (no planner needed), and independent checks."""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

from keyrobot.character.skeleton import Skeleton
from keyrobot.motion import Motion
from keyrobot.robot_config import RobotConfig


def squat_motion(
    height: float = 1.70, seconds: float = 3.0, fps: float = 100.0, depth: float = 0.6
) -> Motion:
    """Stand, squat to hip flexion ``depth`` [rad] and stand up, feet flat and fixed on the ground.

    The whole motion is quasi-static; both feet support throughout.
    """
    skeleton = Skeleton.from_height(height)
    T = round(seconds * fps) + 1
    times = np.arange(T) / fps
    phase = 0.5 - 0.5 * np.cos(2 * np.pi * times / seconds)  # 0 -> 1 -> 0, smooth
    angle = depth * phase
    q = skeleton.neutral(T)
    for side in "lr":
        q[:, skeleton.joint_index(f"{side}_hip_flex")] = -angle
        q[:, skeleton.joint_index(f"{side}_knee")] = 2 * angle
        q[:, skeleton.joint_index(f"{side}_ank_flex")] = -angle
    q[:, skeleton.joint_index("spine_flex")] = 0.5 * angle  # lean forward to balance
    root = np.zeros((T, 3))
    root[:, 2] = skeleton.dims.standing_root_height
    quat = np.tile([1.0, 0, 0, 0], (T, 1))
    feet = skeleton.effector_frames(q, root, quat, names=["l_foot"])["l_foot"].position
    root[:, 0] -= feet[:, 0] - feet[0, 0]
    root[:, 2] -= feet[:, 2]
    targets = np.zeros((T, 2), dtype=np.int32)  # both feet on "ground"
    return _feet_motion(
        skeleton, fps, times, q, root, quat, targets, "test_squat", [[0.0, float(times[-1])]], []
    )


def _feet_motion(
    skeleton: Skeleton, fps: float, times: np.ndarray, q: np.ndarray, root: np.ndarray, quat: np.ndarray,
    targets: np.ndarray, scenario: str, quasi_static: list, keyposes: list,
) -> Motion:  # fmt: skip
    """A character motion on flat ground with the feet as its contacts (``targets``: 0 = ground, -1 = free)."""
    return Motion(
        kind="character",
        fps=fps,
        joint_names=skeleton.joint_names,
        times=times,
        joint_positions=q,
        root_position=root,
        root_orientation=quat,
        contact_names=("l_foot", "r_foot"),
        target_names=("ground",),
        contact_targets=targets,
        provenance={"scenario": scenario},
        metadata={
            "character": skeleton.to_metadata(),
            "scene": {"objects": []},
            "quasi_static": quasi_static,
            "keyposes": keyposes,
        },
    )


def march_motion(height: float = 1.70, fps: float = 100.0, lift: float = 0.5) -> Motion:
    """March in place: both feet down, the left foot lifted (hip/knee flexion ``lift`` [rad]) over
    1.0-2.0 s and put back, then both feet down until 3.0 s. Quasi-static while both feet are down."""
    skeleton = Skeleton.from_height(height)
    times = np.arange(round(3.0 * fps) + 1) / fps
    T = times.shape[0]
    swing = (times > 1.0) & (times < 2.0)
    angle = np.where(swing, lift * np.sin(np.pi * (times - 1.0)) ** 2, 0.0)
    q = skeleton.neutral(T)
    q[:, skeleton.joint_index("l_hip_flex")] = -angle
    q[:, skeleton.joint_index("l_knee")] = 2 * angle
    q[:, skeleton.joint_index("l_ank_flex")] = -angle
    root = np.tile([0.0, 0.0, skeleton.dims.standing_root_height], (T, 1))
    quat = np.tile([1.0, 0, 0, 0], (T, 1))
    targets = np.zeros((T, 2), dtype=np.int32)
    targets[swing, 0] = -1
    keyposes = [
        {
            "name": "initial",
            "time": 0.0,
            "frame": 0,
            "transition": 0,
            "effector": None,
            "target": None,
            "quasi_static": True,
        },
        {
            "name": "touchdown",
            "time": 2.0,
            "frame": 200,
            "transition": 0,
            "effector": "l_foot",
            "target": "ground",
            "quasi_static": False,
        },
    ]
    return _feet_motion(
        skeleton, fps, times, q, root, quat, targets, "test_march", [[0.0, 0.9], [2.1, 3.0]], keyposes
    )


def with_hand_on_ground(motion: Motion, start: float, end: float) -> Motion:
    """A copy of ``motion`` whose right hand touches the ground over [start, end] [s]."""
    names = (*motion.contact_names, "r_hand")
    column = np.where((motion.times >= start) & (motion.times <= end), 0, -1).astype(np.int32)
    targets = np.hstack([motion.contact_targets, column[:, None]])
    return Motion(
        kind="character",
        fps=motion.fps,
        joint_names=motion.joint_names,
        times=motion.times,
        joint_positions=motion.joint_positions,
        root_position=motion.root_position,
        root_orientation=motion.root_orientation,
        contact_names=names,
        target_names=motion.target_names,
        contact_targets=targets,
        provenance=motion.provenance,
        metadata=motion.metadata,
    )


# ---------------------------------------------------------------------------------------------- checks
# Independent of keyrobot.retarget's own report: a fresh MuJoCo model, scipy's convex hull.


class Measured(NamedTuple):
    """What the acceptance tests check, measured on a robot motion."""

    limit_margin: np.ndarray  # (T, J) distance inside the limits [rad]
    velocity: np.ndarray  # (T-1, J) [rad/s]
    acceleration: np.ndarray  # (T-2, J) [rad/s^2]
    sites: dict[str, np.ndarray]  # site -> (T, 3) [m]
    site_rotations: dict[str, np.ndarray]  # site -> (T, 3, 3)
    com: np.ndarray  # (T, 3)
    self_penetration: float  # m, worst over frames (0 = none)


def measure(motion: Motion, robot: RobotConfig) -> Measured:
    """Kinematic pass over every frame: mj_kinematics + mj_collision on the robot's own MJCF
    (plus the sites the retargeting adds: derived ones such as the OP3's ``sit``, and [retarget.sites])."""
    from keyrobot.retarget.config import load_retarget_config
    from keyrobot.retarget.kinematics import load_model

    model = load_model(robot, load_retarget_config(robot))
    data = mujoco.MjData(model)
    q = motion.joint_positions  # the servo goals: limits, velocity, acceleration
    margin = np.minimum(q - robot.lower, robot.upper - q)
    # the pose: the planned joints when the goals pre-compensate the servos' sag
    sag = motion.metadata.get("sag_compensation") or {}
    pose = np.asarray(sag["planned_joint_positions"]) if "planned_joint_positions" in sag else q
    dt = np.diff(motion.times)
    velocity = np.diff(q, axis=0) / dt[:, None]
    acceleration = np.diff(velocity, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None]
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SITE, i) for i in range(model.nsite)]
    T = motion.num_frames
    sites = {n: np.empty((T, 3)) for n in names}
    rotations = {n: np.empty((T, 3, 3)) for n in names}
    com = np.empty((T, 3))
    worst = 0.0
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, robot.base_body)
    for t in range(T):
        data.qpos[:3] = motion.root_position[t]
        data.qpos[3:7] = motion.root_orientation[t]
        data.qpos[7:] = pose[t]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_collision(model, data)
        if data.ncon:
            worst = max(worst, -float(data.contact.dist[: data.ncon].min()))
        for i, n in enumerate(names):
            sites[n][t] = data.site_xpos[i]
            rotations[n][t] = data.site_xmat[i].reshape(3, 3)
        com[t] = data.subtree_com[base]
    return Measured(margin, velocity, acceleration, sites, rotations, com, worst)


def stance_runs(motion: Motion, effector: str) -> list[tuple[int, int]]:
    """(start, end exclusive) frame runs where ``effector`` is in contact with one target: the IK's
    stances (``metadata["ik_stances"]``) when the contact labels run longer (``contact_lead``)."""
    stances = motion.metadata.get("ik_stances")
    if stances is not None:
        return [(int(a), int(b)) for name, _, a, b in stances if name == effector]
    column = motion.contact_targets[:, motion.contact_names.index(effector)]
    runs, start = [], 0
    for t in range(1, len(column) + 1):
        if t == len(column) or column[t] != column[start]:
            if column[start] >= 0:
                runs.append((start, t))
            start = t
    return runs


def com_margins(
    motion: Motion, measured: Measured, patches: dict[str, tuple[str, float, float]]
) -> np.ndarray:
    """(T,) CoM distance inside the support polygon [m] (nan where no support), from scipy's hull.

    ``patches``: effector -> (site, half length, half width).
    """
    from scipy.spatial import ConvexHull

    out = np.full(motion.num_frames, np.nan)
    for t in range(motion.num_frames):
        corners = []
        for effector, (site, hx, hy) in patches.items():
            if (
                effector in motion.contact_names
                and motion.contact_targets[t, motion.contact_names.index(effector)] >= 0
            ):
                R = measured.site_rotations[site][t]
                for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
                    corners.append((measured.sites[site][t] + R @ np.array([sx * hx, sy * hy, 0.0]))[:2])
        if len(corners) < 3:
            continue
        hull = ConvexHull(np.array(corners))
        # equations: n . x + c <= 0 inside, with unit n
        out[t] = float(np.min(-(hull.equations[:, :2] @ measured.com[t, :2] + hull.equations[:, 2])))
    return out


def quasi_static_mask(motion: Motion) -> np.ndarray:
    """(T,) frames inside the motion's quasi_static intervals."""
    mask = np.zeros(motion.num_frames, dtype=bool)
    for a, b in motion.metadata.get("quasi_static", []):
        mask |= (motion.times >= a) & (motion.times <= b)
    return mask
