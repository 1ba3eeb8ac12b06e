"""Nominal motions pass; each check fires on a motion built to break it, with the right check named."""

from __future__ import annotations

from pathlib import Path

import motions as M  # noqa: N812
import pytest

from keyrobot.safety import DryRunOptions, dry_run
from keyrobot.safety.checks import ALL_CHECKS
from keyrobot.safety.report import failed_checks

# The nominal run alone where a test judges one check of it: the robust sweep (six more runs) is tested in
# test_report.py and by the nominal motions here.
NOMINAL = DryRunOptions(robust=0)


def _check(report, name):
    return next(c for c in report["checks"] if c["name"] == name)


@pytest.mark.parametrize("name, builder", [("stand", M.hold_stand), ("squat", M.squat)])
def test_nominal_motions_pass(saved, name, builder):
    report = dry_run(saved(name, builder))
    assert report["verdict"] == "pass", failed_checks(report)
    assert all(c["passed"] for c in report["checks"])


def test_squat_from_stand_start_passes(saved):
    report = dry_run(saved("squat", M.squat), options=DryRunOptions(start="stand"))
    assert report["verdict"] == "pass", failed_checks(report)
    assert report["settings"]["start"] == "stand"


FIRING = [
    # the clamped head also hits its range stop: 3.56 N m, above the 3.3 N m max_torque
    ("beyond_limit", M.beyond_limit, (), "joint_limits", "head_pan", False),
    ("too_fast", M.too_fast, (), "joint_velocity", "head_pan", False),
    ("self_colliding", M.self_colliding, (), "self_collision", "l_el_link/r_el_link", True),
    ("arm_into_box", M.arm_into_box, (), "unplanned_contact", "l_el_link/box", True),
    ("press_bar", M.press_bar, (), "torque_saturation", None, False),
    ("press_bar", M.press_bar, (), "tracking", None, False),  # the stalled shoulders lag their goals
    ("fall_back", M.ankle_lean, (-0.3,), "fall_tilt", "body_link", False),
    ("topple", M.topple_forward, (), "ground_contact", "head_tilt_link", False),
    ("topple", M.topple_forward, (), "impact", "head_tilt_link/floor", False),  # the face hits the floor
]
# checks shown firing by dedicated tests: below (a threshold, a first frame, a config of their own), or
# "other_file.py::test_name" in this folder
ELSEWHERE = {
    "fall_height": "test_fall_is_named_by_both_fall_checks",
    "torque_thermal": "test_thermal_proxy_fires_below_the_rms_torque",
    "balance": "test_balance_margin_near_zero_fails_nominal_lean",
    "penetration": "test_first_frame_inside_an_object_is_a_penetration",
    "joint_limits_sim": "test_a_joint_held_at_a_narrowed_limit_sags_beyond_it_in_the_simulation",
    "contact_load": "test_balance_phases.py::test_the_multi_contact_criterion_fires_on_a_fall",
    "planned_support": "test_planned_support.py::test_a_planned_hand_contact_that_never_touches_fails_naming_it",
    "slip": "test_slip.py::test_a_foot_dragged_on_a_slippery_floor_fires_slip",
}


def test_every_check_of_the_dry_run_is_shown_firing():
    shown = {case[3] for case in FIRING} | set(ELSEWHERE)
    assert shown == {check.name for check in ALL_CHECKS}
    for where in ELSEWHERE.values():
        file, _, test = where.rpartition("::")
        source = (Path(__file__).parent / file).read_text() if file else ""
        assert test in globals() if not file else f"def {test}(" in source, where


@pytest.mark.parametrize("name, builder, args, expected, where, only", FIRING)
def test_check_fires_on_motion_built_to_break_it(saved, name, builder, args, expected, where, only):
    report = dry_run(saved(name, builder, *args), options=NOMINAL)
    failed = failed_checks(report)
    assert report["verdict"] == "fail"
    assert expected in failed
    if only:
        assert failed == [expected]
    if where:
        assert _check(report, expected)["where"] == where
    assert report["failed"][0] in failed


def test_fall_is_named_by_both_fall_checks(saved):
    failed = failed_checks(dry_run(saved("fall_back", M.ankle_lean, -0.3), options=NOMINAL))
    assert {"fall_tilt", "fall_height", "balance"} <= set(failed)


def test_thermal_proxy_fires_below_the_rms_torque(saved):
    path = saved("squat", M.squat)
    nominal = _check(dry_run(path, options=NOMINAL), "torque_thermal")
    report = dry_run(
        path, options=DryRunOptions(robust=0, thresholds={"continuous_torque": nominal["worst"] * 0.8})
    )
    assert failed_checks(report) == ["torque_thermal"]
    assert _check(report, "torque_thermal")["where"] in ("l_knee", "r_knee")


def test_balance_margin_near_zero_fails_nominal_lean(saved):
    # leaning onto the toes until the centre of pressure reaches the edge
    report = dry_run(saved("lean_far", M.ankle_lean, 0.21), options=NOMINAL)
    assert "balance" in failed_checks(report)
    assert _check(report, "balance")["worst"] < 0.005


def test_first_frame_inside_an_object_is_a_penetration(op3, tmp_path):
    from keyrobot.motion import save_motion

    motion = M.hold_stand(op3, seconds=1.0)
    box = {
        "name": "block",
        "geoms": [
            {
                "name": "block/b",
                "type": "box",
                "size": [0.03, 0.03, 0.02],
                "pos": [0.05, 0.06, 0.02],
                "quat": [1, 0, 0, 0],
            }
        ],
    }
    motion.metadata["scene"] = {"objects": [box]}
    report = dry_run(save_motion(motion, tmp_path / "inside.npz"), options=NOMINAL)
    check = _check(report, "penetration")
    assert not check["passed"] and check["where"] == "l_ank_roll_link/block"
    assert "planned first frame penetrates" in check["detail"] and check["time"] < 0


def test_planned_seat_contact_passes_and_unplanned_one_fails(op3, tmp_path):
    from keyrobot.motion import save_motion
    from keyrobot.safety.api import run_once

    seated = M.sit_on_stool(op3)
    path = save_motion(seated, tmp_path / "stool.npz")
    run = run_once(path)
    assert all(r.passed for r in run.results), [r.name for r in run.results if not r.passed]
    stool = run.scene.targets.index("stool")
    assert run.context.contact_force[-1, :, stool].sum() > 0.2 * run.context.weight  # the stool carries load

    seated.contact_targets[:, 2] = -1  # the same pose, but no pelvis contact planned
    report = dry_run(save_motion(seated, tmp_path / "stool_unplanned.npz"), options=NOMINAL)
    assert "unplanned_contact" in failed_checks(report)
    assert _check(report, "unplanned_contact")["where"] == "body_link/stool"


def test_a_joint_held_at_a_narrowed_limit_sags_beyond_it_in_the_simulation(tmp_path):
    """A robot config may narrow a joint inside the MJCF range; a squat that holds the knees at that limit
    sags past it under the body weight (servo compliance), which only the simulated-limit check sees."""
    import re

    from keyrobot.motion import save_motion
    from keyrobot.resources import robot_config_path
    from keyrobot.robot_config import load_robot_config

    shipped = Path(robot_config_path("op3"))
    mjcf = (shipped.parent / "../../sim/robots/op3/op3.xml").resolve()
    text = shipped.read_text().replace('mjcf = "../../sim/robots/op3/op3.xml"', f'mjcf = "{mjcf}"')
    knee = 1.8
    for side in ("l", "r"):
        text = re.sub(rf"(\[joints\.{side}_knee\][^\[]*?max_position = )[-0-9.]+", rf"\g<1>{knee}", text)
    (tmp_path / "narrow_knees.toml").write_text(text)
    config = load_robot_config(tmp_path / "narrow_knees.toml")
    assert config.joint("l_knee").max_position == knee
    motion = M.deep_squat_hold(config, knee=knee, hold=1.0)
    motion.provenance["robot_config"] = str(config.path)
    report = dry_run(save_motion(motion, tmp_path / "squat_at_limit.npz"), config, NOMINAL)
    assert failed_checks(report) == ["joint_limits_sim"]  # commanded inside the limits: only the simulation
    assert _check(report, "joint_limits_sim")["where"] in ("l_knee", "r_knee")
