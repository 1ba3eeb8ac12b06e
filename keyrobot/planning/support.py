"""The region the centre of mass must stay over: the support polygon, or with hands the equilibrium region.

With every support on an upward surface (feet on the floor, a box top, a rung's top, a seat) the CoM
positions the contacts can hold still are the convex hull of the contact points (Bretl and Lall 2008).
A hand presses on a bar along its approach direction only (stump forearms and palms cannot pull), so
with a hand among the supports the region is the static-equilibrium support region of push-only
frictional contacts (``keyrobot.statics.support_region``, iterative projection), not the hull of the
projected hand point: a hand on a bar ahead of the body helps only as far as its friction cone lets it.
The friction is the scene's (0.8 on every object) reduced by FRICTION_MARGIN.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from keyrobot.character.skeleton import Skeleton
from keyrobot.planning.balance import convex_hull
from keyrobot.planning.contacts import Contact, support_points
from keyrobot.statics import effective_friction, point_contact, support_region

SCENE_FRICTION = 0.8
"""Coulomb friction of the scene's surfaces (keyrobot.scene geoms)."""
FRICTION_MARGIN = 0.3
"""The planner relies on at most 70 % of the scene's friction."""
UP = np.array([0.0, 0.0, 1.0])
REGION_TOLERANCE = 0.002
"""[m] the projected region lies at most this inside the true one (the planner's balance margin is 20 mm)."""


def support_polygon(contacts: Sequence[Contact], skeleton: Skeleton, lifts: dict[str, float]) -> np.ndarray:
    """(k, 2) CCW vertices of the region the CoM must be over for these supporting contacts (empty when
    the contacts cannot hold the body still anywhere)."""
    if not contacts:
        return np.zeros((0, 2))
    points = [support_points(c, skeleton, lifts.get(c.effector, 0.0)) for c in contacts]
    if all(c.kind != "hand" for c in contacts):
        return convex_hull(np.concatenate(points))
    corners = [
        np.column_stack([pts, np.full(len(pts), float(c.point[2]))])
        for c, pts in zip(contacts, points, strict=True)
    ]
    normals = [c.normal if c.normal is not None else UP for c in contacts]
    key = np.round(np.concatenate([*corners, np.stack(normals)]), 4).tobytes()
    if key not in _REGIONS:
        mu = effective_friction(SCENE_FRICTION, SCENE_FRICTION, FRICTION_MARGIN)
        statics = [point_contact(f"{c.effector}{i}", p, n, mu)
                   for c, pts, n in zip(contacts, corners, normals, strict=True) for i, p in enumerate(pts)]  # fmt: skip
        region = support_region(statics, tolerance=REGION_TOLERANCE)
        if len(_REGIONS) > 256:
            _REGIONS.clear()
        _REGIONS[key] = np.zeros((0, 2)) if region is None else region.vertices
    return _REGIONS[key]


_REGIONS: dict[bytes, np.ndarray] = {}
"""Regions already projected, by their contacts' geometry (a planner asks for few distinct ones)."""
