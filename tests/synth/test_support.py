"""The planner's balance region: the support polygon on flat supports, the equilibrium region with hands."""

from __future__ import annotations

import numpy as np

from keyrobot.character.skeleton import Skeleton
from keyrobot.planning.balance import convex_hull, margin, margin_bound
from keyrobot.planning.contacts import Contact, support_points
from keyrobot.planning.support import FRICTION_MARGIN, SCENE_FRICTION, support_polygon
from keyrobot.statics import effective_friction, point_contact, support_region

SK = Skeleton.from_height(1.7)


def _foot(side: str, x: float, y: float) -> Contact:
    sole = np.array([x, y, 0.0])
    return Contact(f"{side}_foot", "ground", "foot", sole, 0.0, f"{side}_foot", "test", sole + np.array([0.13, 0.0, 0.0]))


def _hand(x: float, z: float, normal) -> Contact:
    return Contact("l_hand", "bar", "hand", np.array([x, 0.0, z]), 0.0, "l_hand", "test",
                   normal=np.asarray(normal, float) / np.linalg.norm(normal))  # fmt: skip


def test_feet_only_is_the_support_polygon() -> None:
    feet = [_foot("l", 0.0, 0.1), _foot("r", 0.0, -0.1)]
    expected = convex_hull(np.concatenate([support_points(c, SK) for c in feet]))
    np.testing.assert_allclose(support_polygon(feet, SK, {}), expected)
    assert len(support_polygon([], SK, {})) == 0


def test_a_hand_on_a_bar_uses_the_equilibrium_region() -> None:
    """A hand on top of a bar (the bar pushes up) lets the CoM go ahead of the feet, at least as far as the
    hull with the hand point (friction at two heights adds moments, so it may hold more); the region is
    the statics' projection of the same push-only contacts."""
    feet = [_foot("l", 0.0, 0.1), _foot("r", 0.0, -0.1)]
    hand = _hand(0.6, 1.0, [0.0, 0.0, 1.0])
    ahead = np.array([[0.4, 0.0]])
    alone = support_polygon(feet, SK, {})
    up = support_polygon([*feet, hand], SK, {})
    hull = convex_hull(np.concatenate([*(support_points(c, SK) for c in feet), np.array([[0.6, 0.0]])]))
    assert margin(alone, ahead)[0] < 0.0 < margin(hull, ahead)[0] - 0.003 <= margin(up, ahead)[0]
    mu = effective_friction(SCENE_FRICTION, SCENE_FRICTION, FRICTION_MARGIN)
    points = [np.append(p, 0.0) for c in feet for p in support_points(c, SK)] + [hand.point]
    normals = [np.array([0.0, 0.0, 1.0])] * (len(points) - 1) + [hand.normal]
    direct = support_region([point_contact(f"c{i}", p, n, mu) for i, (p, n) in enumerate(zip(points, normals, strict=True))],
                            tolerance=0.002)  # fmt: skip
    for probe in (ahead, np.array([[0.1, 0.05]]), np.array([[-0.3, 0.0]])):
        assert abs(margin(up, probe)[0] - margin(direct.vertices, probe)[0]) < 1e-9


def test_margin_bound_is_never_below_a_margin() -> None:
    """No point of a polygon is deeper inside it than margin_bound, and the bound is tight for a square
    (its centre); degenerate polygons bound at 0, no polygon at -inf."""
    rng = np.random.default_rng(7)
    for _ in range(50):
        hull = convex_hull(rng.normal(size=(8, 2)) * rng.uniform(0.01, 0.5, size=2))
        points = rng.uniform(hull.min(0), hull.max(0), size=(400, 2))
        assert np.max(margin(hull, points)) <= margin_bound(hull)
    square = convex_hull(np.array([[0.0, 0.0], [0.2, 0.0], [0.2, 0.2], [0.0, 0.2]]))
    assert abs(margin_bound(square) - float(margin(square, np.array([0.1, 0.1])))) < 1e-12
    assert margin_bound(np.zeros((2, 2))) == 0.0
    assert margin_bound(np.zeros((0, 2))) == -np.inf
