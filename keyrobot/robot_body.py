"""The robot's body as geometry: everything that follows from its MJCF, measured once on the compiled model.

Planning (a character with the robot's proportions), retargeting (sole and seat sites, support
patches) and the dry-run (support polygons) all read these numbers, so the three stages support
the robot on the same geometry and a new robot needs no hand-tuned lengths. Every value is
measured on the compiled MJCF at its zero pose (``qpos0``), in the base (torso) frame at that pose,
metres, kilograms, radians; the CoM is also measured at the neutral keyframe (``stand``).

Rules (documented in docs/retarget.md, "The robot's body"):

* Limbs: the serial chains of bodies below the last branching body of the base's subtree. The two
  limbs whose collision geoms reach lowest are the legs; of the others, the one whose far end lies
  farthest to the left (+y) and the one farthest to the right (-y) are the arms. Left is +y.
* Joint centres: the joints of a limb are grouped from each end: a group grows while one point lies
  within ``0.1 x`` the limb's extent of every joint axis in it (``_AXIS_TOLERANCE``). A group's
  centre is the least-squares point nearest to its axes; a single axis (a knee, an elbow) gives the
  point on it nearest to the centroid of the collision geoms of the segment it moves. Legs: hip group (from the base), ankle group (from the foot), knee = the
  joints between. Arms: shoulder group (from the base), elbow = the next group.
* Sole: the lowest faces of ALL the foot's collision geoms (points within ``_FACE_TOLERANCE`` of the
  lowest point, along the base's -z at the zero pose); the support polygon is their convex hull
  (scipy.spatial.ConvexHull). The sole frame has the base's axes at the zero pose, its origin at the
  centre of the polygon's bounding rectangle on the sole plane, and moves with the foot body.
* Hand: the ``l_hand``/``r_hand`` site when the MJCF has one, else the farthest point of the forearm's
  collision geoms along the elbow-to-forearm direction.
* Seat: with each hip flexed 90 degrees (thigh forward, about the hip joint whose axis is most
  lateral, clipped into the joint's config range) and everything else at zero, the collision geoms
  of the base and of the bodies between the base and the knees; the seat plane is their lowest
  point, the underside the convex hull of their points within ``_FACE_TOLERANCE`` of it, the seat
  patch the strip of the underside within ``2 x SEAT_STRIP_HALF_LENGTH`` of its rear end (the
  thighs' ends at the hips), and the seat point the centre of that strip's bounding rectangle. All seat values are in the base frame of
  that sitting pose (the torso upright).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from keyrobot.errors import ConfigError
from keyrobot.joint_mapping import configured_mappings, mapping_for_axis
from keyrobot.robot_config import RobotConfig
from keyrobot.statics.hull import convex_hull

_AXIS_TOLERANCE = 0.1  # x limb extent: joint axes this close to one point form one joint centre
_FACE_TOLERANCE = 0.001  # m: points this close to the lowest point belong to the lowest face
# m: the seat patch is the strip of the thighs' underside this far (x2) ahead of its rear end. A planned seat point
# is fixed to the pelvis while the robot sits on its thighs, so it drops a * lean below them for a point a ahead of the
# hip axes; the rear end has the smallest a, and seated thighs that slope down to the knees rest on it. op3/chair_sit
# hovered 5 mm over the stool with the underside's centre (56.5 mm ahead) and passes with this strip (31 mm ahead).
SEAT_STRIP_HALF_LENGTH = 0.006
_RIM_SAMPLES = 32  # points per circle where a cylinder's rim or a round shape is sampled
DEFAULT_JOINT_MARGIN = 0.05  # rad, as in keyrobot.retarget.config (the [retarget] joint_margin default)
DEFAULT_NEUTRAL_KEYFRAME = "stand"


@dataclass(frozen=True)
class JointGeometry:
    """One joint: its config range minus the joint margin [rad], its axis (3,) in the parent body frame
    and in the base frame at the zero pose (a mirrored axis shows as an opposite sign), its body."""

    name: str
    body: str
    lower: float
    upper: float
    axis_parent: tuple[float, float, float]
    axis_base: tuple[float, float, float]


@dataclass(frozen=True)
class Sole:
    """The support polygon of one foot.

    ``polygon`` (M, 2) [m]: hull vertices, counter-clockwise, in the sole frame (base axes at the zero
    pose, origin at the bounding rectangle's centre on the sole plane, attached to ``body``).
    ``pos_body`` (3,) and ``rotation_body`` (3, 3): the sole frame in the foot body frame
    (p_body = pos_body + rotation_body @ p_sole). ``points_body`` (M, 3): the hull vertices in the foot
    body frame. ``half_length``/``half_width``: the bounding rectangle. ``offset_from_ankle`` (2,):
    (forward, lateral) of the rectangle's centre from the ankle centre. ``geoms``: the collision geoms
    (ids of the compiled MJCF) that make up the sole.
    """

    body: str
    polygon: np.ndarray
    pos_body: np.ndarray
    rotation_body: np.ndarray
    points_body: np.ndarray
    half_length: float
    half_width: float
    offset_from_ankle: np.ndarray
    geoms: tuple[int, ...]


@dataclass(frozen=True)
class Leg:
    """One leg, base frame at the zero pose [m]: hip centre, knee axis point, ankle centre (3,) each."""

    side: str
    joints: tuple[str, ...]
    hip_joints: tuple[str, ...]
    knee_joints: tuple[str, ...]
    ankle_joints: tuple[str, ...]
    hip: np.ndarray
    knee: np.ndarray
    ankle: np.ndarray
    thigh_length: float
    shank_length: float
    ankle_height: float  # ankle centre above the sole plane
    sole: Sole
    foot_bodies: tuple[str, ...]  # the foot body and those below it
    shank_body: str  # the body of the knee joint

    @property
    def length(self) -> float:
        """Hip centre to the sole plane, straight leg [m]."""
        return float(self.hip[2] - self.ankle[2] + self.ankle_height)


@dataclass(frozen=True)
class Arm:
    """One arm, base frame at the zero pose [m]: shoulder and elbow centres, the hand point (3,) each.

    ``hand_body``/``hand_pos_body``: the hand point on its body (body frame); ``hand_site``: the MJCF
    site it came from, or None when it was derived from the forearm's collision geoms."""

    side: str
    joints: tuple[str, ...]
    shoulder_joints: tuple[str, ...]
    elbow_joints: tuple[str, ...]
    shoulder: np.ndarray
    elbow: np.ndarray
    hand: np.ndarray
    upper_arm_length: float
    forearm_length: float  # elbow centre to the hand point
    reach: float  # shoulder centre to the hand point
    hand_body: str
    hand_pos_body: np.ndarray
    hand_site: str | None
    forearm_bodies: tuple[str, ...]  # the elbow's body and those below it


@dataclass(frozen=True)
class Seat:
    """Where the robot rests on a seat, base frame of the sitting pose (hips flexed 90 degrees) [m].

    ``point`` (3,): centre of the patch's bounding rectangle on the seat plane; ``patch`` (M, 2): hull
    of the lowest points (x, y) about ``point``; ``half_length``/``half_width``: its bounding
    rectangle; ``from_pelvis`` (3,): ``point`` relative to the hip centres' midpoint; ``hip_flexion``:
    the hip joint angles of the sitting pose [rad]; ``touching``: the bodies whose geoms make the patch;
    ``bodies``: every body that can rest on a seat (the base and the bodies between it and the knees,
    those with collision geoms): the dry-run and the retargeting's contact labels count their contacts."""

    point: np.ndarray
    patch: np.ndarray
    half_length: float
    half_width: float
    from_pelvis: np.ndarray
    hip_flexion: dict[str, float]
    touching: tuple[str, ...]
    bodies: tuple[str, ...]


@dataclass(frozen=True)
class BodySite:
    """A point and frame the stages use, on ``body`` at ``pos`` (3,) with ``quat`` (4,) w-first (body frame).

    ``name`` is the conventional name (``l_sole``...) or, when the MJCF has a site of that name at
    another place, ``<name>_derived``; ``in_mjcf``: the MJCF's own site is this one (nothing to add)."""

    name: str
    body: str
    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    in_mjcf: bool


@dataclass(frozen=True)
class RobotBody:
    """Everything that follows from the robot's geometry (see the module docstring for the rules)."""

    robot: str
    base_body: str
    legs: dict[str, Leg]  # "l", "r"
    arms: dict[str, Arm]  # "l", "r"
    seat: Seat
    pelvis: np.ndarray  # (3,) hip-centre midpoint, base frame at the zero pose
    sole_plane_z: float  # base-frame z of the lower sole plane at the zero pose
    torso_top: float  # highest point of the base body's collision geoms above the sole plane
    height: float  # highest point of any collision geom above the sole plane (zero pose)
    body_masses: dict[str, float]  # [kg] per body of the base's subtree
    total_mass: float
    com_zero: np.ndarray  # (3,) base frame, zero pose
    # the neutral posture: the neutral keyframe, else (stand_keyframe None) mapped_neutral_qpos's; None with
    # neither
    com_stand: np.ndarray | None  # (3,) base frame
    stand_keyframe: str | None
    stand_qpos: np.ndarray | None  # (nq,) its configuration, the base where the keyframe or qpos0 has it
    stand_joint_positions: dict[str, float] | None  # its joint angles [rad]
    stand_pelvis_height: float | None  # pelvis above the lower sole
    joint_margin: float
    joints: dict[str, JointGeometry]
    sites: dict[str, BodySite]  # l_sole, r_sole, pelvis, sit, l_hand, r_hand

    def contact_bodies(self, effector: str) -> tuple[str, ...]:
        """Bodies whose contacts count for ``effector`` (l_foot, r_foot, l_hand, r_hand, pelvis, l_knee,
        r_knee); empty for other names."""
        side = effector[:1]
        if effector in ("l_foot", "r_foot"):
            return self.legs[side].foot_bodies
        if effector in ("l_hand", "r_hand"):
            return self.arms[side].forearm_bodies
        if effector in ("l_knee", "r_knee"):
            return (self.legs[side].shank_body,)
        if effector == "pelvis":
            return self.seat.bodies
        return ()

    @property
    def hip_width(self) -> float:
        """Distance between the hip centres [m]."""
        return float(np.linalg.norm(self.legs["l"].hip - self.legs["r"].hip))

    @property
    def leg_length(self) -> float:
        """Pelvis point to the sole plane, straight legs, zero pose [m]."""
        return float(self.pelvis[2] - self.sole_plane_z)


# ---------------------------------------------------------------------------------------- geometry helpers
def _lines_centre(points: np.ndarray, axes: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """The point nearest (least squares) to the lines ``points[i] + t axes[i]``; of several such
    points (parallel lines or one line), the one nearest to ``reference``."""
    projectors = np.eye(3)[None] - axes[:, :, None] * axes[:, None, :]
    a = projectors.sum(axis=0)
    b = np.einsum("nij,nj->i", projectors, points)
    delta, *_ = np.linalg.lstsq(a, b - a @ reference, rcond=1e-9)
    return reference + delta


def _line_distances(point: np.ndarray, points: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """(N,) distances of ``point`` to the lines ``points[i] + t axes[i]``."""
    offset = point[None] - points
    return np.linalg.norm(offset - np.sum(offset * axes, axis=1)[:, None] * axes, axis=1)


def _unit_circle(n: int = _RIM_SAMPLES) -> np.ndarray:
    angles = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([np.cos(angles), np.sin(angles), np.zeros(n)])


def _unit(vector: np.ndarray) -> np.ndarray | None:
    norm = float(np.linalg.norm(vector))
    return vector / norm if norm > 1e-9 else None


def geom_points(model: mujoco.MjModel, data: mujoco.MjData, geom: int, direction: np.ndarray) -> np.ndarray:
    """(P, 3) world points of a geom's surface: its extreme points along ``direction`` (3,), world.

    Exact for every primitive: boxes give their 8 corners and meshes their vertices (both contain
    their whole extreme face); round shapes give their exact extreme along ``direction``, one per end
    sphere of a capsule and one per end disc of a cylinder (its whole rim when ``direction`` is
    along its axis), so a capsule lying on a seat gives its contact line, not a sampled strip.
    """
    centre, rotation = data.geom_xpos[geom], data.geom_xmat[geom].reshape(3, 3)
    size, kind = model.geom_size[geom], int(model.geom_type[geom])
    d = rotation.T @ np.asarray(direction, float)
    d = d / max(float(np.linalg.norm(d)), 1e-12)
    types = mujoco.mjtGeom
    if kind == int(types.mjGEOM_BOX):
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
        local = signs * size
    elif kind == int(types.mjGEOM_MESH):
        mesh = model.geom_dataid[geom]
        start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        local = model.mesh_vert[start : start + count].astype(float)
    elif kind == int(types.mjGEOM_SPHERE):
        local = (size[0] * d)[None]
    elif kind == int(types.mjGEOM_CAPSULE):
        local = np.array([[0.0, 0.0, s * size[1]] for s in (-1, 1)]) + size[0] * d
    elif kind == int(types.mjGEOM_CYLINDER):
        radial = _unit(np.array([d[0], d[1], 0.0]))
        rim = _unit_circle() * size[0] if radial is None else (size[0] * radial)[None]
        local = np.concatenate([rim + np.array([0.0, 0.0, s * size[1]]) for s in (-1, 1)])
    elif kind == int(types.mjGEOM_ELLIPSOID):
        scaled = size * d
        local = (size * scaled / max(float(np.linalg.norm(scaled)), 1e-12))[None]
    else:  # planes, height fields: not part of a robot's body
        return np.zeros((0, 3))
    return centre + local @ rotation.T


def _collision_geoms(model: mujoco.MjModel, bodies: list[int]) -> list[int]:
    """Geoms of ``bodies`` that collide (contype or conaffinity set)."""
    return [
        g
        for b in bodies
        for g in range(model.body_geomadr[b], model.body_geomadr[b] + model.body_geomnum[b])
        if model.geom_contype[g] or model.geom_conaffinity[g]
    ]


def _lowest_face(
    model: mujoco.MjModel, data: mujoco.MjData, geoms: list[int], down_world: np.ndarray
) -> tuple[np.ndarray, float]:
    """(P, 3) world points of the geoms' lowest face along ``down_world`` and that lowest depth."""
    points = np.concatenate([geom_points(model, data, g, down_world) for g in geoms])
    depth = points @ down_world
    lowest = float(depth.max())
    return points[depth >= lowest - _FACE_TOLERANCE], lowest


def _clip_ahead(polygon: np.ndarray, x_cut: float) -> np.ndarray:
    """The part of a convex counter-clockwise polygon (M, 2) with x <= ``x_cut`` (one Sutherland-Hodgman pass)."""
    out = []
    for a, b in zip(polygon, np.roll(polygon, -1, axis=0), strict=True):
        a_in, b_in = a[0] <= x_cut, b[0] <= x_cut
        if a_in:
            out.append(a)
        if a_in != b_in:
            t = (x_cut - a[0]) / (b[0] - a[0])
            out.append(a + t * (b - a))
    return np.array(out) if len(out) >= 3 else polygon


def _bounding_rectangle(polygon: np.ndarray) -> tuple[np.ndarray, float, float]:
    """(centre (2,), half length (x), half width (y)) of the axis-aligned bounding rectangle."""
    low, high = polygon.min(axis=0), polygon.max(axis=0)
    return 0.5 * (low + high), float(0.5 * (high[0] - low[0])), float(0.5 * (high[1] - low[1]))


# ------------------------------------------------------------------------------------------- the measurer
class _Measurer:
    """One compiled model and the frames of its zero pose; helpers that express things in the base frame."""

    def __init__(self, config: RobotConfig) -> None:
        try:
            self.model = mujoco.MjModel.from_xml_path(str(config.mjcf_path))
        except ValueError as error:
            raise ConfigError(f"{config.mjcf_path}: MuJoCo cannot load the model: {error}") from None
        m = self.model
        self.config = config
        self.data = mujoco.MjData(m)
        self.base = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, config.base_body)
        if self.base < 0:
            raise ConfigError(
                f"{config.path}: key 'robot.base_body': '{config.base_body}' is not a body of "
                f"{config.mjcf_path}"
            )
        self.sole_z: dict[str, float] = {}  # side -> base-frame z of that foot's sole plane
        self.set_qpos(m.qpos0)

    def set_qpos(self, qpos: np.ndarray) -> None:
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        self.base_pos = self.data.xpos[self.base].copy()
        self.base_rot = self.data.xmat[self.base].reshape(3, 3).copy()

    def to_base(self, world: np.ndarray) -> np.ndarray:
        """World points (..., 3) -> base frame."""
        return (np.asarray(world) - self.base_pos) @ self.base_rot

    def name(self, body: int) -> str:
        return mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_BODY, body) or f"body{body}"

    def subtree(self, root: int) -> list[int]:
        m = self.model
        inside = {root}
        for b in range(root + 1, m.nbody):
            if m.body_parentid[b] in inside:
                inside.add(b)
        return sorted(inside)

    def children(self, body: int) -> list[int]:
        return [b for b in range(1, self.model.nbody) if self.model.body_parentid[b] == body and b != body]

    def joint_lines(self, bodies: list[int]) -> tuple[list[int], np.ndarray, np.ndarray]:
        """(joint ids, anchors (N, 3), unit axes (N, 3)) of the hinge and ball joints on ``bodies``, base frame."""
        m, d = self.model, self.data
        ids, anchors, axes = [], [], []
        for b in bodies:
            for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
                if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
                    ids.append(j)
                    anchors.append(self.to_base(d.xanchor[j]))
                    axes.append(self.base_rot.T @ d.xaxis[j])
                elif m.jnt_type[j] == mujoco.mjtJoint.mjJNT_BALL:
                    for k in range(3):
                        ids.append(j)
                        anchors.append(self.to_base(d.xanchor[j]))
                        axes.append(self.base_rot.T @ d.xmat[b].reshape(3, 3)[:, k])
        axes_array = np.array(axes, float).reshape(-1, 3)
        norms = np.linalg.norm(axes_array, axis=1, keepdims=True)
        return ids, np.array(anchors, float).reshape(-1, 3), axes_array / np.maximum(norms, 1e-12)

    def limbs(self) -> list[list[int]]:
        """Serial body chains below the last branching body of the base's subtree (one per leaf)."""
        limbs = []
        for leaf in self.subtree(self.base):
            if self.children(leaf):
                continue
            path = [leaf]
            while path[-1] != self.base:
                path.append(int(self.model.body_parentid[path[-1]]))
            path.reverse()  # base ... leaf
            start = max(i for i, b in enumerate(path[:-1]) if len(self.children(b)) > 1 or b == self.base)
            limb = path[start + 1 :]
            if self.joint_lines(limb)[0]:
                limbs.append(limb)
        return limbs

    def extreme(self, bodies: list[int], direction_base: np.ndarray) -> tuple[np.ndarray, float]:
        """(point (3,), depth) of the bodies' collision geoms farthest along ``direction_base``, base frame."""
        geoms = _collision_geoms(self.model, bodies)
        if not geoms:
            return np.full(3, np.nan), -np.inf
        direction = self.base_rot @ direction_base
        points = self.to_base(
            np.concatenate([geom_points(self.model, self.data, g, direction) for g in geoms])
        )
        depth = points @ direction_base
        i = int(np.argmax(depth))
        return points[i], float(depth[i])


def _groups(
    joint_ids: list[int], anchors: np.ndarray, axes: np.ndarray, tolerance: float, from_end: bool
) -> list[list[int]]:
    """Consecutive joint groups (indices into the lists) whose axes pass near one common point."""
    order = list(range(len(joint_ids)))
    if from_end:
        order.reverse()
    groups: list[list[int]] = []
    for i in order:
        if groups:
            trial = groups[-1] + [i]
            centre = _lines_centre(anchors[trial], axes[trial], anchors[trial].mean(axis=0))
            if (
                _line_distances(centre, anchors[trial], axes[trial]).max() <= tolerance
                or joint_ids[i] == joint_ids[groups[-1][-1]]
            ):
                groups[-1] = trial
                continue
        groups.append([i])
    return [sorted(g) for g in groups]


def _centre(anchors: np.ndarray, axes: np.ndarray, group: list[int], reference: np.ndarray) -> np.ndarray:
    return _lines_centre(anchors[group], axes[group], reference)


def _moved_geometry_centre(
    measurer: _Measurer, limb: _Limb, group: list[int], fallback: np.ndarray
) -> np.ndarray:
    """Base-frame centroid of the collision geoms on the body of a group's last joint (the segment it
    moves), or ``fallback`` when that body has none: the reference that places a lone joint axis's
    centre where the limb is (an elbow axis along x has no other place along itself)."""
    m = measurer.model
    geoms = _collision_geoms(m, [int(m.jnt_bodyid[limb.joint_ids[group[-1]]])])
    return measurer.to_base(measurer.data.geom_xpos[geoms]).mean(axis=0) if geoms else fallback


class _Limb:
    """A limb's bodies, joints (base frame lines at the zero pose) and extent."""

    def __init__(self, measurer: _Measurer, bodies: list[int]) -> None:
        self.bodies = bodies
        self.joint_ids, self.anchors, self.axes = measurer.joint_lines(bodies)
        m = measurer.model
        self.joint_names = tuple(
            dict.fromkeys(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or "" for j in self.joint_ids)
        )
        geoms = _collision_geoms(m, bodies)
        points = (
            measurer.to_base(
                np.concatenate([geom_points(m, measurer.data, g, np.array([0, 0, -1.0])) for g in geoms])
            )
            if geoms
            else self.anchors
        )
        self.points = points
        self.lowest = float(points[:, 2].min())
        far = np.linalg.norm(points - self.anchors[0], axis=1)
        self.end = points[int(np.argmax(far))]
        self.extent = float(max(far.max(), 1e-3))
        self.tolerance = _AXIS_TOLERANCE * self.extent

    def names(self, measurer: _Measurer, group: list[int]) -> tuple[str, ...]:
        m = measurer.model
        return tuple(
            dict.fromkeys(
                mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, self.joint_ids[i]) or "" for i in group
            )
        )


def _side_limbs(limbs: list[_Limb], what: str, config: RobotConfig) -> dict[str, _Limb]:
    left = [limb for limb in limbs if limb.end[1] > 0]
    right = [limb for limb in limbs if limb.end[1] < 0]
    if not left or not right:
        raise ConfigError(
            f"{config.mjcf_path}: cannot find a left (+y) and a right (-y) {what} below body "
            f"'{config.base_body}' (the robot's body is measured in its base frame: x forward, y left, z up)"
        )
    return {"l": left[0], "r": right[0]}


# --------------------------------------------------------------------------------------------- the parts
def _leg(measurer: _Measurer, limb: _Limb, side: str) -> Leg:
    config = measurer.config
    if len(limb.joint_ids) < 3:
        raise ConfigError(
            f"{config.mjcf_path}: the {side} leg has {len(limb.joint_ids)} joints; "
            "a leg needs a hip, a knee and an ankle joint"
        )
    top = _groups(limb.joint_ids, limb.anchors, limb.axes, limb.tolerance, from_end=False)
    bottom = _groups(limb.joint_ids, limb.anchors, limb.axes, limb.tolerance, from_end=True)
    hip_group = top[0]
    ankle_group = bottom[0]
    knee_group = [i for i in range(len(limb.joint_ids)) if i not in hip_group and i not in ankle_group]
    if not knee_group:
        raise ConfigError(
            f"{config.mjcf_path}: the {side} leg's joints ({', '.join(limb.joint_names)}) do not separate "
            "into hip, knee and ankle: no joint axis lies between the hip's and the ankle's"
        )
    hip = _centre(limb.anchors, limb.axes, hip_group, limb.anchors[hip_group].mean(axis=0))
    knee = _centre(
        limb.anchors, limb.axes, knee_group, _moved_geometry_centre(measurer, limb, knee_group, hip)
    )
    ankle = _centre(limb.anchors, limb.axes, ankle_group, knee)
    m = measurer.model
    foot_body_ids = [
        b
        for b in limb.bodies
        if limb.bodies.index(b) >= limb.bodies.index(int(m.jnt_bodyid[limb.joint_ids[ankle_group[-1]]]))
    ]
    sole = _sole(measurer, foot_body_ids, ankle, side)
    ankle_height = float(ankle[2] - measurer.sole_z[side])
    return Leg(
        side=side,
        joints=limb.joint_names,
        hip_joints=limb.names(measurer, hip_group),
        knee_joints=limb.names(measurer, knee_group),
        ankle_joints=limb.names(measurer, ankle_group),
        hip=hip,
        knee=knee,
        ankle=ankle,
        thigh_length=float(np.linalg.norm(knee - hip)),
        shank_length=float(np.linalg.norm(ankle - knee)),
        ankle_height=ankle_height,
        sole=sole,
        foot_bodies=tuple(measurer.name(b) for b in foot_body_ids),
        shank_body=measurer.name(int(m.jnt_bodyid[limb.joint_ids[knee_group[-1]]])),
    )


def _sole(measurer: _Measurer, foot_bodies: list[int], ankle: np.ndarray, side: str) -> Sole:
    m, d = measurer.model, measurer.data
    geoms = _collision_geoms(m, foot_bodies)
    if not geoms:
        names = ", ".join(measurer.name(b) for b in foot_bodies)
        raise ConfigError(
            f"{measurer.config.mjcf_path}: the {side} foot ({names}) has no collision geom to stand on"
        )
    down_world = -measurer.base_rot[:, 2]
    face_world, _ = _lowest_face(m, d, geoms, down_world)
    face = measurer.to_base(face_world)
    sole_z = float(face[:, 2].min())
    measurer.sole_z[side] = sole_z
    polygon_base = convex_hull(face[:, :2])
    centre_xy, half_length, half_width = _bounding_rectangle(polygon_base)
    centre_base = np.array([centre_xy[0], centre_xy[1], sole_z])
    foot = foot_bodies[0]
    foot_pos = measurer.to_base(d.xpos[foot])
    foot_rot = measurer.base_rot.T @ d.xmat[foot].reshape(3, 3)  # R_foot_base
    pos_body = foot_rot.T @ (centre_base - foot_pos)
    rotation_body = foot_rot.T  # sole frame (base axes) expressed in the foot frame
    polygon = polygon_base - centre_xy
    points_base = np.column_stack([polygon_base, np.full(len(polygon_base), sole_z)])
    return Sole(
        body=measurer.name(foot),
        polygon=polygon,
        pos_body=pos_body,
        rotation_body=rotation_body,
        points_body=(points_base - foot_pos) @ foot_rot,
        half_length=half_length,
        half_width=half_width,
        offset_from_ankle=centre_xy - ankle[:2],
        geoms=tuple(geoms),
    )


def _arm(measurer: _Measurer, limb: _Limb, side: str) -> Arm:
    config, m, d = measurer.config, measurer.model, measurer.data
    groups = _groups(limb.joint_ids, limb.anchors, limb.axes, limb.tolerance, from_end=False)
    if len(groups) < 2:
        raise ConfigError(
            f"{config.mjcf_path}: the {side} arm's joints ({', '.join(limb.joint_names)}) do not "
            "separate into a shoulder and an elbow"
        )
    shoulder = _centre(limb.anchors, limb.axes, groups[0], limb.anchors[groups[0]].mean(axis=0))
    elbow = _centre(
        limb.anchors, limb.axes, groups[1], _moved_geometry_centre(measurer, limb, groups[1], shoulder)
    )
    elbow_body = int(m.jnt_bodyid[limb.joint_ids[groups[1][-1]]])
    forearm = limb.bodies[limb.bodies.index(elbow_body) :]
    site_name = f"{side}_hand"
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site_name)
    if site >= 0:
        hand = measurer.to_base(d.site_xpos[site])
        hand_body = int(m.site_bodyid[site])
        hand_site: str | None = site_name
    else:
        geoms = _collision_geoms(m, forearm)
        if not geoms:
            raise ConfigError(
                f"{config.mjcf_path}: the {side} arm has neither a '{site_name}' site nor a "
                "forearm collision geom to find its hand point"
            )
        # the forearm points from the elbow to its geoms' centres; the hand is its farthest point that way
        direction = measurer.to_base(d.geom_xpos[geoms]).mean(axis=0) - elbow
        direction /= max(float(np.linalg.norm(direction)), 1e-12)
        candidates = [
            (measurer.to_base(geom_points(m, d, g, measurer.base_rot @ direction)), g) for g in geoms
        ]
        points, owner = max(
            ((p, g) for ps, g in candidates for p in ps), key=lambda item: item[0] @ direction
        )
        hand, hand_body = points, int(m.geom_bodyid[owner])
        hand_site = None
    body_pos = measurer.to_base(d.xpos[hand_body])
    body_rot = measurer.base_rot.T @ d.xmat[hand_body].reshape(3, 3)
    return Arm(
        side=side,
        joints=limb.joint_names,
        shoulder_joints=limb.names(measurer, groups[0]),
        elbow_joints=limb.names(measurer, groups[1]),
        shoulder=shoulder,
        elbow=elbow,
        hand=hand,
        upper_arm_length=float(np.linalg.norm(elbow - shoulder)),
        forearm_length=float(np.linalg.norm(hand - elbow)),
        reach=float(np.linalg.norm(hand - shoulder)),
        hand_body=measurer.name(hand_body),
        hand_pos_body=body_rot.T @ (hand - body_pos),
        hand_site=hand_site,
        forearm_bodies=tuple(measurer.name(b) for b in forearm),
    )


def _hip_flexion_joint(measurer: _Measurer, leg: Leg) -> tuple[int, float]:
    """(joint id, angle [rad]) that swings the thigh 90 degrees forward: the hip joint with the most
    lateral axis; the sign that moves the knee forward; clipped into the joint's config range."""
    m = measurer.model
    best, best_y, axis = -1, -1.0, np.zeros(3)
    for name in leg.hip_joints:
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        a = measurer.base_rot.T @ measurer.data.xaxis[j]
        if abs(a[1]) > best_y:
            best, best_y, axis = j, abs(a[1]), a
    thigh = leg.knee - leg.hip
    forward = float(np.cross(axis, thigh)[0])  # d(knee x)/d(angle) at the zero pose
    angle = math.copysign(math.pi / 2, forward)
    try:
        joint = measurer.config.joint(
            leg.hip_joints[
                [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in leg.hip_joints].index(best)
            ]
        )
        angle = float(np.clip(angle, joint.min_position, joint.max_position))
    except ConfigError:
        pass
    return best, angle


def _seat(measurer: _Measurer, legs: dict[str, Leg], pelvis: np.ndarray) -> Seat:
    m, d = measurer.model, measurer.data
    qpos = m.qpos0.copy()
    flexion: dict[str, float] = {}
    bodies = [measurer.base]
    for leg in legs.values():
        joint, angle = _hip_flexion_joint(measurer, leg)
        qpos[m.jnt_qposadr[joint]] = angle
        flexion[mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, joint) or ""] = angle
        knee_body = int(m.jnt_bodyid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, leg.knee_joints[0])])
        body = int(m.body_parentid[knee_body])
        while body not in (measurer.base, 0):
            bodies.append(body)
            body = int(m.body_parentid[body])
    measurer.set_qpos(qpos)
    try:
        geoms = _collision_geoms(m, bodies)
        face_world, _ = _lowest_face(m, d, geoms, -measurer.base_rot[:, 2])
        face = measurer.to_base(face_world)
        touching = sorted(
            {
                measurer.name(int(m.geom_bodyid[g]))
                for g in geoms
                if np.any(
                    measurer.to_base(geom_points(m, d, g, -measurer.base_rot[:, 2]))[:, 2]
                    <= face[:, 2].min() + _FACE_TOLERANCE
                )
            }
        )
    finally:
        measurer.set_qpos(m.qpos0)
    seat_z = float(face[:, 2].min())
    underside = convex_hull(face[:, :2])
    rear = float(underside[:, 0].min())
    patch_base = _clip_ahead(underside, rear + 2.0 * SEAT_STRIP_HALF_LENGTH)
    centre, half_length, half_width = _bounding_rectangle(patch_base)
    point = np.array([centre[0], centre[1], seat_z])
    return Seat(
        point=point,
        patch=patch_base - centre,
        half_length=half_length,
        half_width=half_width,
        from_pelvis=point - pelvis,
        hip_flexion=flexion,
        touching=tuple(touching),
        bodies=tuple(measurer.name(b) for b in sorted(set(bodies)) if _collision_geoms(m, [b])),
    )


def _joints(measurer: _Measurer, margin: float) -> dict[str, JointGeometry]:
    m, d = measurer.model, measurer.data
    joints = {}
    for item in measurer.config.joints:
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, item.name)
        body = int(m.jnt_bodyid[j])
        parent = int(m.body_parentid[body])
        r_body = d.xmat[body].reshape(3, 3)
        r_parent = d.xmat[parent].reshape(3, 3)
        axis_world = r_body @ m.jnt_axis[j]
        joints[item.name] = JointGeometry(
            name=item.name,
            body=measurer.name(body),
            lower=item.min_position + margin,
            upper=item.max_position - margin,
            axis_parent=tuple(float(v) for v in np.round(r_parent.T @ axis_world, 12)),  # type: ignore[arg-type]
            axis_base=tuple(float(v) for v in np.round(measurer.base_rot.T @ axis_world, 12)),  # type: ignore[arg-type]
        )
    return joints


_SITE_TOLERANCE = 1e-3  # m: an MJCF site this close to the derived point (same body) is used as it is
EFFECTOR_SITES = {
    "l_foot": "l_sole",
    "r_foot": "r_sole",
    "l_hand": "l_hand",
    "r_hand": "r_hand",
    "pelvis": "sit",
}
"""Effector -> the conventional name of its derived site (the root follows the ``pelvis`` site)."""


def _sites(
    measurer: _Measurer, legs: dict[str, Leg], arms: dict[str, Arm], pelvis: np.ndarray, seat: Seat
) -> dict[str, BodySite]:
    """The derived sites; an MJCF site of the same name on the same body, within 1 mm and 1 mrad, is used
    instead (its position and frame are the derived ones)."""
    m = measurer.model
    base = measurer.config.base_body
    wanted: dict[str, tuple[str, np.ndarray, np.ndarray]] = {
        "pelvis": (base, pelvis, np.eye(3)),
        "sit": (base, seat.point, np.eye(3)),
    }
    for side in ("l", "r"):
        sole = legs[side].sole
        wanted[f"{side}_sole"] = (sole.body, sole.pos_body, sole.rotation_body)
        wanted[f"{side}_hand"] = (arms[side].hand_body, arms[side].hand_pos_body, np.eye(3))
    sites = {}
    for key, (body, pos, rotation) in wanted.items():
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rotation, float).reshape(9))
        name, in_mjcf = key, False
        existing = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, key)
        if existing >= 0:
            same_body = measurer.name(int(m.site_bodyid[existing])) == body
            turn = 2.0 * math.acos(min(1.0, abs(float(np.dot(m.site_quat[existing], quat)))))
            if same_body and np.linalg.norm(m.site_pos[existing] - pos) <= _SITE_TOLERANCE and turn < 1e-3:
                in_mjcf = True
                pos, quat = m.site_pos[existing].copy(), m.site_quat[existing].copy()
            else:
                name = f"{key}_derived"
        sites[key] = BodySite(
            name=name,
            body=body,
            pos=(float(pos[0]), float(pos[1]), float(pos[2])),
            quat=(float(quat[0]), float(quat[1]), float(quat[2]), float(quat[3])),
            in_mjcf=in_mjcf,
        )
    return sites


def mapped_neutral_qpos(
    model: mujoco.MjModel, config: RobotConfig, joints: dict[str, JointGeometry]
) -> np.ndarray | None:
    """The robot's neutral posture on a model without the neutral keyframe (MuJoCo Menagerie's OP3 has none):
    the image of the character's neutral pose under ``[retarget.joints]``, each mapped joint at its ``offset``
    (mirrored with its axis, ``keyrobot.joint_mapping``) inside its range less the joint margin, the rest at
    qpos0; None when the config maps no joint."""
    qpos, mapped = model.qpos0.copy(), 0
    for name, (dof, sign, offset) in configured_mappings(config).items():
        if name not in joints:
            continue
        geometry = joints[name]
        _, offset = mapping_for_axis(geometry.axis_base, dof, sign, offset)
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        qpos[model.jnt_qposadr[j]] = float(np.clip(offset, geometry.lower, geometry.upper))
        mapped += 1
    return qpos if mapped else None


def _retarget_value(config: RobotConfig, key: str, default: object) -> object:
    return config.section("retarget").get(key, default)


_CACHE: dict[tuple[str, str, str, int], RobotBody] = {}


def robot_body(config: RobotConfig) -> RobotBody:
    """Measure the robot of ``config`` on its compiled MJCF (see the module docstring for the rules).

    Measured once per config and MJCF file state (cached; treat the arrays as read-only).
    Raises ``ConfigError`` naming the MJCF and what it lacks when a leg, an arm, a foot's collision
    geoms or a hand point cannot be found.
    """
    key = file_state(config)
    if key not in _CACHE:
        _CACHE[key] = _measure_body(config)
    return _CACHE[key]


def file_state(config: RobotConfig) -> tuple[str, str, str, int]:
    """The key of what is derived from a robot's files: the config's path and SHA-256, the MJCF's path and
    modification time (an edited MJCF is measured anew)."""
    return (str(config.path), config.sha256, str(config.mjcf_path), config.mjcf_path.stat().st_mtime_ns)


def _measure_body(config: RobotConfig) -> RobotBody:
    measurer = _Measurer(config)
    m, d = measurer.model, measurer.data
    limbs = [_Limb(measurer, bodies) for bodies in measurer.limbs()]
    by_height = sorted(limbs, key=lambda limb: limb.lowest)
    lowest_pair = by_height[:1]
    if by_height:  # the lowest limb and the lowest on the other side
        opposite = [limb for limb in by_height[1:] if np.sign(limb.end[1]) != np.sign(by_height[0].end[1])]
        lowest_pair += opposite[:1]
    legs_found = _side_limbs(lowest_pair, "leg", config)
    legs = {side: _leg(measurer, limb, side) for side, limb in sorted(legs_found.items())}
    others = [limb for limb in limbs if all(limb is not leg for leg in legs_found.values())]
    arms_found = _side_limbs(
        [max(others, key=lambda limb: limb.end[1]), min(others, key=lambda limb: limb.end[1])]
        if others
        else [],
        "arm",
        config,
    )
    arms = {side: _arm(measurer, limb, side) for side, limb in sorted(arms_found.items())}
    pelvis = 0.5 * (legs["l"].hip + legs["r"].hip)
    sole_plane = min(measurer.sole_z.values())
    seat = _seat(measurer, legs, pelvis)

    subtree = measurer.subtree(measurer.base)
    masses = {measurer.name(b): float(m.body_mass[b]) for b in subtree}
    total = float(m.body_subtreemass[measurer.base])
    com_zero = measurer.to_base(d.subtree_com[measurer.base])
    top_base = measurer.extreme([measurer.base], np.array([0.0, 0.0, 1.0]))[1]
    top_all = measurer.extreme(subtree, np.array([0.0, 0.0, 1.0]))[1]

    margin = _retarget_value(config, "joint_margin", DEFAULT_JOINT_MARGIN)
    if isinstance(margin, bool) or not isinstance(margin, int | float) or not 0.0 <= margin <= 0.5:
        raise ConfigError(
            f"{config.path}: key 'retarget.joint_margin': is {margin!r}, allowed range [0.0, 0.5]"
        )
    keyframe = _retarget_value(config, "neutral_keyframe", DEFAULT_NEUTRAL_KEYFRAME)
    key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, keyframe) if isinstance(keyframe, str) else -1
    joints = _joints(measurer, float(margin))
    com_stand = stand_q = stand_pelvis = None
    stand = m.key_qpos[key].copy() if key >= 0 else mapped_neutral_qpos(m, config, joints)
    if stand is not None:
        measurer.set_qpos(stand)
        com_stand = measurer.to_base(d.subtree_com[measurer.base])
        stand_q = {
            j.name: float(d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j.name)]])
            for j in config.joints
        }
        soles_world = [
            d.xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, leg.sole.body)]
            + d.xmat[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, leg.sole.body)].reshape(3, 3)
            @ leg.sole.pos_body
            for leg in legs.values()
        ]
        pelvis_world = measurer.base_pos + measurer.base_rot @ pelvis
        stand_pelvis = float(pelvis_world[2] - min(p[2] for p in soles_world))
        measurer.set_qpos(m.qpos0)
    return RobotBody(
        robot=config.name,
        base_body=config.base_body,
        legs=legs,
        arms=arms,
        seat=seat,
        pelvis=pelvis,
        sole_plane_z=sole_plane,
        torso_top=float(top_base - sole_plane),
        height=float(top_all - sole_plane),
        body_masses=masses,
        total_mass=total,
        com_zero=com_zero,
        com_stand=com_stand,
        stand_keyframe=keyframe if key >= 0 else None,  # type: ignore[arg-type]
        stand_qpos=stand,
        stand_joint_positions=stand_q,
        stand_pelvis_height=stand_pelvis,
        joint_margin=float(margin),
        joints=joints,
        sites=_sites(measurer, legs, arms, pelvis, seat),
    )
