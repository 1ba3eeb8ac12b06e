"""A config ported to a differently built model of the same robot, as MuJoCo Menagerie builds the OP3.

Menagerie's robotis_op3/op3.xml negates eleven of our OP3's joint axes. Ported the way a new user ports it
(each ``[joints]`` range and servo sign flipped, the model's keyframes mirrored, ``[retarget.joints]`` copied
unchanged), the config must plan and retarget exactly the motion of the shipped OP3, mirrored column by column:
the mapping's signs follow from the MJCF's axes. The rest of Menagerie's build (joints without ranges, no sites, no
keyframes, unnamed collision meshes instead of primitives, feet of two boxes) must still pass the dry-run."""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from keyrobot.motion import load_motion, save_motion
from keyrobot.planning.scenario import load_scenario
from keyrobot.planning.synthesize import synthesize
from keyrobot.retarget import RetargetOptions, retarget
from keyrobot.retarget.config import load_retarget_config
from keyrobot.robot_body import mapped_neutral_qpos, robot_body
from keyrobot.robot_config import RobotConfig, load_robot_config
from keyrobot.safety import dry_run
from keyrobot.safety.scene import build_scene

MENAGERIE_NEGATED = ("head_tilt", "l_sho_roll", "r_sho_pitch", "r_sho_roll", "l_hip_yaw", "l_hip_roll",
                     "l_ank_pitch", "r_hip_yaw", "r_hip_roll", "r_hip_pitch", "r_knee")  # fmt: skip
"""The joints whose axis Menagerie's robotis_op3/op3.xml gives the opposite sign of ours."""


def _negate(values: str, columns: list[int]) -> str:
    items = values.split()
    for c in columns:
        items[c] = repr(-float(items[c]))
    return " ".join(items)


def port_to_mirrored_axes(folder: Path) -> RobotConfig:
    """The shipped OP3 with Menagerie's axis signs, and op3.toml ported to it as a user would."""
    op3 = load_robot_config("op3")
    xml, toml = op3.mjcf_path.read_text(), op3.path.read_text()
    joints = re.findall(r'<joint name="([^"]+)"', xml)
    actuated = re.findall(r'<position[^>]*joint="([^"]+)"', xml)
    for name in MENAGERIE_NEGATED:
        match = re.search(rf'name="{name}" axis="(\S+) (\S+) (\S+)" range="(\S+) (\S+)"', xml)
        assert match is not None, name
        axis = " ".join(repr(-float(v)) if float(v) else "0" for v in match.groups()[:3])
        low, high = float(match[4]), float(match[5])
        xml = xml.replace(match[0], f'name="{name}" axis="{axis}" range="{-high} {-low}"')
        table = re.search(rf"\[joints\.{name}\][^\[]*", toml)
        assert table is not None, name
        low_c = float(re.search(r"min_position = (\S+)", table[0])[1])  # type: ignore[index]
        high_c = float(re.search(r"max_position = (\S+)", table[0])[1])  # type: ignore[index]
        ported = re.sub(r"min_position = \S+", f"min_position = {-high_c}", table[0])
        ported = re.sub(r"max_position = \S+", f"max_position = {-low_c}", ported)
        ported = re.sub(r"sign = (-?1)", lambda s: f"sign = {-int(s[1])}", ported)
        toml = toml.replace(table[0], ported)
    qpos_columns = [7 + joints.index(n) for n in MENAGERIE_NEGATED]
    ctrl_columns = [actuated.index(n) for n in MENAGERIE_NEGATED]
    xml = re.sub(r'qpos="([^"]+)"', lambda m: f'qpos="{_negate(m[1], qpos_columns)}"', xml)
    xml = re.sub(r'ctrl="([^"]+)"', lambda m: f'ctrl="{_negate(m[1], ctrl_columns)}"', xml)
    (folder / "op3_mirrored.xml").write_text(xml)
    toml = re.sub(r'mjcf = "[^"]*"', 'mjcf = "op3_mirrored.xml"', toml).replace(
        'name = "op3"', 'name = "op3_mirrored"'
    )
    (folder / "op3_mirrored.toml").write_text(toml)
    return load_robot_config(folder / "op3_mirrored.toml")


@pytest.fixture(scope="module")
def mirrored(tmp_path_factory: pytest.TempPathFactory) -> RobotConfig:
    return port_to_mirrored_axes(tmp_path_factory.mktemp("ported"))


def test_the_copied_mapping_is_mirrored_where_the_axis_is(mirrored: RobotConfig) -> None:
    shipped = {j.joint: j for j in load_retarget_config(load_robot_config("op3")).joints}
    ported = {j.joint: j for j in load_retarget_config(mirrored).joints}
    for name, joint in shipped.items():
        flip = -1.0 if name in MENAGERIE_NEGATED else 1.0
        assert (ported[name].sign, ported[name].offset) == (flip * joint.sign, flip * joint.offset), name
    assert ported["r_knee"].offset == pytest.approx(-0.8)  # the stand crouch still bends the knee forward


def test_the_ported_robot_plans_and_retargets_the_shipped_motion_mirrored(
    mirrored: RobotConfig, shipped_pipeline, tmp_path: Path
) -> None:
    character_path, robot_path, _ = shipped_pipeline("op3/chair_sit")
    character = synthesize(load_scenario("op3/chair_sit"), robot=str(mirrored.path)).motion
    expected = load_motion(character_path)
    np.testing.assert_allclose(character.joint_positions, expected.joint_positions, atol=1e-9)
    motion, report = retarget(character, mirrored, RetargetOptions())
    shipped = load_motion(robot_path)
    assert list(motion.joint_names) == list(shipped.joint_names)
    flip = np.array([-1.0 if n in MENAGERIE_NEGATED else 1.0 for n in shipped.joint_names])
    np.testing.assert_allclose(motion.joint_positions * flip, shipped.joint_positions, atol=1e-6)
    np.testing.assert_allclose(motion.root_position, shipped.root_position, atol=1e-6)
    assert report["robot"] == "op3_mirrored", report["robot"]


def _mesh_vertices(kind: str, tag: str) -> np.ndarray:
    """(V, 3) [m] points in the body frame whose convex hull is the primitive of geom ``tag`` (capsules: rings)."""
    size = [float(v) for v in re.search(r'size="([^"]+)"', tag)[1].split()]  # type: ignore[index]
    if kind == "box":
        pos = (
            np.array([float(v) for v in re.search(r' pos="([^"]+)"', tag)[1].split()])
            if " pos=" in tag
            else 0.0
        )  # type: ignore[index]
        corners = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
        return pos + corners * np.array(size)
    ends = np.array([float(v) for v in re.search(r'fromto="([^"]+)"', tag)[1].split()]).reshape(2, 3)  # type: ignore[index]
    axis = (ends[1] - ends[0]) / np.linalg.norm(ends[1] - ends[0])
    side = np.cross(axis, [1.0, 0, 0] if abs(axis[0]) < 0.9 else [0, 1.0, 0])
    side /= np.linalg.norm(side)
    other = np.cross(axis, side)
    points = []
    for end, outward in ((ends[0], -1.0), (ends[1], 1.0)):
        for phi in np.linspace(0.0, np.pi / 2, 4):
            for theta in np.linspace(0.0, 2 * np.pi, 12, endpoint=False):
                ring = np.cos(theta) * side + np.sin(theta) * other
                points.append(end + size[0] * (np.cos(phi) * ring + outward * np.sin(phi) * axis))
    return np.unique(np.round(points, 9), axis=0)


def port_to_menagerie_build(folder: Path) -> RobotConfig:
    """:func:`port_to_mirrored_axes`, then Menagerie's build: no joint ranges, no sites, no keyframes, every
    collision primitive but the feet an unnamed inline mesh, each foot two boxes (long and narrow, short and
    wide)."""
    config = port_to_mirrored_axes(folder)
    xml = config.mjcf_path.read_text()
    xml = re.sub(r' range="[^"]*"', "", xml).replace(' limited="true"', "")
    xml = xml.replace('inheritrange="1"', 'ctrlrange="-3.141592 3.141592"')
    xml = re.sub(r'\s*<site name="[^"]+"[^>]*/>', "", xml)
    xml = re.sub(r"<keyframe>.*?</keyframe>", "", xml, flags=re.S)
    meshes = []

    def to_mesh(match: re.Match[str]) -> str:
        tag = match[0]
        kind = re.search(r'type="([^"]+)"', tag)[1]  # type: ignore[index]
        vertices = _mesh_vertices(kind, tag)
        meshes.append(
            f'<mesh name="m{len(meshes)}" vertex="{" ".join(f"{v:.9f}" for v in vertices.ravel())}"/>'
        )
        mass = re.search(r'mass="[^"]+"', tag)
        return f'<geom class="collision" type="mesh" mesh="m{len(meshes) - 1}" {mass[0] if mass else ""}/>'

    xml = re.sub(r'<geom name="[^"]+" class="collision"[^>]*?/>', to_mesh, xml, flags=re.S)
    for side, sign in (("l", 1), ("r", -1)):
        xml, count = re.subn(
            rf'<geom name="{side}_foot_collision" class="foot" pos="[^"]*" mass="0.069"/>',
            f'<geom class="foot" pos="0.024 {sign * 0.013} -0.0255" size="0.0635 0.028 0.005" mass="0.069"/>'
            f'<geom class="foot" pos="0.024 {sign * 0.0125} -0.0255" size="0.057 0.039 0.005" mass="0"/>',
            xml,
        )
        assert count == 1, side
    xml = xml.replace("<default>", "<asset>" + "".join(meshes) + "</asset><default>", 1)
    config.mjcf_path.write_text(xml)
    return load_robot_config(config.path)


def test_the_menagerie_build_of_the_op3_sits_down_and_passes_the_dry_run(tmp_path: Path) -> None:
    config = port_to_menagerie_build(tmp_path)
    xml = config.mjcf_path.read_text()
    assert "<site name" not in xml and " range=" not in xml and 'name="l_foot_collision"' not in xml
    assert "<key " not in xml  # the neutral posture is the joint mapping's (robot_body.mapped_neutral_qpos)
    assert xml.count('type="mesh"') == 14  # every collision primitive but the feet
    character = synthesize(load_scenario("op3/chair_sit"), robot=str(config.path)).motion
    motion, _ = retarget(character, config, RetargetOptions())
    path = save_motion(motion, tmp_path / "robot_motion.npz")
    verdict = dry_run(path, config)
    assert verdict["verdict"] == "pass", verdict["failed"]


def test_the_mapped_neutral_posture_of_the_op3_is_its_stand_crouch() -> None:
    """Without a keyframe the neutral posture is the mapping's (every joint at its offset): on the shipped OP3
    its legs are exactly the "stand" keyframe's crouch."""
    op3 = load_robot_config("op3")
    model = mujoco.MjModel.from_xml_path(str(op3.mjcf_path))
    qpos = mapped_neutral_qpos(model, op3, robot_body(op3).joints)
    stand = model.key("stand").qpos
    legs = [j for j in op3.joint_names if j[2:5] in ("hip", "kne", "ank")]
    for name in legs:
        adr = model.jnt_qposadr[model.joint(name).id]
        assert qpos[adr] == pytest.approx(stand[adr], abs=1e-12), name


def test_without_keyframes_the_dry_run_and_twin_stand_in_the_mapped_neutral_posture(tmp_path: Path) -> None:
    config = port_to_menagerie_build(tmp_path)
    scene = build_scene(config, None)
    assert scene.stand_qpos is not None
    expected = robot_body(config).stand_joint_positions
    assert expected is not None and expected["r_knee"] == pytest.approx(-0.8)  # Menagerie's axis: negated
    for name, angle in expected.items():
        assert scene.stand_qpos[scene.model.jnt_qposadr[scene.model.joint(name).id]] == pytest.approx(angle)


def test_without_keyframes_a_malformed_joint_mapping_is_named_not_a_crash(tmp_path: Path) -> None:
    """The neutral posture of a model without keyframes is read from [retarget.joints] before the retarget config
    checks it: a non-numeric offset there must still be a ConfigError naming the file and key (exit 2), not a
    ValueError from deep inside the robot body."""
    from keyrobot.errors import ConfigError

    config = port_to_menagerie_build(tmp_path)
    text = config.path.read_text()
    assert 'l_knee = { source = "l_knee", offset = 0.8 }' in text
    config.path.write_text(text.replace('l_knee = { source = "l_knee", offset = 0.8 }',
                                        'l_knee = { source = "l_knee", offset = "x" }'))  # fmt: skip
    with pytest.raises(ConfigError, match=r"op3_mirrored\.toml: key 'retarget\.joints\.l_knee\.offset': is 'x', allowed: a number"):
        robot_body(load_robot_config(config.path))
