"""`keyrobot synth` through keyrobot.cli.main: outputs, bad input (exit 2, message, no file)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from keyrobot.cli import main
from keyrobot.motion import load_motion
from keyrobot.resources import scenario_path

CHAIR = scenario_path("chair_sit").read_text()


def _run(tmp_path, scenario_text: str, capsys, extra=()):
    scen = tmp_path / "scen.toml"
    scen.write_text(scenario_text)
    out = tmp_path / "out"
    out.mkdir()
    code = main(["synth", str(scen), "-o", str(out / "m.npz"), "--bvh", str(out / "m.bvh"),
                 "--plot", str(out / "k.png"), *extra])  # fmt: skip
    err = capsys.readouterr().err
    return code, err, sorted(p.name for p in out.iterdir())


def test_synth_writes_motion_bvh_and_plot(tmp_path, capsys):
    out = tmp_path / "m.npz"
    code = main(["synth", "chair_sit", "-o", str(out), "--bvh", str(tmp_path / "m.bvh"),
                 "--plot", str(tmp_path / "k.png"), "--fps", "50"])  # fmt: skip
    printed = capsys.readouterr().out
    assert code == 0
    assert "chair_sit: 5 key-poses" in printed and "frames at 50 fps" in printed
    m = load_motion(out, kind="character")
    assert m.fps == 50
    assert (
        m.provenance["scenario_sha256"]
        == __import__("hashlib").sha256(scenario_path("chair_sit").read_bytes()).hexdigest()
    )
    assert (tmp_path / "k.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["k.png", "m.bvh", "m.npz"]


def test_height_override(tmp_path, capsys):
    out = tmp_path / "m.npz"
    assert main(["synth", "chair_sit", "-o", str(out), "--height", "1.55"]) == 0
    assert load_motion(out).metadata["character"]["height"] == pytest.approx(1.55)


def test_contact_moved_twice(tmp_path, capsys):
    text = CHAIR.replace(
        '  { effector = "pelvis", target = "chair.seat", offset = [-0.03, 0.0] },\n]',
        '  { effector = "pelvis", target = "chair.seat", offset = [-0.03, 0.0] },\n'
        '  { effector = "l_foot", target = "ground", at = [0.5, 0.1] },\n]',
    )
    code, err, files = _run(tmp_path, text, capsys)
    assert code == 2 and files == []
    assert "goals[0].contacts[3].effector" in err and "move twice" in err


def test_unreachable_target(tmp_path, capsys):
    text = CHAIR.replace('offset = [-0.03, 0.0] },\n]', 'offset = [-0.03, 0.0] },\n'
                         '  { effector = "l_hand", target = "chair.backrest", offset = [-0.45, 0.0] },\n]')  # fmt: skip
    text = text.replace("backrest_height = 0.40", "backrest_height = 0.80")
    text = text.replace('"l_hand", target = "chair.backrest", offset = [-0.45, 0.0]',
                        '"l_hand", target = "ground", at = [-1.5, 0.0]')  # fmt: skip
    code, err, files = _run(tmp_path, text, capsys)
    assert code == 2 and files == []
    assert "l_hand: ground" in err and "mm beyond reach" in err
    assert "goals[0].contacts[3].target 'ground' is out of reach of l_hand" in err


@pytest.mark.parametrize(
    ("target", "message"),
    [("sofa.seat", "unknown object 'sofa'"), ("chair.cushion", "unknown target 'chair.cushion'")],
)
def test_unknown_object_or_target(tmp_path, capsys, target, message):
    text = CHAIR.replace('target = "chair.seat"', f'target = "{target}"')
    code, err, files = _run(tmp_path, text, capsys)
    assert code == 2 and files == []
    assert "goals[0].contacts[2].target" in err and message in err


def test_malformed_toml(tmp_path, capsys):
    code, err, files = _run(tmp_path, CHAIR.replace("[initial]", "[initial"), capsys)
    assert code == 2 and files == []
    assert "malformed TOML" in err


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("height = 1.70", "height = 3.0", "character.height: 3 is outside the allowed range [1, 2.5] m"),
        ("seat_height = 0.45", "seat_height = 1.5", "chair.seat_height = 1.5 m is outside the allowed range"),
        ('description = "Sit down on a chair"', 'description = "x"\ncolour = 3', "colour: unknown key"),
        (
            'effector = "pelvis"',
            'effector = "tail"',
            "goals[0].contacts[2].effector: unknown effector 'tail'",
        ),
    ],
)
def test_validation_messages_name_the_key(tmp_path, capsys, old, new, message):
    code, err, files = _run(tmp_path, CHAIR.replace(old, new), capsys)
    assert code == 2 and files == []
    assert message in err


def test_bad_fps(tmp_path, capsys):
    code = main(["synth", "chair_sit", "-o", str(tmp_path / "m.npz"), "--fps", "5"])
    assert code == 2
    assert "fps 5 is outside the allowed range" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_motion_arrays_are_consistent(tmp_path, capsys):
    out = tmp_path / "m.npz"
    assert main(["synth", "box_step_up", "-o", str(out)]) == 0
    m = load_motion(out)
    assert m.joint_positions.shape == (m.num_frames, 35)
    assert np.allclose(np.diff(m.times), 0.01)
    assert set(m.contact_names) == {"l_foot", "r_foot"}
    assert "box.top" in m.target_names


def test_handlebars_10_cm_above_the_robots_reach_fail_in_synth_naming_the_hand(tmp_path, capsys):
    """op3/bicycle_mount with the bars 10 cm above the highest point any OP3 hand can reach (shoulder
    height with straight legs plus the arm's reach, from the MJCF): exit 2, the hand named, nothing written."""
    from keyrobot.robot_body import robot_body
    from keyrobot.robot_config import load_robot_config

    body = robot_body(load_robot_config("op3"))
    highest = max(arm.shoulder[2] - body.sole_plane_z + arm.reach for arm in body.arms.values())
    text = scenario_path("op3/bicycle_mount").read_text()
    assert "handlebar_height = 0.24" in text
    code, err, files = _run(tmp_path, text.replace("handlebar_height = 0.24", f"handlebar_height = {highest + 0.10:.3f}"),
                            capsys)  # fmt: skip
    assert code == 2 and files == [], err
    assert "bicycle.handlebar_" in err and "mm beyond reach" in err
    assert err.split("error: ", 1)[1].startswith(("l_hand:", "r_hand:")), err


def test_a_stool_too_low_for_the_robots_hips_fails_in_synth_naming_the_joint(tmp_path, capsys):
    """op3/chair_sit on a stool 21 % lower (0.095 m) with the feet where they were: sitting there would take an OP3
    joint past its range in every lean the planner tries (the hips' flexion, 0.24 rad past); synth says so (exit 2,
    nothing written) instead of leaving the retargeting to slide the pelvis off its seat point (it missed by 11-25
    mm in such variations). The shipped stance plans every stool within 10 % of its 0.12 m."""
    text = scenario_path("op3/chair_sit").read_text()
    assert "seat_height = 0.12," in text
    code, err, files = _run(tmp_path, text.replace("seat_height = 0.12,", "seat_height = 0.095,"), capsys)
    assert code == 2 and files == [], err
    message = err.split("error: ", 1)[1]
    assert message.startswith("pelvis: chair.seat cannot be held at the goal key-pose: "), message
    assert re.search(
        r"[lr]_(hip_flex|ank_inv) would need -\d\.\d\d rad, 0\.\d\d rad past its range \[-\d\.\d\d, 0\.\d\d\] rad", message
    ), message


def test_feet_whose_soles_overlap_fail_in_synth_naming_both(tmp_path, capsys):
    """op3/box_step_up with the feet 60 mm apart, centre to centre: the OP3's 78 mm wide soles would be 18 mm
    inside each other (a seeded variation of the box scene once drew such a stance, and the dry-run found it
    as a self-collision). synth refuses the pose (exit 2, nothing written), naming both feet and the overlap."""
    text = scenario_path("op3/box_step_up").read_text()
    stance = re.findall(r'effector = "([lr])_foot", target = "ground", at = \[(-?[\d.]+), (-?[\d.]+)\]', text)
    assert len(stance) == 2, stance
    for side, x, y in stance:
        text = text.replace(f"at = [{x}, {y}]", f"at = [{x}, {0.03 if side == 'l' else -0.03}]")
    code, err, files = _run(tmp_path, text, capsys)
    assert code == 2 and files == [], err
    message = err.split("error: ", 1)[1]
    assert message.startswith("the initial pose: l_foot (initial.contacts[0]) and r_foot (initial.contacts[1]) "
                              "overlap by 18.0 mm"), message  # fmt: skip


def test_feet_closer_than_the_least_gap_fail_in_synth_and_a_wider_stance_plans(tmp_path, capsys):
    """op3/box_step_up with the feet 80 mm apart, centre to centre: the soles are 2 mm apart, under the 3 mm
    ``FEET_GAP`` (a seeded variation drew 2.5 mm, and its lifting foot touched the other in 3 of 6 robust
    variants). synth refuses it (exit 2, nothing written) naming both feet and the gap; 86 mm apart plans."""
    text = scenario_path("op3/box_step_up").read_text()
    stance = re.findall(r'effector = "([lr])_foot", target = "ground", at = \[(-?[\d.]+), (-?[\d.]+)\]', text)
    assert len(stance) == 2, stance

    def with_half_width(half: float) -> str:
        out = text
        for side, x, y in stance:
            out = out.replace(f"at = [{x}, {y}]", f"at = [{x}, {half if side == 'l' else -half}]")
        return out

    (tmp_path / "close").mkdir()
    code, err, files = _run(tmp_path / "close", with_half_width(0.040), capsys)
    assert code == 2 and files == [], err
    message = err.split("error: ", 1)[1]
    assert message.startswith("the initial pose: l_foot (initial.contacts[0]) and r_foot (initial.contacts[1]) "
                              "are 2.0 mm apart (their soles need 3 mm"), message  # fmt: skip
    (tmp_path / "wide").mkdir()
    code, err, files = _run(tmp_path / "wide", with_half_width(0.043), capsys)
    assert code == 0 and "m.npz" in files, err
