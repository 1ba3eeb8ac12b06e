"""The CoM support region (Bretl-Lall projection): the support polygon on flat ground, and agreement
with the equilibrium test point by point when contacts are not coplanar."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from keyrobot.statics import (
    point_contact,
    rectangle_contact,
    signed_distance,
    solve_equilibrium,
    support_region,
)

UP = np.array([0.0, 0.0, 1.0])
TOLERANCE = 5e-4


def _yaw(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _hull_distance(vertices: np.ndarray, hull_points: np.ndarray) -> float:
    """Largest distance of a region vertex to the boundary of the hull of ``hull_points``."""
    hull = ConvexHull(hull_points)
    eq = hull.equations  # n . x + d <= 0 inside
    return float(np.max(np.abs(np.max(vertices @ eq[:, :2].T + eq[:, 2], axis=1))))


@pytest.mark.parametrize("mu", [0.3, 1.0])
def test_flat_ground_region_is_the_support_polygon(mu: float) -> None:
    contacts = [
        rectangle_contact("l_foot", [0.03, 0.06, 0.0], _yaw(0.3), (0.0635, 0.039), UP, mu),
        rectangle_contact("r_foot", [-0.05, -0.07, 0.0], _yaw(-0.2), (0.0635, 0.039), UP, mu),
        rectangle_contact("pelvis", [-0.15, 0.0, 0.0], np.eye(3), (0.006, 0.05), UP, mu),
    ]
    region = support_region(contacts)
    assert region is not None
    corners = np.vstack([c.points[:, :2] for c in contacts])
    hull = ConvexHull(corners)
    assert _hull_distance(region.vertices, corners) < 1e-6  # every vertex is on the hull's boundary
    x, y = region.vertices.T
    area = 0.5 * abs(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    # the polygon is inside the hull, each edge at most the tolerance inside: the area deficit is small
    assert hull.volume - 2 * TOLERANCE * (hull.area + 1e-9) <= area <= hull.volume + 1e-9
    for vertex in corners[hull.vertices]:
        assert signed_distance(region, vertex) > -TOLERANCE - 1e-9


def test_region_agrees_with_the_equilibrium_test() -> None:
    rng = np.random.default_rng(3)
    contacts = [
        rectangle_contact("l_foot", [0.0, 0.05, 0.0], np.eye(3), (0.0635, 0.039), UP, 0.8),
        rectangle_contact("r_foot", [0.0, -0.05, 0.0], np.eye(3), (0.0635, 0.039), UP, 0.8),
        point_contact("r_hand", [0.25, -0.05, 0.25], [-0.7, 0.0, 0.7], 0.6),  # a hand on a sloped bar ahead
    ]
    region = support_region(contacts)
    assert region is not None
    assert region.vertices[:, 0].max() > 0.0635 + 0.02  # the pushing hand lets the CoM lean out past the toes
    for _ in range(60):
        com = np.array([*rng.uniform([-0.15, -0.15], [0.3, 0.15]), 0.25])
        margin = signed_distance(region, com[:2])
        if abs(margin) < 2 * TOLERANCE:
            continue
        assert solve_equilibrium(contacts, 3.0, com).feasible is (margin > 0), com


def test_a_hand_that_would_have_to_pull_adds_nothing() -> None:
    feet = [
        rectangle_contact("l_foot", [0.0, 0.05, 0.0], np.eye(3), (0.0635, 0.039), UP, 0.8),
        rectangle_contact("r_foot", [0.0, -0.05, 0.0], np.eye(3), (0.0635, 0.039), UP, 0.8),
    ]
    wall_behind = point_contact("r_hand", [-0.2, 0.0, 0.3], [1.0, 0.0, 0.0], 0.6)  # pushes forward only
    alone, with_hand = support_region(feet), support_region([*feet, wall_behind])
    assert alone is not None and with_hand is not None
    # it holds a CoM behind the heels, never one beyond the toes (that would need a pull)
    assert with_hand.vertices[:, 0].min() < alone.vertices[:, 0].min() - 0.02
    assert with_hand.vertices[:, 0].max() == pytest.approx(alone.vertices[:, 0].max(), abs=TOLERANCE)


def test_no_contacts_or_a_single_point_has_no_region() -> None:
    assert support_region([]) is None
    assert support_region([point_contact("l_foot", [0.0, 0.0, 0.0], UP, 0.8)]) is None
