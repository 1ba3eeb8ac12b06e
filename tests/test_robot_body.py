"""robot_body: the OP3's derived geometry against the facts (../shared/facts/op3.md), and the rules
(sites derived where the MJCF lacks them, all sole geoms in the support polygon) on variants."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from keyrobot.errors import ConfigError
from keyrobot.robot_body import SEAT_STRIP_HALF_LENGTH, RobotBody, robot_body
from keyrobot.robot_config import load_robot_config

OP3_TOML = Path(load_robot_config("op3").path)
OP3_XML = Path(load_robot_config("op3").mjcf_path)


@pytest.fixture(scope="module")
def op3() -> RobotBody:
    return robot_body(load_robot_config("op3"))


def variant(tmp_path: Path, xml: str, toml: str) -> RobotBody:
    """The body of an OP3 variant: ``xml`` and ``toml`` (whose ``mjcf`` is redirected) in ``tmp_path``."""
    (tmp_path / "robot.xml").write_text(xml)
    (tmp_path / "robot.toml").write_text(re.sub(r'mjcf = "[^"]*"', 'mjcf = "robot.xml"', toml))
    return robot_body(load_robot_config(tmp_path / "robot.toml"))


def test_leg_segments_match_the_facts(op3: RobotBody) -> None:
    for side, y in (("l", 0.035), ("r", -0.035)):
        leg = op3.legs[side]
        np.testing.assert_allclose(leg.hip, [0.0, y, -0.0285], atol=1e-9)
        assert leg.thigh_length == pytest.approx(0.11015, abs=1e-9)
        assert leg.shank_length == pytest.approx(0.110, abs=1e-9)
        assert leg.ankle_height == pytest.approx(0.0305, abs=1e-9)
        assert leg.hip_joints == (f"{side}_hip_yaw", f"{side}_hip_roll", f"{side}_hip_pitch")
        assert leg.knee_joints == (f"{side}_knee",)
        assert leg.ankle_joints == (f"{side}_ank_pitch", f"{side}_ank_roll")
    assert op3.hip_width == pytest.approx(0.070, abs=1e-9)
    np.testing.assert_allclose(op3.pelvis, [0.0, 0.0, -0.0285], atol=1e-9)
    assert op3.leg_length == pytest.approx(0.0285 + 0.11015 + 0.110 + 0.0305 - 0.0285, abs=1e-9)


def test_foot_matches_the_facts(op3: RobotBody) -> None:
    for side, sign in (("l", 1), ("r", -1)):
        sole = op3.legs[side].sole
        assert 2 * sole.half_length == pytest.approx(0.127, abs=1e-9)
        assert 2 * sole.half_width == pytest.approx(0.078, abs=1e-9)
        assert sole.offset_from_ankle[0] == pytest.approx(0.024, abs=1e-9)
        assert sole.offset_from_ankle[1] == pytest.approx(sign * 0.010, abs=1e-9)  # the MJCF's outward shift
        assert sorted(map(tuple, np.round(sole.polygon, 9))) == sorted(
            (x, y) for x in (-0.0635, 0.0635) for y in (-0.039, 0.039)
        )
        # the sole frame sits on the foot body where the MJCF's hand-placed sole site is
        np.testing.assert_allclose(sole.pos_body, [0.024, sign * 0.010, -0.0305], atol=1e-9)
        np.testing.assert_allclose(sole.points_body[:, 2], -0.0305, atol=1e-9)


def test_arms_match_the_facts(op3: RobotBody) -> None:
    for side, sign in (("l", 1), ("r", -1)):
        arm = op3.arms[side]
        # shoulder pitch at (-0.001, +/-0.06, 0.111), roll 0.0285 further out: the axes meet there
        np.testing.assert_allclose(arm.shoulder, [-0.001, sign * 0.0885, 0.111], atol=1e-9)
        assert arm.upper_arm_length == pytest.approx(0.0904, abs=1e-9)
        assert arm.hand_site == f"{side}_hand"
        np.testing.assert_allclose(arm.hand, [-0.001, sign * (0.0885 + 0.0904 + 0.13), 0.111], atol=1e-9)
        assert arm.reach == pytest.approx(0.0904 + 0.13, abs=1e-9)


def test_masses_com_and_height(op3: RobotBody) -> None:
    assert op3.total_mass == pytest.approx(3.147, abs=1e-6)
    assert sum(op3.body_masses.values()) == pytest.approx(op3.total_mass)
    assert op3.body_masses["body_link"] == pytest.approx(1.349)
    assert op3.height == pytest.approx(0.51, abs=0.01)  # "overall height about 0.51 m"
    assert op3.com_stand is not None and op3.stand_keyframe == "stand"
    assert abs(op3.com_zero[1]) < 1e-9  # symmetric robot
    assert op3.com_stand[2] < op3.com_zero[2]  # the crouch lowers the CoM (in the torso frame)
    assert op3.stand_pelvis_height == pytest.approx(0.26076439608512647 - 0.0285, abs=1e-9)
    assert op3.stand_joint_positions is not None and op3.stand_joint_positions["l_knee"] == pytest.approx(0.8)


def test_joint_ranges_keep_the_margin_and_axes_show_the_convention(op3: RobotBody) -> None:
    config = load_robot_config("op3")
    knee = op3.joints["l_knee"]
    assert knee.lower == pytest.approx(config.joint("l_knee").min_position + 0.05)
    assert knee.upper == pytest.approx(config.joint("l_knee").max_position - 0.05)
    assert op3.joints["l_hip_pitch"].axis_base == op3.joints["r_hip_pitch"].axis_base == (0.0, 1.0, 0.0)


def test_seat_is_under_the_thighs_flexed_90_degrees(op3: RobotBody) -> None:
    seat = op3.seat
    assert seat.hip_flexion == {
        "l_hip_pitch": pytest.approx(-np.pi / 2),
        "r_hip_pitch": pytest.approx(-np.pi / 2),
    }
    assert seat.touching == ("l_hip_pitch_link", "r_hip_pitch_link")
    # what can rest on a seat: the torso and the bodies down to the knees that have collision geoms
    assert set(seat.bodies) == {
        "body_link",
        "l_hip_roll_link",
        "r_hip_roll_link",
        "l_hip_pitch_link",
        "r_hip_pitch_link",
    }
    # thigh capsules (radius 0.021, from 0.025 to 0.088 along the thigh) lie forward: the seat is the strip of
    # their contact lines within 2 x SEAT_STRIP_HALF_LENGTH of the rear end (at the hips)
    strip = SEAT_STRIP_HALF_LENGTH
    np.testing.assert_allclose(seat.point, [0.025 + strip, 0.0, -0.0285 - 0.021], atol=1e-9)
    assert seat.half_length == pytest.approx(strip, abs=1e-9)
    assert seat.half_width == pytest.approx(0.035, abs=1e-9)
    np.testing.assert_allclose(np.abs(seat.patch), [[strip, 0.035]] * 4, atol=1e-9)


MIRRORED = ("r_hip_pitch", "r_knee", "r_ank_pitch", "r_sho_pitch")


def mirror_joints(xml: str, toml: str) -> tuple[str, str]:
    """Negate the axes of ``MIRRORED`` (as Menagerie's OP3 does) and flip their ranges to match."""
    for name in MIRRORED:
        match = re.search(rf'name="{name}" axis="0 1 0" range="(\S+) (\S+)"', xml)
        assert match is not None
        low, high = float(match[1]), float(match[2])
        xml = xml.replace(match[0], f'name="{name}" axis="0 -1 0" range="{-high} {-low}"')
        table = re.search(rf"\[joints\.{name}\][^\[]*", toml)
        assert table is not None
        flipped = re.sub(r"min_position = (\S+)", f"min_position = {-high}", table[0])
        flipped = re.sub(r"max_position = (\S+)", f"max_position = {-low}", flipped)
        toml = toml.replace(table[0], flipped)
    return xml, toml


def test_mirrored_axes_two_box_feet_and_no_sites(tmp_path: Path) -> None:
    """The Menagerie OP3's build: right-side axes negated, a foot of two boxes centred under the ankle,
    no sites: the same lengths, the hand from the forearm's geoms, the polygon from both boxes."""
    xml, toml = mirror_joints(OP3_XML.read_text(), OP3_TOML.read_text())
    xml = re.sub(r'\s*<site name="(l_hand|r_hand|l_sole|r_sole|pelvis|seat)"[^>]*/>', "", xml)
    for side, sign in (("l", 1), ("r", -1)):
        xml = re.sub(
            rf'<geom name="{side}_foot_collision" class="foot" pos="[^"]*" mass="0.069"/>',
            f'<geom class="foot" pos="0 {sign * 0.013} -0.0265" size="0.0635 0.028 0.004" mass="0.069"/>'
            f'<geom class="foot" pos="0 {sign * 0.0125} -0.0265" size="0.057 0.039 0.004" mass="0"/>',
            xml,
        )
    toml = toml.split("[retarget", 1)[0]  # its sites no longer exist; robot_body needs no [retarget]
    body = variant(tmp_path, xml, toml)
    for side, sign in (("l", 1), ("r", -1)):
        leg, arm = body.legs[side], body.arms[side]
        assert leg.thigh_length == pytest.approx(0.11015, abs=1e-9)
        assert leg.shank_length == pytest.approx(0.110, abs=1e-9)
        assert leg.ankle_height == pytest.approx(0.0305, abs=1e-9)
        sole = leg.sole
        assert sole.half_length == pytest.approx(0.0635, abs=1e-9)  # the long, narrow box
        assert sole.half_width == pytest.approx((0.0515 + 0.0265) / 2, abs=1e-9)  # the short, wide box
        np.testing.assert_allclose(sole.offset_from_ankle, [0.0, sign * 0.0125], atol=1e-9)
        expected = {(x, sign * y) for x in (-0.0635, 0.0635) for y in (-0.015, 0.041)}
        expected |= {(x, sign * y) for x in (-0.057, 0.057) for y in (-0.0265, 0.0515)}
        got = {tuple(np.round(p + np.array([0.0, sign * 0.0125]), 9)) for p in sole.polygon}
        assert got == {tuple(np.round(p, 9)) for p in expected}  # both boxes' corners make the hull
        assert len(sole.geoms) == 2
        assert arm.hand_site is None
        # forearm capsule 0.02..0.118 from the elbow, radius 0.012: its tip 0.13 from the elbow
        assert arm.forearm_length == pytest.approx(0.13, abs=1e-9)
        assert arm.upper_arm_length == pytest.approx(0.0904, abs=1e-9)
    assert body.joints["r_hip_pitch"].axis_base == (0.0, -1.0, 0.0)
    assert body.joints["l_hip_pitch"].axis_base == (0.0, 1.0, 0.0)
    # the right hip flexes forward with the opposite sign
    assert body.seat.hip_flexion == {
        "l_hip_pitch": pytest.approx(-np.pi / 2),
        "r_hip_pitch": pytest.approx(np.pi / 2),
    }
    np.testing.assert_allclose(body.seat.point, [0.025 + SEAT_STRIP_HALF_LENGTH, 0.0, -0.0495], atol=1e-9)


def test_a_foot_without_collision_geoms_is_named(tmp_path: Path) -> None:
    xml = OP3_XML.read_text().replace(
        '<geom name="l_foot_collision" class="foot"', '<geom class="visual" type="box" size="0.06 0.04 0.005"'
    )
    with pytest.raises(ConfigError, match=r"the l foot \(l_ank_roll_link\) has no collision geom"):
        variant(tmp_path, xml, OP3_TOML.read_text())


KR2_TOML = Path(__file__).parent / "robots" / "kr2" / "kr2.toml"


@pytest.fixture(scope="module")
def kr2() -> RobotBody:
    return robot_body(load_robot_config(KR2_TOML))


def test_second_robot_legs_and_two_box_feet(kr2: RobotBody) -> None:
    """kr2 (tests/robots/kr2): hips in three offset bodies, mirrored axes, two-box feet under the ankles."""
    for side, sign in (("l", 1), ("r", -1)):
        leg = kr2.legs[side]
        np.testing.assert_allclose(leg.hip, [0.0, sign * 0.04, -0.03], atol=1e-9)
        assert (leg.thigh_length, leg.shank_length, leg.ankle_height) == pytest.approx((0.125, 0.120, 0.035))
        sole = leg.sole
        assert (sole.half_length, sole.half_width) == pytest.approx((0.065, 0.04))
        np.testing.assert_allclose(sole.offset_from_ankle, [0.0, sign * 0.005], atol=1e-9)
        heel = {(x, y) for x in (-0.065, -0.005) for y in (-0.035, 0.035)}
        toe = {(x, y) for x in (-0.005, 0.065) for y in (-0.04, 0.04)}
        hull = {
            (-0.065, -0.035),
            (-0.065, 0.035),
            (-0.005, 0.04),
            (0.065, 0.04),
            (0.065, -0.04),
            (-0.005, -0.04),
        }
        assert hull <= heel | toe
        assert {tuple(np.round(p, 9)) for p in sole.polygon} == hull
        assert sole.body == f"{side}_foot_link" and leg.foot_bodies == (f"{side}_foot_link",)
    assert kr2.leg_length == pytest.approx(0.28)
    assert kr2.total_mass == pytest.approx(3.025)


def test_second_robot_arms_seat_and_sites(kr2: RobotBody) -> None:
    for side, sign in (("l", 1), ("r", -1)):
        arm = kr2.arms[side]
        # pitch axis through z = 0.12, roll axis 5 mm lower: the least-squares point lies between them
        np.testing.assert_allclose(arm.shoulder, [0.0, sign * 0.09, 0.1175], atol=1e-9)
        np.testing.assert_allclose(arm.elbow, [0.01, sign * 0.19, 0.115], atol=1e-9)
        assert arm.hand_site is None
        np.testing.assert_allclose(arm.hand, [0.01, sign * 0.303, 0.115], atol=1e-9)  # capsule tip
        assert kr2.sites[f"{side}_hand"].body == f"{side}_forearm_link"
        assert not kr2.sites[f"{side}_sole"].in_mjcf
    assert kr2.joints["r_knee"].axis_base == (0.0, -1.0, 0.0)
    assert kr2.joints["r_ank_roll"].axis_base == (-1.0, 0.0, 0.0)
    assert kr2.seat.hip_flexion == {
        "l_hip_pitch": pytest.approx(-np.pi / 2),
        "r_hip_pitch": pytest.approx(np.pi / 2),
    }
    np.testing.assert_allclose(kr2.seat.point, [0.026 + SEAT_STRIP_HALF_LENGTH, 0.0, -0.03 - 0.022], atol=1e-9)
    assert (kr2.seat.half_length, kr2.seat.half_width) == pytest.approx((SEAT_STRIP_HALF_LENGTH, 0.04))
    assert kr2.stand_pelvis_height == pytest.approx(0.2897270 - 0.03, abs=1e-6)


def test_the_dry_run_scene_supports_each_foot_by_all_its_sole_geoms(kr2: RobotBody) -> None:
    """kr2's feet are two unnamed boxes each: the scene's support polygon is the hull of both, its sites
    (sole, seat point, hand) are added, and the pelvis effector counts the thighs and hip blocks."""
    import mujoco

    from keyrobot.safety.scene import build_scene

    scene = build_scene(load_robot_config(KR2_TOML), None)
    for effector in ("l_foot", "r_foot"):
        np.testing.assert_allclose(scene.foot_polygons[effector], kr2.legs[effector[0]].sole.points_body)
        assert len(scene.foot_polygons[effector]) == 6
        assert scene.effector_sites[effector] == f"{effector[0]}_sole"
    for site in ("l_sole", "r_sole", "sit", "l_hand", "r_hand"):
        assert mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_SITE, site) >= 0
    pelvis = {scene.bodies[b] for b in scene.effector_bodies["pelvis"]}
    assert pelvis == {"torso", "l_hip_roll_link", "r_hip_roll_link", "l_thigh_link", "r_thigh_link"}
