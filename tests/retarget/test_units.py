"""Unit tests of the retarget building blocks: support polygons, time scaling, targets, config."""

from __future__ import annotations

import numpy as np
import pytest

from keyrobot.errors import ConfigError
from keyrobot.retarget.balance import (
    signed_margin,
    steady_support,
    support_polygon,
    support_schedule,
)
from keyrobot.retarget.config import parse_retarget_section
from keyrobot.retarget.ik import rotation_error
from keyrobot.retarget.targets import align_z, contact_intervals, contact_ramp, rotation_blend
from keyrobot.retarget.timescale import finite_differences, time_scale
from keyrobot.statics.hull import convex_hull


def test_support_polygon_margin_and_hull() -> None:
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]], float)
    assert len(convex_hull(square)) == 4
    polygon = support_polygon(square)
    assert signed_margin(polygon, np.array([0.5, 0.5])) == pytest.approx(0.5)
    assert signed_margin(polygon, np.array([1.2, 0.5])) == pytest.approx(-0.2)
    assert support_polygon(np.array([[0, 0], [1, 1]], float)) is None


def test_support_schedule_drops_a_support_before_lift_off() -> None:
    times = np.arange(10) * 0.1
    supporting = np.ones((10, 2), bool)
    supporting[6:, 0] = False  # effector 0 lifts off at 0.6 s
    schedule = support_schedule(supporting, times, lookahead=0.25)
    assert schedule[:4, 0].all() and not schedule[4:, 0].any()  # gone from 0.25 s before lift-off
    assert schedule[:, 1].all()
    steady = steady_support(supporting)
    assert steady[4, 0] and not steady[5, 0]


def test_support_schedule_counts_a_contact_that_lands_before_the_lift_off() -> None:
    times = np.arange(20) * 0.1
    supporting = np.zeros((20, 3), bool)
    supporting[:, 0] = True  # a hand holds throughout
    supporting[:12, 1] = True  # the left foot lifts off at 1.2 s
    supporting[9:, 2] = True  # the right foot lands at 0.9 s, before it
    schedule = support_schedule(supporting, times, lookahead=0.55)
    # from 0.7 s on the left foot's lift-off is in the window: the CoM is to be over the hand and the
    # right foot, which will carry it then, not over the hand alone
    assert schedule[:7, 1].all() and not schedule[7:, 1].any()
    assert schedule[7:, 2].all() and not schedule[:7, 2].any()
    assert schedule[:, 0].all()


def test_time_scaling_meets_limits_and_reports_the_factor() -> None:
    times = np.arange(101) / 100.0
    q = np.zeros((101, 8))
    q[:, 7] = 1.5 * (1 - np.cos(np.pi * times)) / 2  # 1.5 rad in 1 s: peak 2.4 rad/s, 7.4 rad/s^2
    q[:, 3] = 1.0  # quaternion w
    v_max, a_max = np.array([1.0]), np.array([4.0])
    out = time_scale(times, q, np.array([7]), v_max, a_max, 100.0)
    velocity, acceleration = finite_differences(out.times, out.qpos[:, [7]])
    assert np.abs(velocity).max() <= 1.0 and np.abs(acceleration).max() <= 4.0
    # any timing inside |v| <= 1, |a| <= 4 needs 1.5 / 1 + 1 / 4 = 1.75 s (accelerate, coast, brake)
    assert out.within_limits and 1.75 <= out.factor <= 1.1 * 1.75
    assert out.qpos[:, 7].max() <= 1.5 + 1e-12  # PCHIP does not overshoot
    assert out.times[-1] == pytest.approx(out.factor * 1.0, abs=0.011)


def test_contact_runs_ramp_and_alignment() -> None:
    column = np.array([-1, 0, 0, 1, 1, -1, 0])
    assert contact_intervals(column) == [(1, 3, 0), (3, 5, 1), (6, 7, 0)]
    times = np.arange(7) * 0.1
    ramp = contact_ramp(times, column >= 0, 0.2)
    assert ramp[1] == 1.0 and 0 < ramp[0] < 1
    tilted = np.array([[1, 0, 0], [0, np.cos(0.3), -np.sin(0.3)], [0, np.sin(0.3), np.cos(0.3)]])
    flat = align_z(tilted, np.array([0, 0, 1.0]))
    assert np.allclose(flat[:, 2], [0, 0, 1]) and np.allclose(flat.T @ flat, np.eye(3))


def test_rotation_blend_follows_the_geodesic_for_every_row() -> None:
    from scipy.spatial.transform import Rotation, Slerp

    a, b = Rotation.random(50, random_state=3), Rotation.random(50, random_state=4)
    s = np.random.default_rng(5).random(50)
    blended = rotation_blend(a.as_matrix(), b.as_matrix(), s)
    for i in range(50):
        expected = Slerp([0.0, 1.0], Rotation.concatenate([a[i], b[i]]))(s[i]).as_matrix()
        np.testing.assert_allclose(blended[i], expected, atol=1e-12)
    same = rotation_blend(a.as_matrix()[:2], a.as_matrix()[:2], np.array([0.2, 0.8]))
    np.testing.assert_allclose(same, a.as_matrix()[:2], atol=1e-15)  # no axis: the rotation itself


def test_rotation_error_is_the_rotation_vector() -> None:
    angle = 0.4
    R = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    assert np.allclose(rotation_error(R, np.eye(3)), [0, 0, angle])


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"effectors": {}}, "key 'retarget.effectors': is empty"),
        (
            {"effectors": {"l_foot": {"site": "l_sole"}}, "joint_margin": 0.9},
            r"joint_margin': is 0.9, allowed range \[0.0, 0.5\]",
        ),
        (
            {"effectors": {"l_foot": {"site": "l_sole", "orientation": "yes"}}},
            "orientation': is 'yes', allowed: true or false",
        ),
        ({"effectors": {"l_foot": {"sight": "l_sole"}}}, "l_foot.sight': unknown key; allowed: "),
        (
            {"effectors": {"l_foot": {"site": "l_sole", "support_patch": [0.1]}}},
            "support_patch': is \\[0.1\\]",
        ),
    ],
)
def test_config_errors_name_the_key(table: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        parse_retarget_section(table, "robot.toml")


def _chair_leg(x: float, y: float) -> dict:
    return {"objects": [{"name": "chair", "geoms": [
        {"name": "chair/leg0", "type": "cylinder", "pos": [x, y, 0.057], "size": [0.005, 0.057]},
        {"name": "chair/seat", "type": "box", "pos": [0.0, 0.0, 0.12], "size": [0.056, 0.064, 0.0056]},
    ]}]}  # fmt: skip


def test_stance_moves_out_of_a_chair_leg_along_its_heading() -> None:
    from keyrobot.retarget.targets import clear_of_scene

    patch, R = (0.0635, 0.039), np.eye(3)
    p0 = np.array([0.0918, 0.049, 0.0])  # the OP3 left sole of chair_sit, heel over the front leg
    scene = _chair_leg(0.0473, 0.0556)
    moved = clear_of_scene(p0, R, patch, 0.005, scene)
    assert moved[1] == p0[1] and moved[2] == p0[2]
    # forward (the smaller move): heel edge at least the clearance in front of the leg (radius 0.005)
    assert moved[0] - patch[0] >= 0.0473 + 0.005 + 0.005 - 1e-3
    assert moved[0] - p0[0] < 0.035
    # clear already, off, or the seat above (not an obstacle for a foot on the ground): unchanged
    assert np.array_equal(clear_of_scene(moved, R, patch, 0.005, scene), moved)
    assert np.array_equal(clear_of_scene(p0, R, patch, -1.0, scene), p0)
    assert np.array_equal(clear_of_scene(p0, R, patch, 0.005, _chair_leg(0.5, 0.5)), p0)
    # a foot turned by 180 degrees moves the other way in the world (its own forward)
    back = clear_of_scene(
        p0 * [-1, 1, 1], np.diag([-1.0, -1.0, 1.0]), patch, 0.005, _chair_leg(-0.0473, 0.0556)
    )
    assert back[0] < -p0[0]


def test_new_retarget_keys_are_validated() -> None:
    table = {"stance_clearance": 0.005, "crouch_fade": 0.04, "single_support_margin": 0.03}
    table["effectors"] = {"pelvis": {"site": "sit", "forward_offset": 0.02, "contact_lead": 0.005}}
    config = parse_retarget_section(table)
    assert (config.stance_clearance, config.crouch_fade, config.single_support_margin) == (0.005, 0.04, 0.03)
    assert config.effectors[0].forward_offset == 0.02 and config.effectors[0].contact_lead == 0.005
    for bad in ({"crouch_fade": -1.0}, {"single_support_margin": 0.5}, {"stance_clearance": 0.5}):
        with pytest.raises(ConfigError):
            parse_retarget_section(bad)
    with pytest.raises(ConfigError, match="contact_lead"):
        parse_retarget_section({"effectors": {"pelvis": {"site": "sit", "contact_lead": 1.0}}})


BOX_0_04 = {"objects": [{"name": "box", "geoms": [
    {"name": "box/body", "type": "box", "pos": [0.0, 0.0, 0.02], "size": [0.1, 0.12, 0.02]},
]}]}  # fmt: skip
"""A scene of one 0.04 m box, its front face at x = -0.1 m."""


def test_a_sole_rising_beside_a_box_face_is_lifted_within_the_reach_from_lift_off() -> None:
    """A trailing sole 13 mm in front of a box face rises straight up (a plan on the robot's own body, stances
    followed exactly): with the clearance fading near its lift-off it is not lifted at all; with a reach of
    two clearances it is, from the first free frames, while its toe is still below the box top."""
    from keyrobot.retarget.swing import OWN_BODY_SWING_REACH, swing_lift

    box = BOX_0_04
    times = np.arange(0.0, 1.0, 0.01)
    T, patch, clearance = len(times), (0.0635, 0.039), 0.01
    p = np.zeros((T, 3))
    p[:, 0] = -0.1 - 0.013 - patch[0]  # the toe 13 mm from the face at x = -0.1
    p[:, 2] = np.clip(
        (times - 0.2) * 0.1, 0.0, None
    )  # lift-off at 0.2 s, 10 mm per 0.1 s, still below the top
    R = np.tile(np.eye(3), (T, 1, 1))
    contact = times < 0.2
    near = np.clip(1.0 - (times - 0.2) / 0.25, 0.0, 1.0) * ~contact + contact
    faded = swing_lift(p, R, contact, near, patch, clearance, box, times)
    reached = swing_lift(
        p, R, contact, near, patch, clearance, box, times, reach=OWN_BODY_SWING_REACH * clearance
    )
    assert np.all(faded[(times > 0.2) & (times < 0.5)] < 1e-4)
    assert np.all(reached[contact] == 0.0) and reached[(times > 0.25) & (times < 0.5)].min() > 1e-3


def test_a_sole_rising_beside_a_box_face_is_held_back_from_it_until_the_standoff_above_its_top() -> None:
    """A trailing sole 5 mm in front of a box face rises straight up: the retreat moves it away from the face
    (along -x) once off the floor, by up to the standoff less the gap, not at all while it stands, and lets go
    once it is the standoff above the box top (a toe had passed the top edge 4 mm above it). A sole coming
    down beside the face to land in front of it is held back only below the top."""
    from keyrobot.retarget.swing import swing_retreat

    box = BOX_0_04
    times = np.arange(0.0, 2.0, 0.01)
    T, patch, standoff = len(times), (0.0635, 0.039), 0.02
    p = np.zeros((T, 3))
    p[:, 0] = -0.1 - 0.005 - patch[0]  # the toe 5 mm from the face at x = -0.1
    p[:, 2] = np.clip((times - 0.2) * 0.1, 0.0, None)  # lift-off at 0.2 s, above the 0.04 m top at 0.6 s
    R = np.tile(np.eye(3), (T, 1, 1))
    contact = times < 0.2
    shift = swing_retreat(p, R, contact, patch, standoff, box, times, lead=0.1)
    assert np.all(shift[contact] == 0.0)
    assert np.all(np.abs(shift[:, 1]) < 1e-12)  # only along the face's normal
    rising = (times > 0.45) & (times < 0.55)
    assert np.all(shift[rising, 0] < -0.01) and np.all(shift[:, 0] >= -(standoff - 0.005) - 1e-9)
    # no steeper than 45 degrees: never farther back than the sole has risen
    assert np.all(-shift[:, 0] <= p[:, 2] + 1e-12)
    above_top = (times > 0.65) & (times < 0.75)  # 5-15 mm above the top: still held back
    assert np.all(shift[above_top, 0] < -0.01)
    assert np.all(shift[times > 1.05] == 0.0)  # the standoff above the top (and past the smoothing): let go
    # a sole that starts farther than the standoff from the face is never moved
    far = p.copy()
    far[:, 0] -= 0.03
    assert not swing_retreat(far, R, contact, patch, standoff, box, times, lead=0.1).any()
    # landing in front of the face at 1.8 s, coming down from above the top: held back only below it
    landing = p.copy()
    landing[:, 2] = np.clip((1.8 - times) * 0.1, 0.0, None)
    down = swing_retreat(landing, R, times > 1.8, patch, standoff, box, times, lead=0.1)
    assert np.all(down[times < 1.15] == 0.0) and down[(times > 1.45) & (times < 1.55), 0].max() < -0.005


def test_a_foot_with_its_heel_lifted_bears_on_its_toe_edge_only() -> None:
    """A 0.127 x 0.078 m sole pitched 0.3 rad about its front edge (heel up) on the floor: as a foot its contact
    points are the two toe corners, where they are, on the floor; laid flat (a seat, or bearing off) the patch
    keeps its heel; a flat foot gives the laid rectangle unchanged."""
    from keyrobot.retarget.balance import patch_points

    half, up = np.array([0.0635, 0.039]), np.array([[0.0, 0.0, 1.0]])
    pitch = 0.3
    c, s = np.cos(pitch), np.sin(pitch)
    R = np.array([[[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]])  # x axis tilted down: toe down, heel up
    toe = np.array([0.1, 0.0, 0.0])
    p = toe - R[0] @ np.array([half[0], 0.0, 0.0])  # the sole centre, behind and above the toe edge
    foot = patch_points(p[None], R, half, up, bearing=True)[0]
    assert np.allclose(foot[:, 2], 0.0, atol=1e-12)
    assert np.allclose(foot[:, 0], toe[0]) and sorted(np.round(foot[:, 1], 6)) == [-0.039, -0.039, 0.039, 0.039]
    laid = patch_points(p[None], R, half, up)[0]
    assert laid[:, 0].min() < toe[0] - 0.1  # the heel corners stay
    flat = np.eye(3)[None]
    assert np.array_equal(patch_points(p[None], flat, half, up, bearing=True), patch_points(p[None], flat, half, up))


_TOE_FOOT = """<mujoco><worldbody><body name="base" pos="0 0 0.3"><freejoint/>
  <geom type="box" size="0.05 0.05 0.1" mass="1"/>
  <body name="foot" pos="0.02 0 -0.2"><joint name="ankle" type="hinge" axis="0 1 0"/>
    <geom type="box" size="0.06 0.04 0.005" mass="0.2"/>
    <site name="sole" pos="0 0 -0.005"/><site name="toe_l" pos="0.06 0.04 -0.005"/>
    <site name="toe_r" pos="0.06 -0.04 -0.005"/></body></body></worldbody></mujoco>"""


def test_the_sag_torques_of_a_heel_up_foot_bear_on_its_toe_corners_only() -> None:
    """holding_torques: a foot pitched 0.1 rad onto its toe edge, marked as bearing, is held by its two toe
    corners (the same torques as two point supports there), and not by its lifted heel as a flat patch is."""
    import mujoco

    from keyrobot.retarget.compliance import holding_torques

    model = mujoco.MjModel.from_xml_string(_TOE_FOOT)
    data = mujoco.MjData(model)
    qpos = model.qpos0.copy()
    qpos[7] = 0.1  # the ankle: the front of the foot down, the heel up
    sole, toe_l, toe_r = (mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, n) for n in ("sole", "toe_l", "toe_r"))
    joint_dof = np.array([6])
    one = np.ones((1, 1), dtype=bool)
    patch = (0.06, 0.04)
    toe = holding_torques(model, data, qpos[None], joint_dof, [(toe_l, ()), (toe_r, ())], np.ones((1, 2), bool))
    bearing = holding_torques(model, data, qpos[None], joint_dof, [(sole, patch)], one, bearing=(True,))
    flat = holding_torques(model, data, qpos[None], joint_dof, [(sole, patch)], one)
    np.testing.assert_allclose(bearing, toe, atol=1e-9)
    assert abs(flat[0, 0] - toe[0, 0]) > 0.05 * abs(toe[0, 0]) > 0, (flat, toe)
