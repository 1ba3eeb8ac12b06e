"""The rules that make a plan on the robot's own body and its retargeting agree on hand and seat supports."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from keyrobot.retarget.balance import ContactSurfaces, bar_normals
from keyrobot.retarget.config import EffectorMap, RetargetConfig
from keyrobot.retarget.sequence import held_exactly
from keyrobot.retarget.targets import EffectorTargets

BAR = {"bike.bar": (np.array([0.2, 0.0, 0.3]), np.array([0.0, 1.0, 0.0]))}
NAMES = ("ground", "bike.bar")


def _surfaces(T: int, E: int) -> ContactSurfaces:
    return ContactSurfaces(np.tile([0.0, 0.0, 1.0], (T, E, 1)), np.full((T, E), 0.64))


def test_a_forearm_tip_behind_and_above_a_bar_is_pushed_along_the_bar_radius() -> None:
    # a hand point 20 mm from the axis, 0.7 back for 1 up (the planner's approach), 50 mm along the axis
    radial = np.array([-0.7, 0.0, 1.0]) / np.linalg.norm([-0.7, 0.0, 1.0])
    p = (BAR["bike.bar"][0] + 0.02 * radial + [0.0, 0.05, 0.0])[None, None, :]
    out = bar_normals(_surfaces(1, 1), p, np.array([[1]]), NAMES, BAR)
    np.testing.assert_allclose(out.normals[0, 0], radial, atol=1e-12)
    np.testing.assert_array_equal(out.friction, 0.64)


def test_a_point_on_the_axis_and_other_targets_keep_their_normal() -> None:
    p = np.stack([BAR["bike.bar"][0], [0.0, 0.0, 0.0]])[None, :, :]  # on the axis; a foot on the ground
    out = bar_normals(_surfaces(1, 2), p, np.array([[1, 0]]), NAMES, BAR)
    np.testing.assert_array_equal(out.normals[0], [[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])


def _targets(mapping: EffectorMap) -> EffectorTargets:
    T = 2
    return EffectorTargets(mapping, 0, np.zeros((T, 3)), np.tile(np.eye(3), (T, 1, 1)), np.ones(T, bool),
                           np.zeros(T, int), np.ones(T), np.zeros(T))  # fmt: skip


def test_hands_are_stances_only_on_a_motion_planned_on_the_robots_body() -> None:
    hand = _targets(EffectorMap("l_hand", "l_hand"))
    foot = _targets(EffectorMap("l_foot", "l_sole", support_patch=(0.06, 0.04)))
    config = RetargetConfig()
    assert held_exactly(foot, config) and not held_exactly(hand, config)
    own = replace(config, own_body=True)
    assert held_exactly(foot, own) and held_exactly(hand, own)
