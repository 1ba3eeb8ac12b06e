"""The CoM region of the supporting contacts and the robot's centre of mass inside it.

The region of a frame comes from the contacts that support the robot (feet, seat, hands
pushing; ``balance_region``): with every contact normal vertical it is the support polygon,
the convex hull projected on the ground (x, y) of the support patches (sole rectangles, seat
strip) and hand points; otherwise the multi-contact support region of ``keyrobot.statics``.
As half-planes ``A p_xy <= b`` an inward offset by a margin is exact (erosion of a convex
polygon by a disc), so "the CoM is at least ``margin`` inside" is ``A c <= b - margin``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from keyrobot.retarget.config import SEAT_EFFECTOR
from keyrobot.statics.hull import convex_hull
from keyrobot.vectors import cross


class SupportPolygon(NamedTuple):
    """Half-plane form: A (k, 2) unit outward normals, b (k,) offsets [m]; vertices (k, 2) CCW [m]."""

    A: np.ndarray
    b: np.ndarray
    vertices: np.ndarray


_OUTWARD = np.array([1.0, -1.0])
_CORNERS = np.array([[1.0, 1.0, 0.0], [-1.0, 1.0, 0.0], [-1.0, -1.0, 0.0], [1.0, -1.0, 0.0]])


def patch_corners(
    p_site_world: np.ndarray,
    R_site_world: np.ndarray,
    support: tuple[float, ...] | tuple[tuple[float, float], ...],
) -> np.ndarray:
    """(M, 2) ground projection of a support patch in a site's x-y plane: ``support`` is either the
    half sizes (x, y) [m] of a rectangle (its 4 corners) or the (M, 2) vertices of its polygon [m]."""
    points = np.asarray(support, float)
    if points.ndim == 1:
        local = _CORNERS * (points[0], points[1], 0.0)
    else:
        local = np.column_stack([points, np.zeros(len(points))])
    return (p_site_world + local @ R_site_world.T)[:, :2]


def support_polygon(points_xy: np.ndarray) -> SupportPolygon | None:
    """Half-plane form of the convex hull of the patch corners (n, 2); None when degenerate.

    The hull is the one every stage uses (keyrobot.statics.hull, scipy's Qhull)."""
    hull = convex_hull(points_xy)
    if len(hull) < 3:
        return None
    edges = np.concatenate((hull[1:], hull[:1])) - hull  # to the next vertex
    normals = edges[:, ::-1] * _OUTWARD  # (e_y, -e_x): outward for a counter-clockwise hull
    normals /= np.sqrt(np.add.reduce(normals * normals, axis=1))[:, None]
    return SupportPolygon(normals, np.add.reduce(normals * hull, axis=1), hull)


def signed_margin(polygon: SupportPolygon, p_xy: np.ndarray) -> float:
    """Distance [m] of a point inside the polygon to its boundary (negative outside)."""
    return float(np.min(polygon.b - polygon.A @ p_xy))


def support_schedule(supporting: np.ndarray, times: np.ndarray, lookahead: float) -> np.ndarray:
    """(T, C) bool: the supports the robot will stand on once the next contact within ``lookahead`` [s]
    lifts off: those supporting through the rest of the window from that lift-off on.

    Using these for the balance constraint makes the robot shift its CoM onto the remaining
    supports before a foot or the seat lifts off, instead of at lift-off. A contact that touches
    down before that lift-off counts (op3/bicycle_mount: the right foot lands on its pedal 0.3 s
    before the left leaves the floor; without it, the CoM was pulled over the hands and the saddle
    alone, by swinging the right leg 67 mm off its path). With no lift-off in the window the
    current supports are used, and so they are when nothing would support after it.
    """
    T = supporting.shape[0]
    end = np.searchsorted(times, times + lookahead, side="right")
    # Prefix sums: an effector supports throughout [a, b) when its count of non-supporting frames is 0.
    cumulative = np.vstack([np.zeros((1, supporting.shape[1]), int), np.cumsum(~supporting, axis=0)])
    frames = np.arange(T)
    # the first frame of the window at which a contact supporting at t has lifted off (T if none)
    lifted = np.zeros(supporting.shape, dtype=bool)
    lifted[:-1] = supporting[:-1] & ~supporting[1:]  # supporting at f, not at f + 1
    lift_frames = np.append(np.flatnonzero(lifted.any(axis=1)) + 1, T)  # T: none
    off = lift_frames[np.searchsorted(lift_frames, frames + 1)]  # the first lift-off after frame t
    in_window = off < end
    start = np.where(in_window, off, frames)
    stays = cumulative[end] - cumulative[start] == 0
    # a contact that lifts off at ``off`` and has not come back is gone; one that supports now and in
    # the rest of the window stays; one that lands before ``off`` and holds through the window joins
    stays &= in_window[:, None] | supporting
    empty = ~stays.any(axis=1)
    stays[empty] = supporting[empty]
    return stays


def approach_frames(contact: np.ndarray, times: np.ndarray, window: float) -> np.ndarray:
    """(T,) bool: the frames out of ``contact`` (T,) bool whose next touchdown is at most ``window`` [s] ahead."""
    contact = np.asarray(contact, bool)
    onsets = np.flatnonzero(contact & ~np.concatenate(([False], contact[:-1])))
    if onsets.size == 0:
        return np.zeros(contact.shape, dtype=bool)
    following = np.searchsorted(onsets, np.arange(contact.shape[0]))
    ahead = following < onsets.size
    onset_time = np.where(ahead, times[onsets[np.minimum(following, onsets.size - 1)]], np.inf)
    return ~contact & ahead & (onset_time - times <= window + 1e-9)


def steady_support(supporting: np.ndarray) -> np.ndarray:
    """(T, C) bool: effectors supporting in a frame and in both its neighbours.

    Frames resampled between two original frames count a contact only when it holds on
    both, so the balance polygon of an original frame must not rely on a contact that
    starts or ends there.
    """
    steady = supporting.copy()
    steady[1:] &= supporting[:-1]
    steady[:-1] &= supporting[1:]
    return steady


def quasi_static_frames(times: np.ndarray, metadata: dict) -> np.ndarray:
    """(T,) bool: frames inside a ``quasi_static`` interval or at a key pose flagged quasi-static."""
    mask = np.zeros(times.shape[0], dtype=bool)
    for interval in metadata.get("quasi_static", []) or []:
        start, end = float(interval[0]), float(interval[1])
        mask |= (times >= start - 1e-9) & (times <= end + 1e-9)
    for pose in metadata.get("keyposes", []) or []:
        if pose.get("quasi_static"):
            frame = int(np.argmin(np.abs(times - float(pose.get("time", 0.0)))))
            mask[frame] = True
    return mask


VERTICAL = 0.999  # cos of the largest tilt of a contact normal treated as vertical (2.6 deg)
FLOOR_FRICTION = 1.0  # the dry-run's default floor (keyrobot.safety.thresholds floor_friction)
OBJECT_FRICTION = 0.8  # a scene geom without its own coefficient (the dry-run's default)


class ContactSurfaces(NamedTuple):
    """Per frame and mapped effector: the inward normal (T, E, 3) of the surface it is in contact with
    and the friction (T, E) the statics use (MuJoCo's pair rule, times 1 - friction margin); zeros free."""

    normals: np.ndarray
    friction: np.ndarray


def body_friction(model: Any, body: int) -> float:
    """Largest sliding friction of a body's collision geoms (MuJoCo takes the larger of a pair's)."""
    geoms = range(model.body_geomadr[body], model.body_geomadr[body] + model.body_geomnum[body])
    values = [
        float(model.geom_friction[g, 0]) for g in geoms if model.geom_contype[g] or model.geom_conaffinity[g]
    ]
    return max(values, default=0.0)


def object_friction(scene: dict, target: str, floor_friction: float = FLOOR_FRICTION) -> float:
    """Sliding friction of the scene object that owns ``target`` (the floor for ``ground``)."""
    if target == "ground":
        return floor_friction
    owner = target.split(".", 1)[0]
    for obj in scene.get("objects", []):
        if obj.get("name") == owner:
            return max(
                (float(g.get("friction", OBJECT_FRICTION)) for g in obj.get("geoms", [])),
                default=OBJECT_FRICTION,
            )
    return OBJECT_FRICTION


def contact_surfaces(
    contact_targets: np.ndarray,
    target_names: tuple[str, ...],
    scene: dict,
    robot_friction: np.ndarray,
    friction_margin: float,
    floor_friction: float = FLOOR_FRICTION,
) -> ContactSurfaces:
    """Normals and friction of each effector's contact per frame; ``contact_targets`` (T, E) target indices
    (-1 free), ``robot_friction`` (E,) the friction of each effector's body."""
    from keyrobot.retarget.targets import surface_of
    from keyrobot.statics import effective_friction

    T, E = contact_targets.shape
    normals = np.zeros((T, E, 3))
    friction = np.zeros((T, E))
    for index in np.unique(contact_targets[contact_targets >= 0]):
        name = target_names[int(index)]
        _, normal = surface_of(name, scene)
        mu_env = object_friction(scene, name, floor_friction)
        for e in range(E):
            rows = contact_targets[:, e] == index
            normals[rows, e] = normal
            friction[rows, e] = effective_friction(float(robot_friction[e]), mu_env, friction_margin)
    return ContactSurfaces(normals, friction)


def surface_frames(R_world: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(k, 3, 3) frames [x, y, n] in the plane normal to ``normals`` (k, 3), x along the site's x axis."""
    x = R_world[:, :, 0] - np.einsum("ki,ki->k", R_world[:, :, 0], normals)[:, None] * normals
    norm = np.sqrt(np.einsum("ki,ki->k", x, x))
    if np.any(norm <= 1e-9):  # the site's x axis along the normal: any tangent will do
        x = np.where((norm > 1e-9)[:, None], x, cross(normals, np.array([0.0, 1.0, 0.0])))
        norm = np.sqrt(np.einsum("ki,ki->k", x, x))
    x = x / norm[:, None]
    return np.stack([x, cross(normals, x), normals], axis=2)


CORNER_SIGNS = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
BEARING_TOLERANCE = 0.003
"""m: a foot's patch corner this close to its lowest one (along the surface normal) still bears on the surface."""


def bears_on_corners(effector: str) -> bool:
    """Whether a patch effector bears only on the corners that touch (a foot, ``patch_points``), not on its
    whole patch laid flat (the seat, whose strip stands for thighs that roll over the seat)."""
    return effector != SEAT_EFFECTOR


def patch_points(
    p: np.ndarray, R: np.ndarray, half: np.ndarray, normals: np.ndarray, bearing: bool = False
) -> np.ndarray:
    """(N, 4, 3) contact points of a support patch (half sizes (2,) [m] in the site's x-y plane) at N site
    poses p (N, 3), R (N, 3, 3) on surfaces with ``normals`` (N, 3): its corners laid in the surface plane and
    turned by the site's x axis. With ``bearing`` (a foot), a pose whose corners do not all bear (a heel lifted
    about the toe edge) keeps only the corners within ``BEARING_TOLERANCE`` of the lowest, where they really
    are, projected onto the surface; each lifted corner is replaced by the nearest bearing one. A heel-up
    foot laid flat would count its heel, and the CoM could rest behind its toe edge (on op3/box_step_up's
    variations the plan had it there for 0.8 s, and the robot fell back)."""
    corners = CORNER_SIGNS * np.asarray(half, float)[:2]  # (4, 2)
    laid = p[:, None, :] + np.einsum("cj,nij->nci", corners, surface_frames(R, normals)[:, :, :2])
    if not bearing:
        return laid
    true = p[:, None, :] + np.einsum("cj,nij->nci", corners, R[:, :, :2])
    height = np.einsum("nci,ni->nc", true, normals)
    lowest = height.min(axis=1, keepdims=True)
    bears = height <= lowest + BEARING_TOLERANCE
    flat = bears.all(axis=1)
    if flat.all():
        return laid
    gap = np.linalg.norm(true[:, :, None, :] - true[:, None, :, :], axis=3)  # (N, 4, 4)
    nearest = np.argmin(np.where(bears[:, None, :], gap, np.inf), axis=2)  # (N, 4): itself if it bears
    rows = np.arange(len(p))[:, None]
    on_surface = true[rows, nearest] - (height[rows, nearest] - lowest)[..., None] * normals[:, None, :]
    return np.where(flat[:, None, None], laid, on_surface)


def effector_points(
    name: str, patch: tuple[float, ...], p: np.ndarray, R: np.ndarray, normals: np.ndarray
) -> np.ndarray:
    """(N, P, 3) the contact points of one effector at N poses p (N, 3), R (N, 3, 3) on surfaces with
    ``normals`` (N, 3): a patch effector's ``patch_points`` (a foot's bearing corners only), else its one point."""
    if not patch:
        return p[:, None, :]
    return patch_points(p, R, np.asarray(patch[:2], float), normals, bearing=bears_on_corners(name))


def statics_contacts(
    names: list[str],
    patches: list[tuple[float, ...]],
    bodies: list[int],
    p_world: np.ndarray,
    R_world: np.ndarray,
    normals: np.ndarray,
    friction: np.ndarray,
    active: np.ndarray,
) -> list:
    """The statics contacts of the ``active`` (E,) effectors at one frame: a patch effector's rectangle
    (half sizes ``patches[k]``) in the plane normal to its surface, turned by the site's x axis, of a foot only
    the corners that bear (``patch_points``); an effector without a patch (a hand) one point. p_world (E, 3),
    R_world (E, 3, 3), normals (E, 3)."""
    from keyrobot.statics import Contact

    keys = np.flatnonzero(active)
    if len(keys) == 0:
        return []
    out = []
    for k in keys:
        points = effector_points(names[k], patches[k], p_world[k][None], R_world[k][None], normals[k][None])[0]
        out.append(Contact(names[k], points, normals[k], float(friction[k]), bodies[k]))
    return out


def balance_region(contacts: list, mass: float) -> SupportPolygon | None:
    """The CoM region of the contacts: with every normal vertical, the convex hull of the contact points
    (vertical forces alone hold any CoM in it; we do not plan on friction couples between contacts at
    different heights); otherwise the multi-contact support region (``keyrobot.statics``)."""
    from keyrobot.statics import support_region

    if not contacts:
        return None
    if all(float(c.normal[2]) >= VERTICAL for c in contacts):
        return support_polygon(np.vstack([c.points[:, :2] for c in contacts]))
    region = support_region(contacts, mass)
    return None if region is None else SupportPolygon(region.A, region.b, region.vertices)


BAR_NORMAL_MIN = 1e-3
"""[m] a contact point this far or further from a bar's axis gets the bar's radial normal (closer: the target's)."""


def bar_normals(
    surfaces: ContactSurfaces,
    p_target_world: np.ndarray,
    targets: np.ndarray,
    target_names: tuple[str, ...],
    bars: dict[str, tuple[np.ndarray, np.ndarray]],
) -> ContactSurfaces:
    """The surfaces with every contact on a round bar (handlebar, rung) pushing along the bar's radius
    through the effector's target point, as MuJoCo's contact between a capsule and the forearm does: a
    forearm tip resting on a handlebar behind and above its axis is pushed back and up, not straight up.

    ``p_target_world`` (T, E, 3) [m], ``targets`` (T, E) target indices (-1 free); ``bars``: target name ->
    (a point on the axis (3,), unit axis (3,)). A point on the axis itself keeps the target's normal."""
    normals = surfaces.normals.copy()
    for name, (point, axis) in bars.items():
        if name not in target_names:
            continue
        rows = targets == target_names.index(name)
        if not rows.any():
            continue
        offset = p_target_world[rows] - point
        radial = offset - np.outer(offset @ axis, axis)
        length = np.sqrt(np.einsum("ki,ki->k", radial, radial))
        use = length >= BAR_NORMAL_MIN
        chosen = normals[rows]
        chosen[use] = radial[use] / length[use, None]
        normals[rows] = chosen
    return ContactSurfaces(normals, surfaces.friction)


def support_surfaces(
    model: Any,
    effectors: list,
    target_names: tuple[str, ...],
    scene: dict,
    robot: Any,
    bars: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
) -> ContactSurfaces:
    """The contact surfaces of the mapped ``effectors`` (``EffectorTargets``) over their contact frames,
    with the robot config's ``[statics] friction_margin`` and ``[safety] floor_friction``; with ``bars``
    (target name -> axis point, unit axis), contacts on round bars push radially (:func:`bar_normals`)."""
    from keyrobot.statics import parse_statics_section

    statics = parse_statics_section(robot.section("statics"), str(robot.path))
    floor = robot.section("safety").get("floor_friction", FLOOR_FRICTION)
    targets = np.stack([np.where(e.contact, e.target_index, -1) for e in effectors], axis=1)
    friction = np.array([body_friction(model, int(model.site_bodyid[e.site])) for e in effectors])
    surfaces = contact_surfaces(targets, target_names, scene, friction, statics.friction_margin, float(floor))
    if not bars:
        return surfaces
    p_target = np.stack([e.p_target_world for e in effectors], axis=1)
    return bar_normals(surfaces, p_target, targets, target_names, bars)
