"""Whole-body posture from task-space goals (pelvis, trunk lean, feet, hands), vectorised over N poses.

Our design (the source only says the swing leg follows from the pelvis and the foot point
by a knee angle from three lengths): the pelvis is placed directly; the trunk flexion
``lean`` is split equally between the spine and chest joints, the neck takes back half of
it so that the gaze stays ahead; each leg is solved analytically, 6-DOF to a full foot pose
(support feet) or in the plane of the leg's facing with neutral ankle and toe (swing foot
at transit); each arm is solved analytically to its palm target with the elbow pushed
backward-down-outward, the wrist neutral. A free arm hangs forward with the lean (arms
forward for balance), a free leg hangs slightly flexed.
"""

from __future__ import annotations

import functools
import weakref
from dataclasses import dataclass, field

import numpy as np

from keyrobot.character.ik import LimbSolution, leg_ik_pose, planar_limb_ik
from keyrobot.character.rotations import rot_y, rot_z, rot_zy
from keyrobot.character.skeleton import Skeleton

SIDES = ("l", "r")
ARM_COMFORT = 0.95
"""A held palm should be at most this fraction of the arm's length from the shoulder (elbow not locked)."""


@dataclass
class LegGoal:
    """Goal of one leg over N poses. ankle (N,3) [m] (NaN rows: free leg); R_foot (N,3,3);
    toe (N,) [rad]; planar (N,) bool (swing: knee plane from R_foot's heading, ankle/toe zero)."""

    ankle: np.ndarray
    R_foot: np.ndarray
    toe: np.ndarray
    planar: np.ndarray
    solution: LimbSolution | None = None  # a 6-DOF solution already computed for exactly this goal


@dataclass
class ArmGoal:
    """Goal of one arm over N poses: palm (N,3) [m] (NaN rows: free arm); the elbow goes toward
    :func:`default_pole`."""

    palm: np.ndarray


@dataclass
class PostureGoal:
    """N whole-body goals. root (N,3) [m]; yaw, tilt (pelvis forward pitch), lean (trunk flexion) (N,) [rad]."""

    root: np.ndarray
    yaw: np.ndarray
    tilt: np.ndarray
    lean: np.ndarray
    legs: dict[str, LegGoal] = field(default_factory=dict)
    arms: dict[str, ArmGoal] = field(default_factory=dict)
    R_root: np.ndarray | None = None
    """(N,3,3) ``root_rotation(yaw, tilt)`` when the caller already has it (it is not computed twice)."""
    hip_offsets: dict[str, np.ndarray] | None = None
    """``hip_offsets(skeleton, R_root)`` when the caller already has it."""


@dataclass
class PostureResult:
    """q (N,J) [rad]; R_root (N,3,3); excess (N,) largest reach shortfall [m] (0 = every goal reached);
    arm_strain: per arm, how far [m] the palm is beyond ARM_COMFORT of the arm's length;
    com (N,3) [m] the whole-body centre of mass."""

    q: np.ndarray
    R_root: np.ndarray
    excess: np.ndarray
    limb_excess: dict[str, np.ndarray]
    arm_strain: dict[str, np.ndarray]
    com: np.ndarray


def root_rotation(yaw: np.ndarray, tilt: np.ndarray) -> np.ndarray:
    """Pelvis rotation R_z(yaw) R_y(tilt): (N,) -> (N,3,3)."""
    return rot_zy(yaw, tilt)


def hip_offsets(skeleton: Skeleton, R_root: np.ndarray) -> dict[str, np.ndarray]:
    """Hip centre relative to the root in world axes, per side: (N,3)."""
    return {s: R_root @ skeleton.segments[skeleton.segment_index(f"{s}_thigh")].offset for s in SIDES}


def free_leg(skeleton: Skeleton, q: np.ndarray, side: str, rows: np.ndarray) -> None:
    """Write the hanging pose of a free leg into rows of q (in place)."""
    q[rows, skeleton.joint_index(f"{side}_hip_flex")] = -0.4
    q[rows, skeleton.joint_index(f"{side}_knee")] = 0.8
    q[rows, skeleton.joint_index(f"{side}_ank_flex")] = 0.0


@dataclass(frozen=True)
class _Tables:
    """A skeleton's columns, segments and constants that every posture solve uses (built once per skeleton)."""

    trunk: np.ndarray  # spine_flex, chest_flex, neck_flex columns
    shoulder_flex: np.ndarray  # (2,) per side
    shoulder_abd: np.ndarray
    elbow: np.ndarray
    arm: np.ndarray  # (2, 4) the arm IK's columns (shoulder flex, abd, rot; elbow) per side
    wrist: np.ndarray  # (4,) both wrists' columns
    thorax: int
    upperarms: np.ndarray  # (2,) segments
    hands: np.ndarray  # (2,) segments
    arm_segments: np.ndarray  # (2, 3) upper arm, forearm, hand per side
    arm_com: np.ndarray  # (2, 3, 3, 1) those segments' centres of mass in their frames
    band: np.ndarray  # (2, 2, 1) [near, far] comfortable palm distances per side
    masses: np.ndarray
    mass_total: float
    com_local: np.ndarray  # (S, 3, 1)
    palm: np.ndarray  # (3,) the palm point in the hand frame


_TABLES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _tables(skeleton: Skeleton) -> _Tables:
    """The posture tables of ``skeleton`` (cached)."""
    tables = _TABLES.get(skeleton)
    if tables is None:
        j, seg = skeleton.joint_index, skeleton.segment_index
        arm_segments = np.array([[seg(f"{s}_{n}") for n in ("upperarm", "forearm", "hand")] for s in SIDES])
        com_local = skeleton.com_offsets
        tables = _TABLES[skeleton] = _Tables(
            trunk=np.array([j("spine_flex"), j("chest_flex"), j("neck_flex")]),
            shoulder_flex=np.array([j(f"{s}_sho_flex") for s in SIDES]),
            shoulder_abd=np.array([j(f"{s}_sho_abd") for s in SIDES]),
            elbow=np.array([j(f"{s}_elbow") for s in SIDES]),
            arm=np.array([np.arange(4) + j(f"{s}_sho_flex") for s in SIDES]),
            wrist=np.array([j(f"{s}_sho_flex") + k for s in SIDES for k in (4, 5)]),
            thorax=seg("thorax"),
            upperarms=arm_segments[:, 0], hands=arm_segments[:, 2], arm_segments=arm_segments,
            arm_com=com_local[arm_segments][:, :, :, None],
            band=np.array([arm_band(skeleton, s) for s in SIDES])[:, :, None],
            masses=skeleton.mass_fractions, mass_total=float(skeleton.mass_fractions.sum()),
            com_local=com_local[:, :, None], palm=skeleton.effector_point("l_hand")[1],
        )  # fmt: skip
        assert np.array_equal(tables.palm, skeleton.effector_point("r_hand")[1])
    return tables


def solve_posture(skeleton: Skeleton, goal: PostureGoal) -> PostureResult:
    """Joint positions realising ``goal`` (all N poses at once); both legs, and both arms, go through their
    IK as one batch of 2N rows (the per-call overhead of numpy on a few rows dominates the cost)."""
    skeleton, d, t = skeleton, skeleton.dims, _tables(skeleton)
    N = goal.root.shape[0]
    q = np.zeros((N, len(skeleton.joint_names)))
    R_root = root_rotation(goal.yaw, goal.tilt) if goal.R_root is None else goal.R_root
    lean = np.asarray(goal.lean, float)
    pitch = lean + goal.tilt
    q[:, t.trunk[0]] = 0.5 * lean
    q[:, t.trunk[1]] = 0.5 * lean
    q[:, t.trunk[2]] = -0.5 * pitch
    excess: dict[str, np.ndarray] = {}
    comfort: dict[str, np.ndarray] = {}
    offs = hip_offsets(skeleton, R_root) if goal.hip_offsets is None else goal.hip_offsets
    _solve_legs(skeleton, goal, R_root, offs, q, excess)
    # Arms need the thorax frame: forward kinematics of the trunk only (legs do not matter).
    q[:, t.shoulder_flex] = -np.clip(0.1 + 1.4 * pitch, 0.0, 2.0)[:, None]
    q[:, t.shoulder_abd] = (0.12, -0.12)
    q[:, t.elbow] = -0.4
    # Every arm goes through the same IK (a free arm to the palm point of its default angles), so
    # the per-frame correction, which uses that IK, reproduces the key-poses exactly.
    tf = skeleton.forward_kinematics(q, goal.root, R_root)
    R_thorax = tf.rotations[:, t.thorax]
    # Centre of mass: every segment from this FK, the arm segments replaced after their IK below.
    seg_com = tf.positions + (tf.rotations @ t.com_local)[..., 0]
    # both arms as 2N rows, left then right: shoulder, palm target (a free arm's: its default palm point)
    shoulder = tf.positions[:, t.upperarms].transpose(1, 0, 2).reshape(2 * N, 3)
    palm = (tf.positions[:, t.hands] + tf.rotations[:, t.hands] @ t.palm).transpose(1, 0, 2)
    held = np.zeros((2, N), bool)
    for k, side in enumerate(SIDES):
        ag = goal.arms.get(side)
        if ag is not None:
            held[k] = ~np.isnan(ag.palm[:, 0])
            palm[k] = _where_rows(held[k], ag.palm, palm[k])
    palm = palm.reshape(2 * N, 3)
    pole = (pole_heading(R_root) @ _POLES).transpose(2, 0, 1).reshape(2 * N, 3)
    sol = planar_limb_ik(np.concatenate([R_thorax, R_thorax]), shoulder, palm, d.upper_arm, d.forearm + d.palm,
                         pole, -1.0)  # fmt: skip
    R_fa = sol.R_proximal @ rot_y(sol.angles[:, 3])
    wrist = sol.p_middle + R_fa @ np.array([0.0, 0.0, -d.forearm])
    # Every arm, free or held, takes its IK solution. (The code before this one meant a robot's free arm, whose
    # shoulder cannot rotate axially, to keep its default angles, but its test ``held | ~fixed_in_robot(...)``
    # inverted a Python bool, -1 or -2, both true: every arm was solved. Kept so: the outputs are unchanged.)
    q[:, t.arm] = sol.angles.reshape(2, N, 4).transpose(1, 0, 2)
    frames = np.stack([R_fa.reshape(2, N, 3, 3)] * 3, axis=2)  # upper arm, forearm, hand
    frames[:, :, 0] = sol.R_proximal.reshape(2, N, 3, 3)
    bases = np.stack([shoulder, sol.p_middle, wrist], axis=1).reshape(2, N, 3, 3)
    seg_com[:, t.arm_segments] = (bases + (frames @ t.arm_com[:, None])[..., 0]).transpose(1, 0, 2, 3)
    q[:, t.wrist] = 0.0
    arm_excess = np.where(held, sol.excess.reshape(2, N), 0.0)
    reach = np.linalg.norm(palm - shoulder, axis=1).reshape(2, N)
    strain = np.where(held, np.maximum(np.maximum(reach - t.band[:, 1], t.band[:, 0] - reach), 0), 0)
    for k, side in enumerate(SIDES):
        excess[f"{side}_arm"] = arm_excess[k]
        comfort[f"{side}_arm"] = strain[k]
    q[:, skeleton.fixed] = 0.0  # the DOFs the body lacks (a robot's toes, spine, wrists) stay at zero
    worst = functools.reduce(np.maximum, excess.values()) if excess else np.zeros(N)
    com = np.matmul(t.masses, seg_com) / t.mass_total
    return PostureResult(q, R_root, worst, excess, comfort, com)


def _solve_legs(skeleton: Skeleton, goal: PostureGoal, R_root: np.ndarray, offs: dict[str, np.ndarray], q: np.ndarray,
                excess: dict[str, np.ndarray]) -> None:  # fmt: skip
    """Write both legs' angles into q and their reach shortfalls into ``excess`` (in place); the legs still
    to solve go through one 6-DOF IK call together."""
    d = skeleton.dims
    N = goal.root.shape[0]
    legs = {}
    for side in SIDES:
        lg = goal.legs.get(side)
        if lg is None:
            free_leg(skeleton, q, side, np.ones(N, bool))
            continue
        free = np.isnan(lg.ankle[:, 0])
        ankle = np.where(free[:, None], goal.root + offs[side] - np.array([0, 0, d.leg]), lg.ankle) if free.any() \
            else lg.ankle
        hip = goal.root + offs[side]
        reuse = lg.solution is not None and not free.any()
        legs[side] = (lg, free, ankle, hip, lg.solution if reuse else None)
    # a leg swinging in its plane on every row takes the planar solution only: its 6-DOF one is not needed
    todo = [side for side, leg in legs.items() if leg[4] is None and not leg[0].planar.all()]
    if todo:
        six = leg_ik_pose(np.concatenate([R_root] * len(todo)), np.concatenate([legs[s][3] for s in todo]),
                          np.concatenate([legs[s][2] for s in todo]), np.concatenate([legs[s][0].R_foot for s in todo]),
                          d.thigh, d.shank, skeleton.hip_sequence)  # fmt: skip
        for k, side in enumerate(todo):
            rows = slice(k * N, (k + 1) * N)
            legs[side] = (*legs[side][:4], LimbSolution(six.angles[rows], six.excess[rows]))
    for side, (lg, free, ankle, hip, six) in legs.items():
        if lg.planar.any():
            pole = lg.R_foot[:, :, 0] * np.array([1.0, 1.0, 0.0])
            planar = planar_limb_ik(R_root, hip, ankle, d.thigh, d.shank, pole, 1.0, skeleton.hip_sequence)
            flat = np.concatenate([planar.angles, np.zeros((N, 2))], 1)
            if six is None:  # planar on every row
                angles, leg_excess = flat, planar.excess
            else:
                angles = np.where(lg.planar[:, None], flat, six.angles)
                leg_excess = np.where(lg.planar, planar.excess, six.excess)
        else:
            angles, leg_excess = six.angles, six.excess
        a = skeleton.joint_index(f"{side}_hip_flex")
        q[:, a : a + 6] = angles
        q[:, skeleton.joint_index(f"{side}_toe")] = np.where(lg.planar, 0.0, lg.toe)
        if free.any():
            free_leg(skeleton, q, side, free)
        excess[f"{side}_leg"] = _where_rows(~free, leg_excess, 0.0)


def _where_rows(rows: np.ndarray, a: np.ndarray, b: np.ndarray | float) -> np.ndarray:
    """``np.where`` of a per-row mask (N,) between a (N, ...) and b: ``a`` itself when every row takes it (the
    usual case: a batch's candidates share their contacts)."""
    if rows.all():
        return a
    return np.where(rows.reshape(rows.shape + (1,) * (np.ndim(a) - 1)), a, b)


def arm_band(skeleton: Skeleton, side: str) -> tuple[float, float]:
    """[m] the comfortable shoulder-to-palm distances of a held hand: up to ARM_COMFORT of the arm (elbow
    not locked) for a human; for a robot's body, the distances its elbow's range allows (1 mm inside)."""
    d = skeleton.dims
    length = d.upper_arm + d.forearm + d.palm
    if skeleton.body is None or skeleton.body.robot is None:
        return 0.0, ARM_COMFORT * length
    j = skeleton.joint_index(f"{side}_elbow")
    bend = max(abs(skeleton.lower[j]), abs(skeleton.upper[j]))
    straightest = min(abs(skeleton.lower[j]), abs(skeleton.upper[j])) if skeleton.lower[j] * skeleton.upper[j] > 0 else 0.0
    a, b = d.upper_arm, d.forearm + d.palm

    def span(angle: float) -> float:
        return float(np.sqrt(a * a + b * b + 2 * a * b * np.cos(angle)))

    return span(bend) + 0.001, span(straightest) - 0.001


POLE_LOCAL = {"l": np.array([-0.6, 0.5, -1.0]), "r": np.array([-0.6, -0.5, -1.0])}
"""Elbow pole per side in the pelvis heading frame: backward, outward and down."""
_POLES = np.stack([POLE_LOCAL[s] for s in SIDES], axis=1)  # (3, 2): both sides' poles as columns


def pole_heading(R_root: np.ndarray) -> np.ndarray:
    """(N,3,3) rotation about z by the pelvis heading, the frame of POLE_LOCAL."""
    return rot_z(np.arctan2(R_root[:, 1, 0], R_root[:, 0, 0]))


def default_pole(R_root: np.ndarray, side: str, lean: np.ndarray) -> np.ndarray:
    """Elbow pole (N,3): backward, outward and down in the pelvis heading frame."""
    return pole_heading(R_root) @ POLE_LOCAL[side]
