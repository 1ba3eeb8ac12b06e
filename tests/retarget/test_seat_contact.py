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


def _counting_frames(monkeypatch) -> list[bool]:
    """Record every frame the IK solves (True: solved afresh, as a look-ahead or the first frame)."""
    from keyrobot.retarget.sequence import SequenceSolver

    solved: list[bool] = []
    solve_frame = SequenceSolver._solve_frame

    def counted(self, t, q, fresh):
        solved.append(fresh)
        return solve_frame(self, t, q, fresh)

    monkeypatch.setattr(SequenceSolver, "_solve_frame", counted)
    return solved


@pytest.mark.parametrize("name", ["op3/chair_sit", "op3/chair_stand"])
def test_a_still_seat_is_seen_ahead_and_no_frame_is_solved_twice(monkeypatch, name):
    """op3/chair_sit sits down at its end, op3/chair_stand is seated at its start; both seats are still (the
    targets constant over the stance). The seat is measured on its first frame solved ahead, so each frame is
    solved once, plus the look-ahead; solving the stance's frames first, measuring them and going back to
    where the shift begins gives the same motion to 1e-6 rad and the same depth, for 50 frames solved twice."""
    import keyrobot.retarget.seat_contact as seat_contact
    from keyrobot.planning.scenario import load_scenario

    motion = synthesize(load_scenario(name)).motion
    op3 = load_robot_config("op3")
    solved = _counting_frames(monkeypatch)
    ahead, ahead_report = retarget(motion, op3)
    (stance,) = ahead_report["seat_contact"]
    assert stance["measured_on"] == "its first frame, solved ahead"
    assert len(solved) == motion.num_frames + 1  # every frame once, and the look-ahead
    assert abs(-1e-3 * stance["solved_depth_mm"] + SEAT_PRESS) <= SEAT_TOLERANCE  # checked on the frames solved

    solved.clear()
    monkeypatch.setattr(seat_contact, "still", lambda inputs, start, end: False)
    measured, measured_report = retarget(motion, op3)
    (stance_measured,) = measured_report["seat_contact"]
    assert stance_measured["measured_on"] == "its frames"
    assert len(solved) > motion.num_frames + 20  # the stance's frames (and those leading to it) twice
    assert stance["mean_depth_mm"] == pytest.approx(stance_measured["mean_depth_mm"], abs=1e-4)
    np.testing.assert_allclose(ahead.joint_positions, measured.joint_positions, atol=1e-6)


def test_a_look_ahead_that_misjudges_the_seat_is_corrected_by_the_frames_solved(monkeypatch):
    """Should the look-ahead's configuration not be where the stance's frames settle (here it is made to sit 3 mm
    lower than it does), the frames as solved show it, and the shift is corrected by what they show."""
    from keyrobot.planning.scenario import load_scenario
    from keyrobot.retarget.sequence import SequenceSolver

    motion = synthesize(load_scenario("op3/chair_sit")).motion
    op3 = load_robot_config("op3")
    _, report = retarget(motion, op3)
    (right,) = report["seat_contact"]
    ahead = SequenceSolver.ahead

    def misjudged(self, t, q_from=None):
        q = ahead(self, t, q_from)
        q[2] -= 0.003
        return q

    monkeypatch.setattr(SequenceSolver, "ahead", misjudged)
    corrected, corrected_report = retarget(motion, op3)
    (stance,) = corrected_report["seat_contact"]
    assert stance["mean_depth_mm"] == pytest.approx(right["mean_depth_mm"] + 3.0, abs=0.05)  # what it saw
    assert stance["shift_mm"] == pytest.approx(right["shift_mm"], abs=0.2)  # what the frames corrected it to
    assert abs(-_last_frame_depth(corrected, op3) - SEAT_PRESS) <= SEAT_TOLERANCE


def test_a_seat_that_moves_is_measured_on_its_frames(shipped_pipeline):
    """op3/bicycle_mount's feet go from the floor to the pedals while it sits: its seated stance is not still,
    so its depth is the mean over the stance's frames as solved."""
    _, _, report = shipped_pipeline("op3/bicycle_mount")
    (stance,) = report["seat_contact"]
    assert stance["measured_on"] == "its frames"
