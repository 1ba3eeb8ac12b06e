"""Per-frame IK targets on the robot, from the character's effector frames.

Everything here is at robot scale in the world frame. Contacts: while a character
effector supports on a target, the robot's target for it is frozen at touchdown,
projected onto the contact surface (its plane through ``pos`` with ``normal``) and,
for oriented effectors, turned so the site's z axis is the surface normal. Between two
stances the small offset between the frozen and the raw trajectory is blended
linearly, so the swing target does not jump at lift-off or touchdown.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from keyrobot.character.rotations import quat_to_matrix
from keyrobot.errors import RetargetError
from keyrobot.motion import Motion
from keyrobot.retarget.config import EffectorMap, RetargetConfig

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
    runs = []
    start = 0
    T = column.shape[0]
    for t in range(1, T + 1):
        if t == T or column[t] != column[start]:
            if column[start] >= 0:
                runs.append((start, t, int(column[start])))
            start = t
    return runs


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


def rotation_blend(R_a: np.ndarray, R_b: np.ndarray, s: float) -> np.ndarray:
    """The rotation a fraction ``s`` in [0, 1] of the way from R_a to R_b (geodesic)."""
    E = R_a.T @ R_b
    v = 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    sin = float(np.linalg.norm(v))
    angle = float(np.arctan2(sin, 0.5 * (np.trace(E) - 1.0)))
    if sin < 1e-12:
        return R_b.copy() if s >= 0.5 else R_a.copy()
    k = v / sin
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    a = s * angle
    return R_a @ (np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K)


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


def geom_hull_points(geom: dict) -> np.ndarray | None:
    """(K, 3) world points whose convex hull contains a scene geom (box, cylinder, capsule), or None."""
    pos = np.asarray(geom.get("pos", [0.0, 0.0, 0.0]), dtype=float)
    R = quat_to_matrix(np.asarray(geom.get("quat", [1.0, 0.0, 0.0, 0.0]), float))
    size = np.asarray(geom.get("size", []), dtype=float)
    kind = geom.get("type")
    if kind == "box" and size.shape[0] >= 3:
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * size[:3]
        return pos + corners @ R.T
    if kind in ("cylinder", "capsule") and size.shape[0] >= 2:
        radius, half = size[0], size[1]
        angles = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
        # a 16-gon circumscribing the circle (radius / cos(pi / 16))
        ring = radius / np.cos(np.pi / 16) * np.stack([np.cos(angles), np.sin(angles), np.zeros(16)], axis=1)
        extra = radius if kind == "capsule" else 0.0
        points = []
        for end in (-1.0, 1.0):
            centre = np.array([0.0, 0.0, end * (half + extra)])
            points.append(centre + ring)
            points.append(centre + ring[:, [2, 0, 1]])
            points.append(centre + ring[:, [0, 2, 1]])
        return pos + np.concatenate(points) @ R.T
    return None


def scene_geom_points(scene: dict[str, Any]) -> Iterator[np.ndarray]:
    """Corner points (N, 3) [m, world] of every geom of ``metadata["scene"]`` that has a hull."""
    for obj in scene.get("objects", []):
        for geom in obj.get("geoms", []):
            points = geom_hull_points(geom)
            if points is not None:
                yield points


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


OWN_BODY_SWING_REACH = 2.0
"""On a motion planned on the robot's own body, a swing sole is lifted wherever it comes within this many
swing clearances of a geom's footprint, at lift-off and touchdown too (elsewhere the reach is the clearance,
fading out near a contact). Such a plan's stances are followed exactly, with no stance clearance: the OP3's
trailing foot on op3/box_step_up stands 8.6 mm from the box and rose 13 mm from its face, where a robust
variant tilted 0.03 rad hit it. With 2: op3/box_step_up's seeded variations pass 3 of 20 (0 with 1), kr2's 5 of
6 robust variants (4); a human-scale box_step_up, whose stances are cleared of the box, fell to 3 of 6 with it."""


def swing_lift(
    p: np.ndarray,
    R: np.ndarray,
    contact: np.ndarray,
    near_contact: np.ndarray,
    patch: tuple[float, ...],
    clearance: float,
    scene: dict,
    times: np.ndarray,
    lead: float = 0.3,
    step_top: np.ndarray | None = None,
    reach: float | None = None,
) -> np.ndarray:
    """(T,) upward shift [m] of a swing target so its sole (``patch`` in the site's x-y plane, sampled
    along its edges) passes ``clearance`` above every scene geom it crosses (a box edge).

    The robot's feet are longer than a scaled human's (the OP3's 1.8x), so a swing the character's
    toe clears catches the box's edge. Per free frame the need is the depth of the lowest sole point
    below ``top + clearance`` of the geoms whose footprint (grown by ``clearance``) is under it; the
    clearance fades out with ``near_contact`` (T,) in [0, 1] (1 at a touchdown, so the foot still
    lands). The lift is the need's running maximum over ``lead`` [s] either side, smoothed, and zero
    in contact. ``step_top`` (T,) [m]: geoms whose top is higher are not stepped over (ignored). ``reach``
    [m]: the footprint growth instead, the same at lift-off and touchdown (``OWN_BODY_SWING_REACH``)."""
    T = p.shape[0]
    lift = np.zeros(T)
    if clearance < 0 or len(patch) < 2 or contact.all():
        return lift
    from keyrobot.statics.hull import convex_hull

    obstacles = []
    for points in scene_geom_points(scene):
        hull = convex_hull(points[:, :2])
        if len(hull) < 3:
            continue
        edges = np.roll(hull, -1, axis=0) - hull
        normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        obstacles.append((normals, np.sum(normals * hull, axis=1), float(points[:, 2].max())))
    if not obstacles:
        return lift
    hx, hy = patch[0], patch[1]
    xs = np.linspace(-hx, hx, 9)
    local = np.concatenate([np.stack([xs, np.full(9, side), np.zeros(9)], axis=1) for side in (-hy, hy)])
    # every free frame at once: F frames x 18 sole points
    free = np.flatnonzero(~contact)
    soles = p[free, None, :] + local @ R[free].transpose(0, 2, 1)  # (F, 18, 3)
    c = clearance * (1.0 - near_contact[free])
    need_free = np.zeros(free.shape[0])
    for normals, offsets, top in obstacles:
        grown = c[:, None] if reach is None else reach
        over = np.max(soles[:, :, :2] @ normals.T - offsets, axis=2) <= grown  # (F, 18)
        if step_top is not None:
            over &= ~(top > step_top[free])[:, None]
        lowest = np.min(np.where(over, soles[:, :, 2], np.inf), axis=1)
        need_free = np.maximum(need_free, np.where(over.any(axis=1), top + c - lowest, -np.inf))
    need = np.zeros(T)
    need[free] = need_free
    if not need.any():
        return lift
    dt = float(np.median(np.diff(times))) if T > 1 else 1.0
    half = max(1, round(lead / dt))
    padded = np.pad(need, half)
    window = np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1)
    envelope = window.max(axis=1)
    kernel = np.hanning(2 * half + 3)[1:-1]
    kernel /= kernel.sum()
    lift = np.convolve(np.pad(envelope, half, mode="edge"), kernel, mode="valid")
    lift = np.maximum(lift, need) * (1.0 - near_contact)
    lift[contact] = 0.0
    return lift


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
        for t in np.flatnonzero(~contact & (blend > 0)):
            nearest = int(edges[np.argmin(np.abs(edges - t))])
            R[t] = rotation_blend(R[t], R_frozen[nearest], float(blend[t]))
    if mapping.orientation and mapping.support_patch and swing_clearance >= 0 and runs:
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
