"""Planning on the robot's own body: the character built from the OP3's MJCF and config."""

from __future__ import annotations

import numpy as np
import pytest

from keyrobot.character.body import body_from_metadata
from keyrobot.character.from_robot import robot_character_body
from keyrobot.character.skeleton import Skeleton
from keyrobot.errors import ConfigError, InputError
from keyrobot.planning.scenario import load_scenario, parse_scenario
from keyrobot.planning.synthesize import character_skeleton
from keyrobot.robot_config import load_robot_config

IDENTITY = np.array([[1.0, 0.0, 0.0, 0.0]])


@pytest.fixture(scope="module")
def op3_body():
    return robot_character_body(load_robot_config("op3"))


def test_dimensions_are_the_op3s(op3_body) -> None:
    """Segment lengths, hips, sole and mass come from the MJCF (facts: shared/facts/op3.md)."""
    d = op3_body.dims
    assert d.thigh == pytest.approx(0.11015, abs=1e-4)
    assert d.shank == pytest.approx(0.110, abs=1e-4)
    assert d.ankle_height == pytest.approx(0.0305, abs=1e-4)
    assert d.hip_half_width == pytest.approx(0.035, abs=1e-4)
    assert d.foot_length == pytest.approx(0.127, abs=1e-4)
    assert d.foot_breadth == pytest.approx(0.078, abs=1e-4)
    assert 0.5 * (d.ball_front - d.heel_back) == pytest.approx(0.024, abs=2e-3)  # sole centre ahead of the ankle
    assert d.upper_arm == pytest.approx(0.0904, abs=1e-4)
    assert op3_body.mass == pytest.approx(3.147, abs=1e-3)


def test_the_skeleton_stands_like_the_robot(op3_body) -> None:
    """At the neutral pose the soles are the leg length below the hips and the hands hang at the arm's reach."""
    sk = Skeleton.from_body(op3_body)
    frames = sk.effector_frames(sk.neutral(), np.zeros((1, 3)), IDENTITY)
    assert frames["l_foot"].position[0, 2] == pytest.approx(-(0.11015 + 0.110 + 0.0305), abs=1e-6)
    assert frames["l_hand"].position[0, 1] == pytest.approx(frames["l_shoulder"].position[0, 1])
    reach = frames["l_shoulder"].position[0, 2] - frames["l_hand"].position[0, 2]
    assert reach == pytest.approx(0.0904 + 0.13, abs=1e-3)
    com = sk.center_of_mass(sk.neutral(), np.zeros((1, 3)), IDENTITY)[0]
    assert 0.0 < com[2] < 0.06 and abs(com[1]) < 1e-9


def test_missing_dofs_are_fixed_and_ranges_are_the_servos(op3_body) -> None:
    """Spine, wrists and toes are fixed; a driven DOF has its servo's range minus the margin, through the
    zero-pose offset (the OP3's arms point sideways at zero)."""
    sk = Skeleton.from_body(op3_body)
    for dof in ("spine_flex", "chest_rot", "l_wri_flex", "r_toe"):
        j = sk.joint_index(dof)
        assert sk.fixed[j] and sk.lower[j] == sk.upper[j] == 0.0
    assert not sk.fixed[sk.joint_index("l_knee")]
    lo, hi = op3_body.limits["l_elbow"]
    assert (lo, hi) == pytest.approx((-2.43, 0.07), abs=1e-6)  # l_el [-2.48, 0.12] minus 0.05 rad
    lo, hi = op3_body.limits["l_sho_abd"]
    assert lo == pytest.approx(-0.42, abs=1e-2) and hi == pytest.approx(3.04, abs=1e-2)  # roll offset -pi/2
    assert sk.rigid_feet and Skeleton.from_height(1.7).rigid_feet is False


def test_body_round_trips_through_metadata(op3_body) -> None:
    sk = Skeleton.from_body(op3_body)
    again = Skeleton.from_metadata(sk.to_metadata())
    assert again.robot == "op3" and again.joint_names == sk.joint_names
    np.testing.assert_allclose(again.lower, sk.lower)
    np.testing.assert_allclose(again.mass_fractions, sk.mass_fractions)
    broken = sk.to_metadata()["body"] | {"segment_masses": {"pelvis": -1.0}}
    with pytest.raises(InputError, match="segment_masses"):
        body_from_metadata(broken)


def test_scenario_names_the_robot_or_a_height() -> None:
    scenario = load_scenario("op3/chair_sit")
    assert scenario.robot == "op3" and scenario.name == "op3/chair_sit"
    assert character_skeleton(scenario).robot == "op3"
    assert character_skeleton(scenario, height=1.7).robot is None  # --height overrides with a human
    with pytest.raises(InputError, match="either --height"):
        character_skeleton(scenario, height=1.7, robot="op3")
    data = {
        "schema_version": 1, "character": {"height": 1.7, "robot": "op3"},
        "initial": {"contacts": [{"effector": "l_foot", "target": "ground", "at": [0.0, 0.1]}]},
        "goals": [{"contacts": [{"effector": "l_foot", "target": "ground", "at": [0.0, 0.1]}]}],
    }  # fmt: skip
    with pytest.raises(ConfigError, match="either 'height'"):
        parse_scenario(data)


@pytest.mark.parametrize("config_name", ["op3", "tests/robots/kr2/kr2.toml"])
def test_the_characters_leg_angles_are_the_robots_joint_angles(config_name: str) -> None:
    """The same leg angles turn the character's foot and the robot's foot alike relative to the pelvis: the
    hip composes its rotations in the robot's chain order (the OP3's yaw, roll, pitch), so the planner's
    ranges are checked on the angles the servos take."""
    import mujoco

    from keyrobot.retarget.config import load_retarget_config

    config = load_robot_config(config_name)
    body = robot_character_body(config)
    assert body.hip_sequence == "zxy"
    sk = Skeleton.from_body(body)
    mapping = {j.source: (j.joint, j.sign) for j in load_retarget_config(config).joints if j.source}
    model = mujoco.MjModel.from_xml_path(str(config.mjcf_path))
    data = mujoco.MjData(model)
    foot = model.body(robot_body_of_foot(config)).id
    base = model.body(model.jnt_bodyid[0]).id if model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE else 1
    rng = np.random.default_rng(7)
    dofs = ["l_hip_flex", "l_hip_abd", "l_hip_rot", "l_knee", "l_ank_flex", "l_ank_inv"]

    def relative(q_char: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tf = sk.forward_kinematics(q_char[None], np.zeros((1, 3)), IDENTITY)
        R_char = tf.rotations[0, tf.names.index("l_foot")]
        data.qpos[:] = model.qpos0
        for dof in dofs:
            joint, sign = mapping[dof]
            data.qpos[model.jnt_qposadr[model.joint(joint).id]] = sign * q_char[sk.joint_index(dof)]
        mujoco.mj_kinematics(model, data)
        R_robot = data.xmat[base].reshape(3, 3).T @ data.xmat[foot].reshape(3, 3)
        return R_char, R_robot

    R_char0, R_robot0 = relative(np.zeros(len(sk.joint_names)))
    worst = 0.0
    for _ in range(20):
        q = np.zeros(len(sk.joint_names))
        for dof in dofs:
            j = sk.joint_index(dof)
            q[j] = rng.uniform(sk.lower[j], sk.upper[j])
        R_char, R_robot = relative(q)
        # each rotation relative to its own zero pose (the frames' axes may be named differently)
        difference = (R_char @ R_char0.T) - (R_robot @ R_robot0.T)
        worst = max(worst, float(np.abs(difference).max()))
    assert worst < 1e-9


def robot_body_of_foot(config) -> str:
    """The MJCF body of the left foot (the last body of the left leg's chain)."""
    from keyrobot.robot_body import robot_body

    return robot_body(config).legs["l"].foot_bodies[0]


def test_the_palm_gap_is_how_deep_the_hand_point_lies_in_the_forearm(op3_body, tmp_path) -> None:
    """The OP3's l_hand/r_hand sites are its forearm capsules' tips (on the surface): no gap, so a forearm planned on
    a handlebar rests on it; a hand site at the tip's sphere centre lies one radius (12 mm) deep."""
    import shutil

    assert op3_body.palm_gap == pytest.approx(0.0, abs=1e-9)
    config = load_robot_config("op3")
    folder = tmp_path / "op3"
    shutil.copytree(config.mjcf_path.parent, folder)
    xml = (folder / config.mjcf_path.name).read_text()
    for side in ("l", "r"):
        sign = "" if side == "l" else "-"
        assert f'<site name="{side}_hand" pos="0 {sign}0.13 0"/>' in xml
        xml = xml.replace(f'<site name="{side}_hand" pos="0 {sign}0.13 0"/>', f'<site name="{side}_hand" pos="0 {sign}0.118 0"/>')
    (folder / config.mjcf_path.name).write_text(xml)
    toml = config.path.read_text()
    mjcf_line = next(line for line in toml.splitlines() if line.startswith("mjcf"))
    (folder / "robot.toml").write_text(toml.replace(mjcf_line, f'mjcf = "{config.mjcf_path.name}"'))
    assert robot_character_body(load_robot_config(folder / "robot.toml")).palm_gap == pytest.approx(0.012, abs=1e-9)
