"""The convex hull of support points in the horizontal plane: the one hull every stage uses (scipy's Qhull)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (M, 2) of points (N, 2+) (only x, y are used); duplicates merged.

    Degenerate sets keep their extent: one point gives (1, 2), collinear points their two end points."""
    pts = np.asarray(points, float)[:, :2]
    if len(pts) >= 3:
        try:  # Qhull merges exact duplicates itself; only a flat or tiny set needs the slow path below
            return pts[ConvexHull(pts).vertices]  # counter-clockwise in 2-D
        except QhullError:
            pass
    pts = np.unique(np.round(pts, 9), axis=0)
    if len(pts) <= 2:
        return pts
    try:
        return pts[ConvexHull(pts).vertices]
    except QhullError:  # collinear: the two extreme points along the line
        direction = pts[-1] - pts[0]
        along = pts @ direction
        return pts[[int(np.argmin(along)), int(np.argmax(along))]]
