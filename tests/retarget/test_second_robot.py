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


# kr2 (tests/robots/kr2): built differently (mirrored axes, two-box feet centred under the ankles, no sites,
# other lengths); its config holds no geometric value: sites and support patches come from its MJCF.
KR2 = Path(__file__).parents[1] / "robots" / "kr2" / "kr2.toml"


@pytest.fixture(scope="module")
def kr2() -> tuple:
    robot = load_robot_config(KR2)
    motion, report = retarget(squat_motion(depth=0.7), robot)
    return robot, motion, report


def test_kr2_scale_and_sites_come_from_its_mjcf(kr2: tuple) -> None:
    from keyrobot.retarget.config import load_retarget_config

    robot, _motion, report = kr2
    assert report["scale"] == pytest.approx((0.125 + 0.120 + 0.035) / (0.53 * 1.70), rel=1e-3)
    config = load_retarget_config(robot)
    added = {site.name: site for site in config.extra_sites}
    assert {"l_sole", "r_sole", "pelvis", "sit", "l_hand", "r_hand"} <= set(added)
    assert added["l_sole"].body == "l_foot_link" and added["l_sole"].pos == pytest.approx(
        (0.0, 0.005, -0.035)
    )
    foot = config.effector("l_foot")
    assert foot is not None and foot.support_patch == pytest.approx((0.065, 0.04))
    assert len(foot.support_polygon) == 6  # the hull of the heel and toe boxes


def test_kr2_keeps_feet_and_balance_on_its_own_soles(kr2: tuple) -> None:
    robot, motion, _report = kr2
    m = measure(motion, robot)
    for effector, site in (("l_foot", "l_sole"), ("r_foot", "r_sole")):
        for start, end in stance_runs(motion, effector):
            p = m.sites[site][start:end]
            assert np.linalg.norm(p - p[0], axis=1).max() < 0.002
    # the hexagonal sole lies inside its 0.13 x 0.08 bounding rectangle; 15 mm inside that rectangle is at
    # least 10 mm inside the hexagon (its cut corners are 5 mm deep)
    feet = {"l_foot": ("l_sole", 0.065, 0.04), "r_foot": ("r_sole", 0.065, 0.04)}
    margins = com_margins(motion, m, feet)[quasi_static_mask(motion)]
    assert margins.min() >= 0.015
    assert m.limit_margin.min() >= 0.05 - 1e-9
    assert m.self_penetration <= 0.0


def test_a_robot_without_a_joint_mapping_is_told_what_to_set(tmp_path: Path) -> None:
    from keyrobot.errors import ConfigError
    from keyrobot.retarget.config import load_retarget_config

    text = KR2.read_text()
    (tmp_path / "kr2.xml").write_text((KR2.parent / "kr2.xml").read_text())
    (tmp_path / "bare.toml").write_text(text[: text.index("[retarget.joints]")])
    with pytest.raises(
        ConfigError, match=r"key 'retarget.joints': is missing: a robot's config must map its limb"
    ):
        load_retarget_config(load_robot_config(tmp_path / "bare.toml"))
    (tmp_path / "part.toml").write_text(text.replace('l_knee = { source = "l_knee", offset = 0.8 }\n', ""))
    with pytest.raises(ConfigError, match=r"key 'retarget.joints.l_knee': is missing: .*unmapped: l_knee$"):
        load_retarget_config(load_robot_config(tmp_path / "part.toml"))


def test_kr2_squat_passes_the_dry_run(kr2: tuple, tmp_path: Path) -> None:
    """The dry-run supports kr2 on its two-box soles and finds its sites with no name in its config."""
    from keyrobot.motion import save_motion
    from keyrobot.safety import dry_run

    robot, motion, _report = kr2
    path = save_motion(motion, tmp_path / "kr2_squat.npz")
    report = dry_run(path, robot)
    failed = [c["name"] for c in report["checks"] if not c["passed"]]
    assert report["verdict"] == "pass", failed
    balance = next(c for c in report["checks"] if c["name"] == "balance")
    assert balance["worst"] > 0.005  # CoM and CoP inside the hull of both boxes of both feet


@pytest.mark.slow(seconds=15)
def test_kr2_steps_up_the_robot_scale_box_and_passes_the_dry_run_robustly(tmp_path: Path) -> None:
    """A second robot, built differently (longer legs, mirrored right axes, two-box feet under the ankles), plans
    op3/box_step_up on its own body and passes the dry-run with its default robust sweep, from MJCF + config."""
    from keyrobot.motion import save_motion
    from keyrobot.planning.scenario import load_scenario
    from keyrobot.planning.synthesize import synthesize
    from keyrobot.retarget import RetargetOptions
    from keyrobot.retarget.misses import contact_misses
    from keyrobot.safety import dry_run

    robot = load_robot_config(KR2)
    character = synthesize(load_scenario("op3/box_step_up"), robot=str(KR2)).motion
    motion, report = retarget(character, robot, RetargetOptions())
    assert contact_misses(report) == []
    verdict = dry_run(save_motion(motion, tmp_path / "kr2_box.npz"), robot)
    assert verdict["verdict"] == "pass", (verdict["failed"], verdict.get("robust", {}).get("pass_rate"))


@pytest.mark.slow(seconds=15)
@pytest.mark.parametrize("scene", ["op3/chair_sit", "op3/chair_stand"])
def test_kr2_sits_on_and_stands_from_the_robot_scale_stool(scene: str, tmp_path: Path) -> None:
    """The second robot on the OP3's stool (0.12 m, feet 0.22 m apart, toes out 25 degrees), from MJCF + config:
    every contact reached and a passing dry-run with its default robust sweep. On the stool's earlier stance
    (0.115 m, toes straight, 0.18 m apart) synth refused both: its 0.125 m thighs needed hip flexion past range."""
    from keyrobot.motion import save_motion
    from keyrobot.planning.scenario import load_scenario
    from keyrobot.planning.synthesize import synthesize
    from keyrobot.retarget import RetargetOptions
    from keyrobot.retarget.misses import contact_misses
    from keyrobot.safety import dry_run

    robot = load_robot_config(KR2)
    character = synthesize(load_scenario(scene), robot=str(KR2)).motion
    motion, report = retarget(character, robot, RetargetOptions())
    assert contact_misses(report) == []
    verdict = dry_run(save_motion(motion, tmp_path / "kr2_chair.npz"), robot)
    assert verdict["verdict"] == "pass", (verdict["failed"], verdict.get("robust", {}).get("pass_rate"))
