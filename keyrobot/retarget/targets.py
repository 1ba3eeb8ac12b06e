"""Per-frame IK targets on the robot, from the character's effector frames.

Everything here is at robot scale in the world frame. Contacts: while a character
effector supports on a target, the robot's target for it is frozen at touchdown,
projected onto the contact surface (its plane through ``pos`` with ``normal``) and,
for oriented effectors, turned so the site's z axis is the surface normal. Between two
stances the small offset between the frozen and the raw trajectory is blended
linearly, so the swing target does not jump at lift-off or touchdown.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from keyrobot.errors import RetargetError
from keyrobot.motion import Motion
from keyrobot.retarget.config import EffectorMap, RetargetConfig
from keyrobot.retarget.scene_geoms import scene_geom_points
from keyrobot.retarget.swing import OWN_BODY_SWING_REACH, swing_lift, swing_retreat

EffectorFrames = dict[str, tuple[np.ndarray, np.ndarray]]
"""Character effector name -> (p_world (T, 3) [m], R_world (T, 3, 3)), at robot scale."""


@dataclass
class EffectorTargets:
    """Targets of one robot site over T frames.

    p_target_world (T, 3) [m]; R_target_world (T, 3, 3); contact (T,) bool (frozen stance);
    target_index (T,) int: index into the motion's target_names, -1 when free;
    weight (T,) [1/m]; orientation_weight (T,) [1/rad] (zeros when position only).
    """

    mapping: EffectorMap
    site: int
    p_target_world: np.ndarray
    R_target_world: np.ndarray
    contact: np.ndarray
    target_index: np.ndarray
    weight: np.ndarray
    orientation_weight: np.ndarray


def contact_intervals(column: np.ndarray) -> list[tuple[int, int, int]]:
    """Maximal runs (start, end exclusive, target index) of a contact column with index >= 0."""
    column = np.asarray(column)
    if column.shape[0] == 0:
        return []
    change = np.flatnonzero(column[1:] != column[:-1]) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [column.shape[0]]])
    keep = column[starts] >= 0
    return [(int(a), int(b), int(column[a])) for a, b in zip(starts[keep], ends[keep], strict=True)]


def contact_ramp(times: np.ndarray, contact: np.ndarray, ramp: float) -> np.ndarray:
    """(T,) in [0, 1]: 1 in contact, a smoothstep of the time to the nearest contact frame within ``ramp`` [s]."""
    if not contact.any():
        return np.zeros(times.shape[0])
    if ramp <= 0:
        return contact.astype(float)
    contact_times = times[contact]
    i = np.clip(np.searchsorted(contact_times, times), 1, len(contact_times)) - 1
    j = np.minimum(i + 1, len(contact_times) - 1)
    gap = np.minimum(np.abs(times - contact_times[i]), np.abs(times - contact_times[j]))
    x = np.clip(1.0 - gap / ramp, 0.0, 1.0)
    return np.where(contact, 1.0, x * x * (3.0 - 2.0 * x))


def rotation_blend(R_a: np.ndarray, R_b: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(N, 3, 3) the rotations a fraction ``s`` (N,) in [0, 1] of the way from ``R_a`` to ``R_b`` (N, 3, 3),
    along the geodesic; where the two are the same to 1e-12, the nearer one."""
    E = np.matmul(R_a.transpose(0, 2, 1), R_b)
    v = 0.5 * np.stack([E[:, 2, 1] - E[:, 1, 2], E[:, 0, 2] - E[:, 2, 0], E[:, 1, 0] - E[:, 0, 1]], axis=1)
    sin = np.linalg.norm(v, axis=1)
    angle = np.arctan2(sin, 0.5 * (np.trace(E, axis1=1, axis2=2) - 1.0))
    k = v / np.where(sin < 1e-12, 1.0, sin)[:, None]
    K = np.zeros_like(E)
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    a = (s * angle)[:, None, None]
    out = np.matmul(R_a, np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * np.matmul(K, K))
    same = sin < 1e-12
    out[same] = np.where((s[same] >= 0.5)[:, None, None], R_b[same], R_a[same])
    return out


def align_z(R: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """R (3, 3) turned by the smallest rotation that makes its z axis equal ``normal``."""
    z = R[:, 2]
    n = normal / np.linalg.norm(normal)
    axis = np.cross(z, n)
    s, c = np.linalg.norm(axis), float(np.dot(z, n))
    if s < 1e-12:
        return R.copy() if c > 0 else R @ np.diag([1.0, -1.0, -1.0])
    k = axis / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    turn = np.eye(3) + s * K + (1 - c) * K @ K
    return turn @ R


def surface_of(target: str, scene: dict) -> tuple[np.ndarray, np.ndarray]:
    """(point (3,), unit normal (3,)) of a contact target, world frame, robot scale."""
    if target == "ground":
        return np.zeros(3), np.array([0.0, 0.0, 1.0])
    for obj in scene.get("objects", []):
        entry = obj.get("targets", {}).get(target)
        if entry is not None:
            normal = np.asarray(entry.get("normal", [0.0, 0.0, 1.0]), dtype=float)
            return np.asarray(entry["pos"], dtype=float), normal / np.linalg.norm(normal)
    names = ["ground"] + [n for obj in scene.get("objects", []) for n in obj.get("targets", {})]
    raise RetargetError(
        f"contact target '{target}' is not in the motion's scene; targets: {', '.join(names)}"
    )


OBSTACLE_REACH = 0.03
"""m above a stance surface within which a scene geom counts as an obstacle for the sole patch."""


def _separating_axes(rect: np.ndarray) -> np.ndarray:
    """(k + 4, 2): the edge normals of a convex polygon (k, 2) and the coordinate and diagonal
    directions, which bound any other hull conservatively (the separating-axis test below)."""
    edges = np.roll(rect, -1, axis=0) - rect
    return np.concatenate(
        (np.stack((-edges[:, 1], edges[:, 0]), axis=1), [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, -1.0]])
    )


def _overlaps(moved: np.ndarray, obstacles: list[np.ndarray], axes: np.ndarray) -> np.ndarray:
    """(S,) bool: whether each of S placements (S, k, 2) of a convex polygon overlaps the convex hull
    of any obstacle point set (K, 2), by the separating axes ``axes`` (A, 2)."""
    projected = moved @ axes.T  # (S, k, A)
    low, high = projected.min(axis=1), projected.max(axis=1)
    hit = np.zeros(moved.shape[0], dtype=bool)
    for points in obstacles:
        other = points @ axes.T
        separated = (high <= other.min(axis=0)) | (other.max(axis=0) <= low)
        hit |= ~separated.any(axis=1)
    return hit


def clear_of_scene(
    p0: np.ndarray,
    R0: np.ndarray,
    patch: tuple[float, ...],
    clearance: float,
    scene: dict,
    max_shift: float = 0.15,
    toe_clearance: float = 0.0,
) -> np.ndarray:
    """A frozen stance point ``p0`` (3,) moved along the site's horizontal x axis (forward or back,
    the smaller move) until its support patch plus ``clearance`` [m] overlaps no scene geom that rises
    above the stance surface (a chair leg, the side of a box) within ``OBSTACLE_REACH``; in front of
    the toe ``toe_clearance`` [m] more (a heel lifting for the next swing pitches the foot about its
    toe edge, which sweeps the foot's upper front edge forward).

    The robot's feet are larger than a scaled human's (the OP3's 1.8x), so a stance the character
    placed just in front of a chair puts the robot's heel into the chair's legs. Returns ``p0``
    unchanged when it is already clear, when no shift up to ``max_shift`` clears it, or when
    ``clearance`` < 0 (off).
    """
    if clearance < 0 or len(patch) < 2:
        return p0
    obstacles = []
    for points in scene_geom_points(scene):
        low, high = points[:, 2].min(), points[:, 2].max()
        if high > p0[2] + 1e-3 and low < p0[2] + OBSTACLE_REACH:
            obstacles.append(points[:, :2])
    if not obstacles:
        return p0
    forward = R0[:2, 0] / max(np.linalg.norm(R0[:2, 0]), 1e-9)
    left = np.array([-forward[1], forward[0]])
    front, back, hy = patch[0] + clearance + toe_clearance, patch[0] + clearance, patch[1] + clearance
    corners = np.array([[front, hy], [-back, hy], [-back, -hy], [front, -hy]])
    rect = corners[:, :1] * forward + corners[:, 1:] * left

    # every candidate at once, in the order of preference: 0, +1 mm, -1 mm, +2 mm, ...
    steps = np.arange(1e-3, max_shift + 1e-9, 1e-3)
    shifts = np.concatenate(([0.0], np.stack((steps, -steps), axis=1).ravel()))
    moved = p0[:2] + shifts[:, None, None] * forward + rect  # (S, 4, 2)
    clear = ~_overlaps(moved, obstacles, _separating_axes(rect))
    if clear[0] or not clear.any():
        return p0
    out = p0.copy()
    out[:2] += shifts[int(np.argmax(clear))] * forward
    return out


def effector_targets(
    mapping: EffectorMap,
    site: int,
    frames: EffectorFrames,
    R_site_offset: np.ndarray,
    motion: Motion,
    scene: dict,
    ramp: float = 0.25,
    bars: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
    stance_clearance: float = -1.0,
    swing_clearance: float = -1.0,
    toe_clearance: float = 0.0,
    exact: bool = False,
) -> EffectorTargets:
    """Targets of one mapped effector; ``R_site_offset`` (3, 3) = site rotation in the neutral-pose frame.

    The task weight rises from ``weight`` to ``contact_weight`` over ``ramp`` [s] before each
    touchdown (and falls after each lift-off), so a contact never snaps the robot in one frame.
    ``bars``: target name -> (contact point (3,) [m], unit axis (3,)) of bar targets; a stance on a
    bar is frozen on the bar's contact line (the character's own point, e.g. a foot pitched onto
    its ball, may lie well off the bar), elsewhere on the target plane; with ``exact`` (a motion
    planned on this robot's body) it follows the plan exactly. A plane stance of an
    oriented effector with a support patch is moved out of scene geoms by ``clear_of_scene`` when
    ``stance_clearance`` >= 0 [m]; a swing target is lifted over scene geoms by ``swing_lift`` when
    ``swing_clearance`` >= 0 [m].
    """
    if mapping.effector not in frames:
        raise RetargetError(
            f"the character has no effector '{mapping.effector}' (mapped to robot site '{mapping.site}'); "
            f"effectors: {', '.join(sorted(frames))}"
        )
    p_raw, R_raw = frames[mapping.effector]
    T = p_raw.shape[0]
    p = p_raw.copy()
    R = R_raw @ R_site_offset
    column = np.full(T, -1, dtype=np.int32)
    if mapping.effector in motion.contact_names:
        column = motion.contact_targets[:, motion.contact_names.index(mapping.effector)].copy()
    contact = column >= 0
    runs = contact_intervals(column)
    offsets = []  # (frame, offset) at each stance's start and end
    for start, end, index in runs:
        name = motion.target_names[index]
        point, normal = surface_of(name, scene)
        if exact:  # the plan is on the robot's own body: its contact points and orientations are the robot's
            continue  # (a seated pelvis rolls about its seat point, a flat foot pivots on its front edge)
        if bars is not None and name in bars:
            # a bar (rung, pedal, handlebar): the site goes onto the bar's contact line
            bar_point, axis = bars[name]
            p0 = bar_point + np.dot(p_raw[start] - bar_point, axis) * axis
        else:
            p0 = p_raw[start] - np.dot(p_raw[start] - point, normal) * normal
        if mapping.orientation:
            R[start:end] = align_z(R[start], normal)
            if not (bars is not None and name in bars) and mapping.support_patch:
                p0 = clear_of_scene(
                    p0, R[start], mapping.support_patch, stance_clearance, scene, toe_clearance=toe_clearance
                )
        p[start:end] = p0
        offsets.append((start, p0 - p_raw[start]))
        offsets.append((end - 1, p0 - p_raw[end - 1]))
    if offsets:
        free = np.flatnonzero(~contact)
        keys = np.array([f for f, _ in offsets], dtype=float)
        values = np.array([o for _, o in offsets])
        for k in range(3):
            p[free, k] += np.interp(free, keys, values[:, k])
    if mapping.orientation and runs:
        # near a stance the swing orientation turns into the frozen one (no snap at touchdown)
        R_frozen = {start: R[start].copy() for start, _, _ in runs} | {
            end - 1: R[end - 1].copy() for _, end, _ in runs
        }
        edges = np.array(sorted(R_frozen))
        blend = contact_ramp(motion.times, contact, ramp)
        turning = np.flatnonzero(~contact & (blend > 0))
        if turning.size:
            nearest = edges[np.argmin(np.abs(edges[None, :] - turning[:, None]), axis=1)]
            frozen = np.stack([R_frozen[int(e)] for e in nearest])
            R[turning] = rotation_blend(R[turning], frozen, blend[turning])
    clears_swings = bool(mapping.orientation and mapping.support_patch and swing_clearance >= 0 and runs)
    if clears_swings:
        # only swings between plane stances (floor, box top): a foot climbing onto a bar (rung, pedal)
        # approaches it from the side, not over it
        # and only over steps: geoms no higher than OBSTACLE_REACH above the higher of the two stances
        bar_swing = np.zeros(T, dtype=bool)
        step_top = np.full(T, -np.inf)
        # (end frame, was a bar, surface height) of the stance before; a last stance-less sentinel at T
        previous: tuple[int, bool, float] = (0, False, -np.inf)
        stances: list[tuple[int, int, int | None]] = [*runs, (T, T, None)]
        for first, last, target in stances:
            is_bar = target is not None and bars is not None and motion.target_names[target] in bars
            height = p[first, 2] if first < T else -np.inf
            if is_bar or previous[1]:
                bar_swing[previous[0] : first] = True
            step_top[previous[0] : first] = max(height, previous[2]) + OBSTACLE_REACH
            previous = (last, is_bar, float(p[last - 1, 2]) if last > 0 else -np.inf)
        # with every swing onto or off a bar (op3/bicycle_mount's feet), the lift and the retreat below would be
        # discarded on every frame
        clears_swings = not np.all(bar_swing | contact)
    if clears_swings:
        near = contact_ramp(motion.times, contact, ramp)
        lift = swing_lift(
            p,
            R,
            contact,
            near,
            mapping.support_patch,
            swing_clearance,
            scene,
            motion.times,
            step_top=step_top,
            reach=OWN_BODY_SWING_REACH * swing_clearance if exact else None,
        )
        p[:, 2] += np.where(bar_swing, 0.0, lift)
        if exact:
            # the plan lifts the robot's own foot straight up beside a box it stands close to: hold it back
            retreat = swing_retreat(
                p, R, contact, mapping.support_patch, OWN_BODY_SWING_REACH * swing_clearance, scene,
                motion.times, step_top=step_top,
            )  # fmt: skip
            p[:, :2] += np.where(bar_swing[:, None], 0.0, retreat)
    weight = mapping.weight + (mapping.contact_weight - mapping.weight) * contact_ramp(
        motion.times, contact, ramp
    )
    orientation = weight * mapping.orientation_weight if mapping.orientation else np.zeros(T)
    return EffectorTargets(mapping, site, p, R, contact, column, weight, orientation)


def posture_targets(
    config: RetargetConfig,
    robot_joints: tuple[str, ...],
    neutral: np.ndarray,
    motion: Motion,
) -> tuple[np.ndarray, np.ndarray]:
    """(q_posture (T, J) [rad], weights (J,)): directly mapped joint angles, neutral where unmapped."""
    T = motion.num_frames
    q = np.tile(neutral, (T, 1))
    weights = np.ones(len(robot_joints))
    for item in config.joints:
        j = robot_joints.index(item.joint)
        weights[j] = item.weight
        if item.source is None:
            q[:, j] = neutral[j] + item.offset
            continue
        if item.source not in motion.joint_names:
            raise RetargetError(
                f"retarget.joints.{item.joint}: the character motion has no joint '{item.source}'; "
                f"joints: {', '.join(motion.joint_names)}"
            )
        q[:, j] = item.sign * motion.joint_positions[:, motion.joint_index(item.source)] + item.offset
    return q, weights
