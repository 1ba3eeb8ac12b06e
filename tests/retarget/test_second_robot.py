"""A second robot, built in tmp_path from MJCF + config: longer legs and a narrowed left knee.
Retargeting needs no code change: the mapping lives in the config's [retarget] table."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from keyrobot.retarget import retarget
from keyrobot.robot_config import RobotConfig, load_robot_config
from tests.retarget.support import com_margins, measure, quasi_static_mask, squat_motion, stance_runs

KNEE_MAX = 0.9  # rad: the variant's narrowed left knee


def build_variant(folder: Path) -> RobotConfig:
    """OP3 with 0.13 m thighs and shins (instead of 0.110) and the left knee limited to KNEE_MAX."""
    op3 = load_robot_config("op3")
    xml = op3.mjcf_path.read_text()
    for old, new in (
        ('_knee_link" pos="0 0 -0.11015"', '_knee_link" pos="0 0 -0.13"'),
        ('_ank_pitch_link" pos="0 0 -0.110"', '_ank_pitch_link" pos="0 0 -0.13"'),
        ('fromto="0 0 -0.025 0 0 -0.088"', 'fromto="0 0 -0.025 0 0 -0.105"'),
        ('fromto="0 0 -0.02 0 0 -0.085"', 'fromto="0 0 -0.02 0 0 -0.105"'),
        ('<joint name="l_knee" axis="0 1 0" range="-0.04 2.45"/>',
         f'<joint name="l_knee" axis="0 1 0" range="-0.04 {KNEE_MAX}"/>'),
    ):  # fmt: skip
        assert xml.count(old) >= 1, old
        xml = xml.replace(old, new)
    (folder / "long_legs.xml").write_text(xml)
    toml = op3.path.read_text()
    toml = toml.replace('name = "op3"', 'name = "op3_long_legs"').replace(
        'mjcf = "../../sim/robots/op3/op3.xml"', 'mjcf = "long_legs.xml"'
    )
    knee = toml.index("[joints.l_knee]")
    line = toml.index("max_position = 2.45", knee)
    toml = toml[:line] + f"max_position = {KNEE_MAX}" + toml[line + len("max_position = 2.45") :]
    (folder / "long_legs.toml").write_text(toml)
    return load_robot_config(folder / "long_legs.toml")


@pytest.fixture(scope="module")
def variant(tmp_path_factory: pytest.TempPathFactory) -> tuple:
    robot = build_variant(tmp_path_factory.mktemp("variant"))
    motion, report = retarget(squat_motion(depth=0.7), robot)
    return robot, motion, report


def test_variant_scale_follows_its_leg_length(variant: tuple) -> None:
    _robot, motion, report = variant
    leg = 0.13 + 0.13 + 0.0305
    assert report["scale"] == pytest.approx(leg / (0.53 * 1.70), rel=1e-3)
    assert motion.metadata["robot"]["name"] == "op3_long_legs"


def test_variant_respects_its_narrowed_knee(variant: tuple) -> None:
    robot, motion, report = variant
    l_knee, r_knee = robot.joint_names.index("l_knee"), robot.joint_names.index("r_knee")
    assert motion.joint_positions[:, l_knee].max() <= KNEE_MAX - 0.05 + 1e-9
    knee = {j["name"]: j for j in report["joints"]}["l_knee"]
    assert knee["worst_margin"] == pytest.approx(0.05, abs=1e-6)  # the narrowed knee binds the squat
    assert motion.joint_positions[:, r_knee].max() > 0.5
    m = measure(motion, robot)
    assert m.limit_margin.min() >= 0.05 - 1e-9
    assert np.all(np.abs(m.velocity) <= robot.max_velocity)
    assert np.all(np.abs(m.acceleration) <= robot.max_acceleration)
    assert m.self_penetration <= 0.0


def test_variant_keeps_feet_and_balance(variant: tuple) -> None:
    robot, motion, _report = variant
    m = measure(motion, robot)
    for effector, site in (("l_foot", "l_sole"), ("r_foot", "r_sole")):
        for start, end in stance_runs(motion, effector):
            p = m.sites[site][start:end]
            assert np.linalg.norm(p - p[0], axis=1).max() < 0.002
    feet = {"l_foot": ("l_sole", 0.0635, 0.039), "r_foot": ("r_sole", 0.0635, 0.039)}
    margins = com_margins(motion, m, feet)[quasi_static_mask(motion)]
    assert margins.min() >= 0.01
