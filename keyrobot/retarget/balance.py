"""Support polygons on the ground and the robot's centre of mass inside them.

The support polygon of a frame is the convex hull, projected on the ground (x, y), of
the support patches (sole rectangles, seat patch) of the effectors that support the
robot. As half-planes ``A p_xy <= b`` an inward offset by a margin is exact (erosion of
a convex polygon by a disc), so "the CoM is at least ``margin`` inside" is ``A c <= b - margin``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class SupportPolygon(NamedTuple):
    """Half-plane form: A (k, 2) unit outward normals, b (k,) offsets [m]; vertices (k, 2) CCW [m]."""

    A: np.ndarray
    b: np.ndarray
    vertices: np.ndarray


_OUTWARD = np.array([1.0, -1.0])
_CORNERS = np.array([[1.0, 1.0, 0.0], [-1.0, 1.0, 0.0], [-1.0, -1.0, 0.0], [1.0, -1.0, 0.0]])


def convex_hull(points_xy: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (h, 2) of points (n, 2) (Andrew's monotone chain)."""
    rounded = points_xy.round(12)
    ordered = rounded[np.lexsort((rounded[:, 1], rounded[:, 0]))]  # by x, then y (as np.unique(axis=0))
    distinct = np.logical_or.reduce(ordered[1:] != ordered[:-1], axis=1)
    pts = np.concatenate((ordered[:1], ordered[1:][distinct]))
    if len(pts) <= 2:
        return pts

    def cross(o: list[float], a: list[float], c: list[float]) -> float:
        return (a[0] - o[0]) * (c[1] - o[1]) - (a[1] - o[1]) * (c[0] - o[0])

    points = pts.tolist()  # Python floats: the chain's scalar arithmetic is 10x faster than on numpy scalars
    lower: list[list[float]] = []
    for p in points:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[list[float]] = []
    for p in points[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def patch_corners(
    p_site_world: np.ndarray, R_site_world: np.ndarray, half_size: tuple[float, ...]
) -> np.ndarray:
    """(4, 2) ground projection of a rectangle of half sizes (x, y) [m] in a site's x-y plane."""
    hx, hy = half_size
    local = _CORNERS * (hx, hy, 0.0)
    return (p_site_world + local @ R_site_world.T)[:, :2]


def support_polygon(points_xy: np.ndarray) -> SupportPolygon | None:
    """Half-plane form of the convex hull of the patch corners (n, 2); None when degenerate."""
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
    """(T, C) bool: effectors that support now and keep supporting for ``lookahead`` [s].

    Using these for the balance constraint makes the robot shift its CoM onto the
    remaining supports before a foot or the seat lifts off, instead of at lift-off.
    When no effector stays in support over the window, the current supports are used.
    """
    T = supporting.shape[0]
    stays = supporting.copy()
    end = np.searchsorted(times, times + lookahead, side="right")
    # Prefix sums: an effector stays when it supports in every frame of [t, end).
    cumulative = np.vstack([np.zeros((1, supporting.shape[1]), int), np.cumsum(~supporting, axis=0)])
    for_window = cumulative[end] - cumulative[np.arange(T)]
    stays &= for_window == 0
    empty = ~stays.any(axis=1)
    stays[empty] = supporting[empty]
    return stays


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
