"""Swing targets kept clear of scene geoms: lifted over a box edge, and held back from a box face.

The robot's feet are longer than a scaled human's (the OP3's 1.8x), and a plan on the robot's own body
lifts a trailing foot straight up a few millimetres in front of the box it steps onto. Both corrections
work on the swing frames of one effector's targets and leave its stances alone.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np

from keyrobot.retarget.scene_geoms import geoms_key, hull_points

OWN_BODY_SWING_REACH = 2.0
"""On a motion planned on the robot's own body, a swing sole is lifted wherever it comes within this many
swing clearances of a geom's footprint, at lift-off and touchdown too (elsewhere the reach is the clearance,
fading out near a contact). Such a plan's stances are followed exactly, with no stance clearance: the OP3's
trailing foot on op3/box_step_up stands 8.6 mm from the box and rose 13 mm from its face, where a robust
variant tilted 0.03 rad hit it. With 2: op3/box_step_up's seeded variations pass 3 of 20 (0 with 1), kr2's 5 of
6 robust variants (4); a human-scale box_step_up, whose stances are cleared of the box, fell to 3 of 6 with it."""


class Footprint(NamedTuple):
    """A scene geom seen from above: its convex outline's outward edge normals (K, 2) and offsets (K,)
    (a point x is inside where every ``normals @ x - offsets`` <= 0), and its top height [m]."""

    normals: np.ndarray
    offsets: np.ndarray
    top: float


def footprints(scene: dict[str, Any]) -> list[Footprint]:
    """The footprint of every scene geom with a hull (``metadata["scene"]``); once per distinct set of geoms
    (each swinging foot asks)."""
    return list(_footprints(geoms_key(scene)))


@lru_cache(maxsize=16)
def _footprints(key: tuple) -> tuple[Footprint, ...]:
    from keyrobot.statics.hull import convex_hull

    out = []
    for points in hull_points(key):
        hull = convex_hull(points[:, :2])
        if len(hull) < 3:
            continue
        edges = np.roll(hull, -1, axis=0) - hull
        normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        out.append(Footprint(normals, np.sum(normals * hull, axis=1), float(points[:, 2].max())))
    return tuple(out)


class _SoleBounds(NamedTuple):
    """Per free frame the sole's centre (F, 2) and its lowest point's height (F,) [m], and the patch's
    half-diagonal [m]: what :func:`_near` bounds a sole by."""

    centre: np.ndarray
    lowest: np.ndarray
    half_diagonal: float


def _sole_bounds(p: np.ndarray, free: np.ndarray, soles: np.ndarray, patch: tuple[float, ...]) -> _SoleBounds:
    """The :class:`_SoleBounds` of the sole points ``soles`` (F, 18, 3) at the ``free`` frames of ``p``."""
    return _SoleBounds(p[free, :2], soles[:, :, 2].min(axis=1), float(np.hypot(patch[0], patch[1])))


def _near(bounds: _SoleBounds, footprint: Footprint, reach: float, above: float) -> np.ndarray:
    """Indices of the free frames whose sole may have a point within ``reach`` [m] of the footprint's edges
    (``normals @ x - offsets`` <= reach for every edge) and less than ``above`` [m] over its top; no point of
    the other frames' soles is, so each geom's exact test runs only on the frames near it. The bound is
    exact: a sole point is at most the patch's half-diagonal from the sole's centre (the site)."""
    signed = bounds.centre @ footprint.normals.T - footprint.offsets
    close = signed.max(axis=1) <= reach + bounds.half_diagonal
    return np.flatnonzero(close & (bounds.lowest < footprint.top + above))


def _sole_points(p: np.ndarray, R: np.ndarray, frames: np.ndarray, patch: tuple[float, ...]) -> np.ndarray:
    """(F, 18, 3) world points along both long edges of the sole patch at ``frames``."""
    hx, hy = patch[0], patch[1]
    xs = np.linspace(-hx, hx, 9)
    local = np.concatenate([np.stack([xs, np.full(9, side), np.zeros(9)], axis=1) for side in (-hy, hy)])
    return p[frames, None, :] + local @ R[frames].transpose(0, 2, 1)


def _half_window(times: np.ndarray, lead: float) -> int:
    """Frames in ``lead`` [s] at the median frame period of ``times`` (at least 1)."""
    dt = float(np.median(np.diff(times))) if times.shape[0] > 1 else 1.0
    return max(1, round(lead / dt))


def _envelope(need: np.ndarray, times: np.ndarray, lead: float) -> np.ndarray:
    """(T,) the running maximum of ``need`` over ``lead`` [s] either side, smoothed (Hann), never below it."""
    half = _half_window(times, lead)
    window = np.lib.stride_tricks.sliding_window_view(np.pad(need, half), 2 * half + 1)
    kernel = np.hanning(2 * half + 3)[1:-1]
    kernel /= kernel.sum()
    smooth = np.convolve(np.pad(window.max(axis=1), half, mode="edge"), kernel, mode="valid")
    return np.maximum(smooth, need)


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

    A swing the character's toe clears catches the box's edge with the robot's longer foot. Per free frame
    the need is the depth of the lowest sole point below ``top + clearance`` of the geoms whose footprint
    (grown by ``clearance``) is under it; the clearance fades out with ``near_contact`` (T,) in [0, 1] (1 at
    a touchdown, so the foot still lands). The lift is the need's running maximum over ``lead`` [s] either
    side, smoothed, and zero in contact. ``step_top`` (T,) [m]: geoms whose top is higher are not stepped
    over (ignored). ``reach`` [m]: the footprint growth instead, the same at lift-off and touchdown
    (``OWN_BODY_SWING_REACH``)."""
    T = p.shape[0]
    lift = np.zeros(T)
    if clearance < 0 or len(patch) < 2 or contact.all():
        return lift
    obstacles = footprints(scene)
    if not obstacles:
        return lift
    free = np.flatnonzero(~contact)
    soles = _sole_points(p, R, free, patch)
    bounds = _sole_bounds(p, free, soles, patch)
    c = clearance * (1.0 - near_contact[free])
    need_free = np.zeros(free.shape[0])
    for footprint in obstacles:
        normals, offsets, top = footprint.normals, footprint.offsets, footprint.top
        rows = _near(bounds, footprint, clearance if reach is None else reach, clearance)
        if step_top is not None:
            rows = rows[~(top > step_top[free[rows]])]
        if rows.size == 0:
            continue
        grown = c[rows, None] if reach is None else reach
        near_soles = soles[rows]
        over = np.max(near_soles[:, :, :2] @ normals.T - offsets, axis=2) <= grown  # (F', 18)
        lowest = np.min(np.where(over, near_soles[:, :, 2], np.inf), axis=1)
        need_free[rows] = np.maximum(need_free[rows], np.where(over.any(axis=1), top + c[rows] - lowest, -np.inf))
    need = np.zeros(T)
    need[free] = need_free
    if not need.any():
        return lift
    lift = _envelope(need, times, lead) * (1.0 - near_contact)
    lift[contact] = 0.0
    return lift


def swing_retreat(
    p: np.ndarray,
    R: np.ndarray,
    contact: np.ndarray,
    patch: tuple[float, ...],
    standoff: float,
    scene: dict,
    times: np.ndarray,
    lead: float = 0.3,
    step_top: np.ndarray | None = None,
) -> np.ndarray:
    """(T, 2) horizontal shift [m] of a swing target that keeps its sole ``standoff`` from the side of
    every scene geom it is still below (while it leaves its stance: less than ``standoff`` above): a trailing
    foot lifting off in front of a box moves back from the box's face as it rises, instead of rising straight
    up beside it, and passes the top edge ``standoff`` above it.

    Per free frame, each sole point below a geom's top (leaving: its top plus ``standoff``; ``_leaving``) and
    outside its footprint, but within ``standoff`` of it, needs ``standoff`` less its distance, along the
    nearest face's outward normal.
    The shift is the need's running maximum over ``lead`` [s] either side, smoothed, in the direction of
    the largest need, never more than the sole has risen from its stance (``_rise``: the fade in and out),
    and zero in contact. ``step_top`` (T,) [m]: geoms whose top is higher are ignored, as in ``swing_lift``."""
    T = p.shape[0]
    shift = np.zeros((T, 2))
    if standoff <= 0 or len(patch) < 2 or contact.all():
        return shift
    obstacles = footprints(scene)
    if not obstacles:
        return shift
    free = np.flatnonzero(~contact)
    soles = _sole_points(p, R, free, patch)
    bounds = _sole_bounds(p, free, soles, patch)
    need_free = np.zeros(free.shape[0])
    direction = np.zeros((free.shape[0], 2))
    # a sole leaving its stance is held back until it is the standoff above a top too (a trailing toe passed the
    # box's top edge 4 mm above it); a landing sole only below the top (it comes down onto the top)
    leaving = _leaving(contact)
    ceiling = np.where(leaving[free], standoff, 0.0)[:, None]
    for footprint in obstacles:
        normals, offsets, top = footprint.normals, footprint.offsets, footprint.top
        rows = _near(bounds, footprint, standoff, standoff)
        if step_top is not None:
            rows = rows[~(top > step_top[free[rows]])]
        if rows.size == 0:
            continue
        near_soles = soles[rows]
        signed = near_soles[:, :, :2] @ normals.T - offsets  # (F', 18, K)
        distance = signed.max(axis=2)  # > 0 outside the footprint
        face = normals[signed.argmax(axis=2)]  # (F', 18, 2): the nearest face's outward normal
        beside = (distance > 0) & (distance < standoff) & (near_soles[:, :, 2] < top + ceiling[rows])
        need = np.where(beside, standoff - distance, 0.0)  # (F', 18)
        worst = need.argmax(axis=1)
        worst_need = need[np.arange(need.shape[0]), worst]
        better = worst_need > need_free[rows]
        need_free[rows[better]] = worst_need[better]
        direction[rows[better]] = face[np.flatnonzero(better), worst[better]]
    if not need_free.any():
        return shift
    need = np.zeros(T)
    need[free] = need_free
    # the direction of the largest need within reach of each frame (one face per swing in practice), over the
    # envelope's whole reach (its running maximum and its smoothing, a window each side): with the running
    # maximum's window alone the direction vanished while the smoothed amount was still 10 mm
    heading = np.zeros((T, 2))
    heading[free] = direction * need_free[:, None]
    kernel = np.ones(4 * _half_window(times, lead) + 1)
    summed = np.stack([np.convolve(heading[:, k], kernel, mode="same") for k in range(2)], axis=1)
    norm = np.linalg.norm(summed, axis=1, keepdims=True)
    unit = np.divide(summed, norm, out=np.zeros_like(summed), where=norm > 0)
    amount = np.minimum(_envelope(need, times, lead), _rise(p, R, contact, patch, leaving))
    amount[contact] = 0.0
    return unit * amount[:, None]


def _stances(contact: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T,) the last stance frame at or before each frame (-1: none) and the first at or after (T: none)."""
    frames = np.arange(contact.shape[0])
    before = np.maximum.accumulate(np.where(contact, frames, -1))
    after = np.minimum.accumulate(np.where(contact, frames, contact.shape[0])[::-1])[::-1]
    return before, after


def _leaving(contact: np.ndarray) -> np.ndarray:
    """(T,) bool: the free frames nearer the stance they left than the one they land on (or with none to land on)."""
    before, after = _stances(contact)
    frames = np.arange(contact.shape[0])
    since = np.where(before >= 0, frames - before, np.inf)
    until = np.where(after < contact.shape[0], after - frames, np.inf)
    return ~contact & (since <= until) & np.isfinite(since)


def _rise(
    p: np.ndarray, R: np.ndarray, contact: np.ndarray, patch: tuple[float, ...], leaving: np.ndarray
) -> np.ndarray:
    """(T,) how far [m] each free frame's lowest sole point is above the stance it left or the one it lands
    on, whichever is nearer (a stance it is still below does not count; a ``leaving`` frame (T,) only the one
    it left): a sole leaves the floor and lands no more steeply than 45 degrees, and does not slide while it
    touches."""
    lowest = _sole_points(p, R, np.arange(p.shape[0]), patch)[:, :, 2].min(axis=1)
    before, after = _stances(contact)
    rise = np.full(p.shape[0], np.inf)
    for neighbour, exists in ((before, before >= 0), (after, after < p.shape[0])):
        level = lowest[np.clip(neighbour, 0, p.shape[0] - 1)]
        above = exists & (lowest >= level)
        rise = np.where(above, np.minimum(rise, lowest - level), rise)
    # while it leaves, only the stance it left: a trailing sole passing the top of the box it lands on would
    # otherwise be capped to its small height above that top at once, and the shift let go in a frame or two
    left = lowest - lowest[np.clip(before, 0, p.shape[0] - 1)]
    rise = np.where(leaving & (left >= 0), left, rise)
    return np.where(contact, 0.0, rise)
