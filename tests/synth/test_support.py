"""The planner's balance region: the support polygon on flat supports, the equilibrium region with hands."""

from __future__ import annotations

import numpy as np

from keyrobot.character.skeleton import Skeleton
from keyrobot.planning.balance import convex_hull, margin
from keyrobot.planning.contacts import Contact, support_points
from keyrobot.planning.support import support_polygon

SK = Skeleton.from_height(1.7)


def _foot(side: str, x: float, y: float) -> Contact:
    sole = np.array([x, y, 0.0])
    return Contact(f"{side}_foot", "ground", "foot", sole, 0.0, f"{side}_foot", "test", sole + [0.13, 0.0, 0.0])


def _hand(x: float, z: float, normal) -> Contact:
    return Contact("l_hand", "bar", "hand", np.array([x, 0.0, z]), 0.0, "l_hand", "test",
                   normal=np.asarray(normal, float) / np.linalg.norm(normal))  # fmt: skip


def test_feet_only_is_the_support_polygon() -> None:
    feet = [_foot("l", 0.0, 0.1), _foot("r", 0.0, -0.1)]
    expected = convex_hull(np.concatenate([support_points(c, SK) for c in feet]))
    np.testing.assert_allclose(support_polygon(feet, SK, {}), expected)
    assert len(support_polygon([], SK, {})) == 0


def test_a_hand_pushing_down_on_a_bar_extends_the_region_like_a_point() -> None:
    """A hand on top of a bar, pushed straight up: the region holds at least the hull with the hand point
    (friction at two heights adds moments, so it may hold more); pushed only backwards it no longer holds a
    CoM far ahead of the feet."""
    feet = [_foot("l", 0.0, 0.1), _foot("r", 0.0, -0.1)]
    ahead = np.array([0.4, 0.0])
    up = support_polygon([*feet, _hand(0.6, 1.0, [0.0, 0.0, 1.0])], SK, {})
    assert margin(up, ahead[None])[0] > 0.01
    hull = convex_hull(np.concatenate([support_points(c, SK) for c in feet] + [np.array([[0.6, 0.0]])]))
    assert float(margin(up, ahead[None])[0]) >= float(margin(hull, ahead[None])[0]) - 0.003
    back = support_polygon([*feet, _hand(0.6, 1.0, [-1.0, 0.0, 0.15])], SK, {})
    assert len(back) == 0 or margin(back, ahead[None])[0] < 0.0
