"""Support polygons and the quasi-static balance test (horizontal plane, metres)."""

from __future__ import annotations

import numpy as np

from keyrobot.statics.hull import convex_hull

__all__ = ["balance_target", "centroid", "convex_hull", "margin", "margin_bound"]


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(np.sum((p - a) * ab, -1) / max(float(ab @ ab), 1e-18), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)


def margin(hull: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Signed distance [m] of points (..., 2) inside the convex polygon ``hull`` (M, 2).

    Positive inside (distance to the nearest edge), negative outside (minus the distance to
    the polygon). A degenerate hull (a point or a segment) has no interior: always <= 0.
    """
    p = np.asarray(points, float)[..., :2]
    if len(hull) == 0:
        return np.full(p.shape[:-1], -np.inf)
    if len(hull) == 1:
        return -np.linalg.norm(p - hull[0], axis=-1)
    if len(hull) == 2:
        return -_segment_distance(p, hull[0], hull[1])
    a, edge, normal, edge_sq = _polygon_edges(hull)
    # The outward normal of a CCW polygon's edge is (ey, -ex); signed distance to each edge line.
    rel = p[..., None, :] - a  # (..., M, 2)
    signed = (rel * normal).sum(-1)
    inside = -np.maximum.reduce(signed, axis=-1)
    if np.all(inside >= 0):  # every point inside (the usual case for a search's candidates): no outside distance
        return inside
    t = np.minimum(np.maximum((rel * edge).sum(-1) / edge_sq, 0.0), 1.0)
    gap = rel - t[..., None] * edge
    outside_dist = np.sqrt(np.minimum.reduce((gap * gap).sum(-1), axis=-1))
    return np.where(inside >= 0, inside, -outside_dist)


def margin_bound(hull: np.ndarray) -> float:
    """An upper bound [m] of ``margin(hull, p)`` over every point p: half the polygon's least width (a circle
    inside the polygon fits between each edge's line and the vertex farthest from it); -inf for no polygon,
    0 for a degenerate one. A search can skip candidates that would need more."""
    if len(hull) == 0:
        return -np.inf
    if len(hull) < 3:
        return 0.0
    a, _, normal, _ = _polygon_edges(hull)
    widths = np.einsum("mk,mk->m", a, normal) - np.min(normal @ a.T, axis=1)
    return 0.5 * float(np.min(widths))


_EDGES: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}
"""Edge tables of the polygons already seen, by their vertices (a planner asks about few distinct ones,
many times each)."""


def _polygon_edges(hull: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(vertices, edge vectors, unit outward normals, squared edge lengths) of a CCW polygon (M, 2), M >= 3."""
    key = (hull.shape, hull.dtype.str, hull.tobytes())
    hit = _EDGES.get(key)
    if hit is None:
        a = np.array(hull)
        edge = np.roll(a, -1, axis=0) - a
        normal = np.stack([edge[:, 1], -edge[:, 0]], axis=1) / np.linalg.norm(edge, axis=1, keepdims=True)
        hit = (a, edge, normal, np.einsum("mk,mk->m", edge, edge))
        if len(_EDGES) > 1024:
            _EDGES.clear()
        _EDGES[key] = hit
    return hit


def centroid(hull: np.ndarray) -> np.ndarray:
    """Area centroid (2,) of a convex polygon (mean of the vertices when degenerate)."""
    if len(hull) < 3:
        return np.mean(hull, axis=0)
    x, y = hull[:, 0], hull[:, 1]
    xs, ys = np.roll(x, -1), np.roll(y, -1)
    c = x * ys - xs * y
    area = 0.5 * np.sum(c)
    if abs(area) < 1e-12:
        return np.mean(hull, axis=0)
    return np.array([np.sum((x + xs) * c), np.sum((y + ys) * c)]) / (6 * area)


_CENTROIDS: dict[tuple, tuple[np.ndarray, float]] = {}
"""Centroid and its margin of the polygons already seen, by their vertices (like ``_EDGES``)."""


def _centroid_margin(hull: np.ndarray) -> tuple[np.ndarray, float]:
    """(centroid (2,), its margin) of a polygon, computed once per polygon."""
    key = (hull.shape, hull.dtype.str, hull.tobytes())
    hit = _CENTROIDS.get(key)
    if hit is None:
        c = centroid(hull)
        hit = (c, float(margin(hull, c)))
        if len(_CENTROIDS) > 1024:
            _CENTROIDS.clear()
        _CENTROIDS[key] = hit
    return hit[0].copy(), hit[1]


def balance_target(hull: np.ndarray, point: np.ndarray, required: float) -> np.ndarray:
    """The point (2,) nearest ``point`` on the way to the centroid whose margin reaches ``required``
    (or the centroid's own margin when the polygon is too small)."""
    p = np.asarray(point, float)[:2]
    c, deepest = _centroid_margin(hull)
    need = min(required, deepest)
    if margin(hull, p) >= need:
        return p
    ts = np.linspace(0.0, 1.0, 65)
    line = p + ts[:, None] * (c - p)
    ok = margin(hull, line) >= need - 1e-9
    t = ts[int(np.argmax(ok))] if ok.any() else 1.0
    return p + t * (c - p)
