"""The contact model: a requested contact resolved against the scene and the skeleton.

A foot contact fixes the ball of the foot (the tip-toe pivot) and the foot heading; a
flat foot then has its sole centre (surfaces) or its ball (rungs, pedals) on the target.
A hand contact fixes the palm centre: on a bar, ``bar radius + palm gap`` from the bar
axis, above it and toward the actor (the object's -x side); on a surface, a palm gap along
the normal. A pelvis contact fixes the buttock seat point and the pelvis heading.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from keyrobot.character.skeleton import Skeleton
from keyrobot.errors import PlanningError
from keyrobot.planning.scenario import ContactSpec
from keyrobot.scene import Scene

PALM_GAP = 0.015
"""Distance [m] of the palm centre from the grasped surface (half the hand thickness)."""

BAR_STRIP = 0.004
"""[m] the least half width of the strip on which a flat sole lying across a bar is supported."""

SEAT_HALF = (0.08, 0.09)
"""Half extents [m] (along, across the heading) of the buttock support patch."""


@dataclass(frozen=True)
class Contact:
    """A resolved contact (world frame).

    point (3,): the effector point placed on the target; ball (3,) feet only; yaw [rad]
    foot or pelvis heading; ref: effector name whose point is ``point``.
    """

    effector: str
    target: str
    kind: str
    point: np.ndarray
    yaw: float
    ref: str
    where: str
    ball: np.ndarray | None = None
    strip: float | None = None
    """[m] a flat foot lying across a bar supports only on a strip this long (either side of ``point``)."""
    normal: np.ndarray | None = None
    """(3,) the direction in which the target pushes the effector (a hand on a bar: its approach
    direction); None: straight up."""
    flat: bool = False
    """The sole stays flat on this contact: a rigid robot foot on a bar or a pedal rests on its sole centre,
    and lifting its heel about the front edge would move it off."""

    def same_as(self, other: Contact | None) -> bool:
        """True when ``other`` is this contact (same target, point within 1 mm, heading within 0.5 deg)."""
        return (
            other is not None
            and other.target == self.target
            and float(np.linalg.norm(other.point - self.point)) < 1e-3
            and abs(np.angle(np.exp(1j * (other.yaw - self.yaw)))) < np.radians(0.5)
        )


def _rz(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def resolve(spec: ContactSpec, scene: Scene, skeleton: Skeleton, facing: float) -> Contact:
    """World placement of one requested contact."""
    target = scene.target(spec.target)
    if spec.target == "ground":
        base = np.array([spec.at[0], spec.at[1], 0.0]) if spec.at else np.zeros(3)
    else:
        off = np.array([spec.offset[0], spec.offset[1], 0.0])
        base = target.pos + _rz(target.yaw) @ off
        if spec.at is not None:
            base = np.array([spec.at[0], spec.at[1], target.pos[2]])
    d = skeleton.dims
    eff = spec.effector
    if eff in ("l_foot", "r_foot"):
        yaw = facing if spec.yaw is None else spec.yaw
        on_ball = (target.kind == "bar" or target.foot_point == "ball") and not skeleton.rigid_feet
        top = base + target.normal * target.radius
        fwd = _rz(yaw) @ np.array([1.0, 0.0, 0.0])
        if on_ball:
            ball = top
            return Contact(eff, spec.target, "foot", ball, yaw, f"{eff[0]}_toe", spec.where, ball)
        # a flat foot: its sole centre on the target (a rigid robot foot also on bars and pedals)
        sole_to_ball = d.ball_front - 0.5 * (d.ball_front - d.heel_back)
        strip = max(float(target.radius), BAR_STRIP) if target.kind == "bar" else None
        flat = skeleton.rigid_feet and (target.kind == "bar" or target.foot_point == "ball")
        return Contact(eff, spec.target, "foot", top, yaw, eff, spec.where, top + sole_to_ball * fwd, strip,
                       flat=flat)
    if eff in ("l_hand", "r_hand"):
        gap = PALM_GAP if skeleton.body is None or skeleton.body.palm_gap is None else skeleton.body.palm_gap
        if target.kind == "bar":
            fwd = _rz(target.yaw) @ np.array([1.0, 0.0, 0.0])
            approach = target.normal - 0.7 * fwd
            approach = approach / np.linalg.norm(approach)
            palm = base + (target.radius + gap) * approach
            normal = approach
        else:
            palm = base + gap * target.normal
            normal = np.asarray(target.normal, float)
        return Contact(eff, spec.target, "hand", palm, facing, eff, spec.where, normal=normal)
    if eff == "pelvis":
        yaw = facing if spec.yaw is None else spec.yaw
        return Contact(eff, spec.target, "seat", base.copy(), yaw, eff, spec.where)
    raise PlanningError(f"{spec.where}.effector: '{eff}' contacts are not supported by the planner yet")


def support_points(contact: Contact, skeleton: Skeleton, lift: float = 0.0) -> np.ndarray:
    """Horizontal support points (n, 2) [m] that ``contact`` adds to the support polygon.

    A flat foot gives its sole rectangle (heel to toe tip x breadth); a lifted foot (tip-toe,
    ``lift`` > 0) or a foot on its ball gives the ball-to-toe-tip patch; a hand its palm
    point; the pelvis the buttock patch.
    """
    d = skeleton.dims
    R = _rz(contact.yaw)[:2, :2]
    if contact.kind == "foot" and contact.strip is not None:  # a flat foot across a bar: a strip
        half, s = 0.5 * d.foot_breadth, contact.strip
        local = np.array([[-s, -half], [-s, half], [s, -half], [s, half]])
        return contact.point[:2] + local @ R.T
    if contact.kind == "foot":
        half = 0.5 * d.foot_breadth
        back = -d.heel_back - d.ball_front if (lift < 1e-3 and contact.ref.endswith("foot")) else -0.02
        front = d.toe_length
        local = np.array([[back, -half], [back, half], [front, -half], [front, half]])
        assert contact.ball is not None  # every foot contact has its ball point
        return contact.ball[:2] + local @ R.T
    if contact.kind == "seat":
        body = skeleton.body
        ax, ay = body.seat_half if body is not None and body.seat_half is not None else SEAT_HALF
        local = np.array([[-ax, -ay], [-ax, ay], [ax, -ay], [ax, ay]])
        return contact.point[:2] + local @ R.T
    return contact.point[None, :2].copy()


def sole_overlap(a: np.ndarray, b: np.ndarray) -> float:
    """How far [m] two convex horizontal outlines (n, 2) and (m, 2) (corners in any order) overlap: the
    least push along their edge normals that separates them (<= 0: apart by that much)."""
    from keyrobot.statics.hull import convex_hull

    depth = np.inf
    for outline in (convex_hull(a), convex_hull(b)):
        edges = np.roll(outline, -1, axis=0) - outline
        axes = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
        axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        pa, pb = a @ axes.T, b @ axes.T
        push = np.minimum(pa.max(axis=0) - pb.min(axis=0), pb.max(axis=0) - pa.min(axis=0))
        depth = min(depth, float(push.min()))
    return depth


FEET_GAP = 0.003
"""[m] the least gap between two flat soles on one surface. Seeded op3/box_step_up variations: feet 2.5 mm apart
passed the nominal dry-run, but the lifting foot touched the other in 3 of 6 robust variants; 3.4 mm apart passed
end to end (robust 6 of 6)."""


def check_feet_apart(contacts: dict[str, Contact], skeleton: Skeleton, pose: str) -> None:
    """Refuse a pose whose two flat feet stand on the same surface with their soles overlapping (a scene
    error: the robot's feet would be inside each other) or less than ``FEET_GAP`` apart, naming both feet
    and the overlap or gap."""
    feet = [
        (e, c) for e, c in sorted(contacts.items())
        if c.kind == "foot" and c.strip is None and not c.ref.endswith("_toe")
    ]  # fmt: skip
    for i, (name_a, a) in enumerate(feet):
        for name_b, b in feet[i + 1 :]:
            if abs(float(a.point[2]) - float(b.point[2])) > 1e-3:
                continue
            overlap = sole_overlap(support_points(a, skeleton), support_points(b, skeleton))
            both = f"the {pose} pose: {name_a} ({a.where}) and {name_b} ({b.where})"
            if overlap > 0.0:
                raise PlanningError(
                    f"{both} overlap by {1e3 * overlap:.1f} mm (their soles, {1e3 * skeleton.dims.foot_breadth:.0f} "
                    f"mm wide, would be inside each other); move them apart"
                )
            if -overlap < FEET_GAP:
                raise PlanningError(
                    f"{both} are {-1e3 * overlap:.1f} mm apart (their soles need {1e3 * FEET_GAP:.0f} mm between "
                    f"them, or a lifting foot touches the other); move them apart"
                )
