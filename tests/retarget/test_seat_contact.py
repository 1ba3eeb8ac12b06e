"""The seat held on the robot's geoms (keyrobot.retarget.seat_contact) and its orientation as a weighted task.

The case: the shipped op3/chair_sit, toes turned out 25 degrees. With the seat's orientation held exactly
too, every seated frame fell back to the soft QP (the seat drifted 3.3 mm off its target) and the hip blocks
stayed 3.5 mm above the seat. With the orientation weighted, the seat point is reached and the hip blocks rest
on the seat without pressing it: about 2 mm shallower than with the toes straight (its stance until
2026-12-18), where the dry-run's seat carried its planned load."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from keyrobot.motion import load_motion, save_motion
from keyrobot.planning.scenario import parse_scenario
from keyrobot.planning.synthesize import synthesize
from keyrobot.resources import scenario_path
from keyrobot.retarget import RetargetOptions, retarget
from keyrobot.retarget.config import SEAT_EFFECTOR, load_retarget_config
from keyrobot.retarget.kinematics import load_model
from keyrobot.retarget.pipeline import own_body_config
from keyrobot.retarget.seat_contact import SEAT_PRESS, SEAT_TOLERANCE, seat_depths, seat_geoms
from keyrobot.robot_config import load_robot_config


def _toes_straight(text: str) -> str:
    """op3/chair_sit's stance until 2026-12-18: toes straight, feet 0.18 m apart, on a 0.115 m stool."""
    for side in ("", "-"):
        text = text.replace(
            f"at = [0.095, {side}0.11], yaw_deg = {side}25 }}", f"at = [0.092, {side}0.09] }}"
        )
    return text.replace("seat_height = 0.12,", "seat_height = 0.115,")


@pytest.fixture(scope="module")
def toes_out(shipped_pipeline):
    _, robot_path, report = shipped_pipeline("op3/chair_sit")
    return load_motion(robot_path, kind="robot"), report, load_robot_config("op3")


def _last_frame_depth(motion, robot) -> float:
    """[m] the seat effector's depth in the seat at the motion's last (seated) frame, in the planned pose."""
    config = own_body_config(load_retarget_config(robot))
    model = load_model(robot, config, motion.metadata["scene"])
    seat = next(e for e in config.effectors if e.effector == SEAT_EFFECTOR)
    robot_geoms, scene_geoms = seat_geoms(model, seat.bodies, "chair.seat")
    qpos = model.qpos0.copy()
    qpos[:3] = motion.root_position[-1]
    qpos[3:7] = motion.root_orientation[-1]
    planned = np.asarray(motion.metadata["sag_compensation"]["planned_joint_positions"][-1])
    for name, value in zip(motion.joint_names, planned, strict=True):
        qpos[model.jnt_qposadr[model.joint(name).id]] = value
    return float(seat_depths(model, qpos[None], robot_geoms, scene_geoms)[0])


def test_a_hovering_seat_is_lowered_to_its_press_depth(toes_out):
    motion, report, robot = toes_out
    (stance,) = report["seat_contact"]
    assert stance["target"] == "chair.seat"
    short = 1e3 * SEAT_PRESS - stance["mean_depth_mm"]  # [mm] the first pass's depth short of the press
    assert short > 1e3 * SEAT_TOLERANCE
    assert stance["shift_mm"] == pytest.approx(-short)  # so the seat and root targets went down as far
    assert abs(-_last_frame_depth(motion, robot) - SEAT_PRESS) <= SEAT_TOLERANCE
    pelvis = next(c for c in report["contacts"] if c["effector"] == SEAT_EFFECTOR)
    assert pelvis["position_error_mm"] <= 2.0  # the IK reached the lowered target


def test_the_seated_frames_keep_their_stances(toes_out):
    _, report, _ = toes_out
    pelvis = next(c for c in report["contacts"] if c["effector"] == SEAT_EFFECTOR)
    assert pelvis["t_start"] > 0
    assert report["performance"]["qp_fallback_frames"] == []


def test_a_seat_at_its_press_depth_keeps_its_targets(tmp_path):
    text = _toes_straight(scenario_path("op3/chair_sit").read_text(encoding="utf-8"))
    assert "yaw_deg = 25" not in text and "seat_height = 0.115," in text
    path = save_motion(synthesize(parse_scenario(tomllib.loads(text), "straight", "straight")).motion,
                       tmp_path / "straight.npz")  # fmt: skip
    _, report = retarget(load_motion(path), load_robot_config("op3"), RetargetOptions(input_path=path))
    (stance,) = report["seat_contact"]
    assert stance["shift_mm"] == 0.0
    assert abs(stance["mean_depth_mm"] - 1e3 * SEAT_PRESS) <= 1e3 * SEAT_TOLERANCE


def test_the_seat_is_the_geom_named_like_its_target():
    robot = load_robot_config("op3")
    config = own_body_config(load_retarget_config(robot))
    scene = {"objects": [{"name": "chair", "geoms": [
        {"name": "chair/seat", "type": "box", "pos": [0, 0, 0.1], "size": [0.05, 0.04, 0.006]},
        {"name": "chair/leg0", "type": "cylinder", "pos": [0.04, 0.03, 0.05], "size": [0.005, 0.05]},
    ]}]}  # fmt: skip
    model = load_model(robot, config, scene)
    seat = next(e for e in config.effectors if e.effector == SEAT_EFFECTOR)
    robot_geoms, seat_only = seat_geoms(model, seat.bodies, "chair.seat")
    assert robot_geoms and [model.geom(g).name for g in seat_only] == ["scene/chair/seat"]
    _, whole = seat_geoms(model, seat.bodies, "chair.top")  # no geom of that name: the whole object
    assert sorted(model.geom(g).name for g in whole) == ["scene/chair/leg0", "scene/chair/seat"]


def test_the_second_solve_after_the_seat_shift_starts_where_the_inputs_change_and_matches_a_full_one(monkeypatch):
    """op3/chair_sit sits down late: the re-solve for the seat's measured depth resumes at the first frame the
    shift changes (``first_shifted_frame``) and reproduces, bit for bit, a re-solve of every frame."""
    import keyrobot.retarget.pipeline as pipeline
    from keyrobot.planning.scenario import load_scenario
    from keyrobot.retarget.seat_contact import first_shifted_frame

    motion = synthesize(load_scenario("op3/chair_sit")).motion
    op3 = load_robot_config("op3")
    starts = []

    def recorded(inputs, shift):
        starts.append(first_shifted_frame(inputs, shift))
        return starts[-1]

    monkeypatch.setattr(pipeline, "first_shifted_frame", recorded)
    resumed, _ = retarget(motion, op3)
    assert starts and 0 < starts[0] < motion.num_frames  # the sit-down's shift starts partway
    monkeypatch.setattr(pipeline, "first_shifted_frame", lambda inputs, shift: 0)  # every frame again
    full, _ = retarget(motion, op3)
    np.testing.assert_array_equal(resumed.joint_positions, full.joint_positions)


def test_the_first_solve_stops_after_the_last_seated_stance_and_changes_nothing(monkeypatch):
    """op3/chair_stand sits only at its start: the solve whose frames measure the seat's depth stops where its
    seated stance ends (``seat_measure_end``), and the motion is, bit for bit, the one measured on a first
    solve of every frame."""
    import keyrobot.retarget.pipeline as pipeline
    from keyrobot.planning.scenario import load_scenario
    from keyrobot.retarget.seat_contact import seat_measure_end

    motion = synthesize(load_scenario("op3/chair_stand")).motion
    op3 = load_robot_config("op3")
    ends = []

    def recorded(inputs):
        ends.append(seat_measure_end(inputs))
        return ends[-1]

    monkeypatch.setattr(pipeline, "seat_measure_end", recorded)
    stopped, stopped_report = retarget(motion, op3)
    assert ends and 0 < ends[0] < motion.num_frames // 2  # the seat is left early
    monkeypatch.setattr(pipeline, "seat_measure_end", lambda inputs: motion.num_frames)  # measure on all
    full, full_report = retarget(motion, op3)
    np.testing.assert_array_equal(stopped.joint_positions, full.joint_positions)
    assert stopped_report["seat_contact"] == full_report["seat_contact"]
