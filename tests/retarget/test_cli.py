"""`keyrobot retarget` through keyrobot.cli.main: output, report, and bad input (exit 2, no file)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from keyrobot.cli import main
from keyrobot.motion import load_motion, save_motion, sha256_file
from keyrobot.robot_config import load_robot_config
from tests.retarget.support import march_motion

OP3_TOML = load_robot_config("op3").path


@pytest.fixture(scope="module")
def character_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return save_motion(march_motion(), tmp_path_factory.mktemp("cli") / "march.npz")


@pytest.mark.slow(seconds=3)
def test_writes_robot_motion_report_and_plot(character_file: Path, tmp_path: Path, capsys) -> None:
    out, png = tmp_path / "robot.npz", tmp_path / "joints.png"
    assert (
        main(["retarget", str(character_file), "-o", str(out), "--plot", str(png), "--margin", "0.08"]) == 0
    )
    text = capsys.readouterr().out
    assert "time scaling: x" in text and "balance: worst CoM margin" in text and f"wrote {out}" in text
    motion = load_motion(out, kind="robot")
    robot = load_robot_config("op3")
    assert motion.joint_names == robot.joint_names
    assert motion.metadata["robot"] == {
        "name": "op3",
        "config_sha256": robot.sha256,
        "scale": pytest.approx(0.2782, abs=1e-3),
    }
    assert motion.provenance["inputs"][str(character_file)] == sha256_file(character_file)
    assert motion.provenance["inputs"][str(robot.path)] == robot.sha256
    assert motion.metadata["retarget_report"]["joint_margin"] == 0.08
    assert (motion.joint_positions >= robot.lower + 0.08 - 1e-9).all()
    assert [k["name"] for k in motion.metadata["keyposes"]] == ["initial", "touchdown"]
    assert motion.metadata["keyposes"][1]["time"] > 2.0  # retimed (the motion was slowed down)
    assert "scene" in motion.metadata and motion.metadata["quasi_static"]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _fails(argv: list[str], message: str, output: Path, capsys) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert re.search(message, err), err
    assert not output.exists()


def test_robot_motion_as_input_is_refused(character_file: Path, tmp_path: Path, capsys) -> None:
    robot_file = tmp_path / "robot.npz"
    assert main(["retarget", str(character_file), "-o", str(robot_file)]) == 0
    out = tmp_path / "again.npz"
    _fails(
        ["retarget", str(robot_file), "-o", str(out)],
        "expected a character motion .* got kind 'robot'",
        out,
        capsys,
    )


def test_unknown_robot_file(character_file: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "o.npz"
    _fails(["retarget", str(character_file), "--robot", str(tmp_path / "nope.toml"), "-o", str(out)],
           "robot config .*nope.toml' not found", out, capsys)  # fmt: skip


def _config_with(tmp_path: Path, old: str, new: str) -> Path:
    text = OP3_TOML.read_text()
    assert old in text
    text = text.replace(old, new).replace(
        'mjcf = "../../sim/robots/op3/op3.xml"',
        f'mjcf = "{OP3_TOML.parent / "../../sim/robots/op3/op3.xml"}"',
    )
    path = tmp_path / "robot.toml"
    path.write_text(text)
    return path


def test_mapping_names_missing_site(character_file: Path, tmp_path: Path, capsys) -> None:
    config = _config_with(
        tmp_path, "[retarget.effectors.l_hand]", '[retarget.effectors.l_hand]\nsite = "l_gripper"'
    )
    out = tmp_path / "o.npz"
    _fails(["retarget", str(character_file), "--robot", str(config), "-o", str(out)],
           r"key 'retarget.effectors.l_hand.site': names site 'l_gripper', which the MJCF does not have; sites: .*l_sole",
           out, capsys)  # fmt: skip


def test_mapping_names_missing_joint(character_file: Path, tmp_path: Path, capsys) -> None:
    config = _config_with(
        tmp_path, 'l_knee = { source = "l_knee", offset = 0.8 }', 'l_knee2 = { source = "l_knee" }'
    )
    out = tmp_path / "o.npz"
    _fails(["retarget", str(character_file), "--robot", str(config), "-o", str(out)],
           r"key 'retarget.joints.l_knee2': names joint 'l_knee2', which the robot does not have; joints: head_pan",
           out, capsys)  # fmt: skip


def test_mapping_names_missing_character_joint(character_file: Path, tmp_path: Path, capsys) -> None:
    config = _config_with(
        tmp_path, 'l_knee = { source = "l_knee", offset = 0.8 }', 'l_knee = { source = "l_shin" }'
    )
    out = tmp_path / "o.npz"
    _fails(
        ["retarget", str(character_file), "--robot", str(config), "-o", str(out)],
        r"retarget.joints.l_knee: the character motion has no joint 'l_shin'",
        out,
        capsys,
    )


def test_unknown_retarget_key(character_file: Path, tmp_path: Path, capsys) -> None:
    config = _config_with(tmp_path, "com_margin = 0.02", "com_margn = 0.02")
    out = tmp_path / "o.npz"
    _fails(
        ["retarget", str(character_file), "--robot", str(config), "-o", str(out)],
        r"key 'retarget.com_margn': unknown key; allowed: .*com_margin",
        out,
        capsys,
    )


def test_bad_margin(character_file: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "o.npz"
    _fails(
        ["retarget", str(character_file), "--margin", "0.9", "-o", str(out)],
        r"--margin 0.9 is outside the allowed range 0..0.5 rad",
        out,
        capsys,
    )


def test_not_a_motion_file(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    out = tmp_path / "o.npz"
    _fails(["retarget", str(bad), "-o", str(out)], "not a readable motion .npz file", out, capsys)


def test_a_motion_planned_on_another_robots_body_is_mapped_with_a_warning_naming_both(
    tmp_path: Path, capsys
) -> None:
    """op3/chair_stand planned on the OP3 and retargeted onto kr2 (tests/robots/kr2): written, with one warning
    that names both robots and the command that plans on kr2's own body."""
    from keyrobot.planning.scenario import load_scenario
    from keyrobot.planning.synthesize import synthesize

    kr2 = Path(__file__).parents[1] / "robots" / "kr2" / "kr2.toml"
    character = save_motion(synthesize(load_scenario("op3/chair_stand")).motion, tmp_path / "op3_body.npz")
    out = tmp_path / "kr2.npz"
    code = main(["retarget", str(character), "--robot", str(kr2), "-o", str(out), "--allow-misses"])
    err = capsys.readouterr().err
    assert code == 0 and out.is_file(), err
    assert f"{character} was planned on op3's own body; it is mapped onto kr2 as a scaled character" in err
    assert f"--robot {kr2}" in err
    assert load_motion(out).metadata["robot"]["name"] == "kr2"
