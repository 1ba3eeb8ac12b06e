"""Acceptance: `keyrobot play --twin` runs the real driver stack against the simulated robot.

A standing motion and a falling one are built from the model (tests/safety/motions.py); the robot-scale scenes
go through synth, retarget and the dry-run first; chair_stand's twin play is the shipped demo's (tests/conftest.py).
"""

from __future__ import annotations

import dataclasses
import json
import time

import numpy as np
import pytest
from motions import FPS, ankle_lean, hold_stand, save  # the safety tests' model-built robot motions

from keyrobot.cli import main
from keyrobot.dynamixel.bus import DynamixelBus
from keyrobot.motion import load_motion
from keyrobot.playback import PlaybackOptions, play
from keyrobot.playback.telemetry import load_playlog
from keyrobot.safety import dry_run
from keyrobot.twin import twin_bus


def leaning_back(config):
    """A motion that starts leaning 0.35 rad back about the ankles (past recovery) and leans on to 0.8 rad."""
    full = ankle_lean(config, -0.8, seconds=1.0, hold=1.5)
    k = int(0.45 * FPS)  # the min-jerk lean passes 0.35 rad at 45 % of its second
    sliced = {name: getattr(full, name)[k:] for name in ("joint_positions", "root_position", "root_orientation",
                                                          "contact_targets")}  # fmt: skip
    return dataclasses.replace(full, times=full.times[k:] - full.times[k], **sliced)


def test_a_motion_that_falls_in_the_dry_run_falls_on_the_twin_and_play_stops(
    op3_no_watchdog, tmp_path, capsys
):
    # it falls from its first frame on, so it falls on the twin whenever the monitor stops the stream
    path = save(leaning_back(op3_no_watchdog), tmp_path, "fall")
    report = dry_run(path, op3_no_watchdog)
    assert report["verdict"] == "fail" and "fall_tilt" in [
        c["name"] for c in report["checks"] if not c["passed"]
    ]
    # standing, the twin tracks within 0.05 rad (lag and sag); tipping over pulls the ankles off their goals
    video = tmp_path / "fall.mp4"
    code = main(["play", str(path), "--robot", str(op3_no_watchdog.path), "--twin", "--on-stop", "relax",
                 "--max-tracking-error", "0.1", "--skip-safety-check-i-accept-the-risk", "--yes", "--quiet",
                 "--video", str(video)])  # fmt: skip
    out = capsys.readouterr().out
    log = load_playlog(tmp_path / "fall.playlog.npz")
    assert code in (5, 6), out  # hardware error or tracking error
    assert (
        log["stop_reason"] in ("hardware_error", "tracking_error") and log["meta"]["stop_policy"] == "relax"
    )
    assert log["meta"]["twin"]["fell"] and "twin: FELL" in out, (log["meta"]["twin"], log["stop_reason"], out)
    assert "sim-to-sim gap" in out and log["meta"]["sim_gap"]["compared_cycles"] > 0
    assert (
        f"twin video: {video}" in out and video.stat().st_size > 10_000
    )  # rendered off-screen after the run


def test_torque_off_in_a_relax_stop_lets_the_robot_settle_under_gravity(op3_no_watchdog, tmp_path):
    path = save(hold_stand(op3_no_watchdog, seconds=0.5), tmp_path, "stand")
    options = PlaybackOptions(skip_safety_check_i_accept_the_risk=True, quiet=True, on_stop="relax",
                              install_signal_handlers=False, out=lambda message: None)  # fmt: skip
    with twin_bus(op3_no_watchdog, path, "first_frame") as emu:
        result = play(path, op3_no_watchdog, DynamixelBus(emu.port, op3_no_watchdog), options)
        standing = emu.plant("pose")
        time.sleep(1.0)
        settled = emu.plant("pose")
        torque = [emu.register(j.servo_id, "torque_enable") for j in op3_no_watchdog.joints]
    assert result.completed and result.stop.policy == "relax" and not any(torque)
    # the relax ramp ends in the safe pose; limp, the robot sinks and tips from there (the gears' damping slows it)
    assert settled["drop_m"] > standing["drop_m"] + 0.01 and settled["tilt_rad"] > standing["tilt_rad"] + 0.1, (
        standing, settled)  # fmt: skip


def test_chair_sit_on_the_twin_completes_upright_in_its_final_pose_with_the_gap_printed(shipped_demo):
    """chair_stand (the shipped demo's scenario) through synth, retarget, the dry-run and a twin play: the demo's run
    (``shipped_demo``, tests/conftest.py), whose twin play goes through ``twin_session`` and its ``finish`` as
    ``play --twin`` does; the tests beside this one run ``play --twin`` itself."""
    out = shipped_demo.stdout
    report = json.loads((shipped_demo.out / "report.json").read_text())
    assert report["verdict"] == "pass" and shipped_demo.code == 0, out
    log = load_playlog(shipped_demo.out / "twin_playlog.npz")
    assert log["stop_reason"] == "completed", out
    gap, twin = log["meta"]["sim_gap"], log["meta"]["twin"]
    assert "twin: upright" in out and not twin["fell"] and twin["pose"]["tilt_rad"] < 0.3
    assert "sim-to-sim gap" in out and f"RMS {gap['rms_rad']:.4f} rad" in out
    assert gap["rms_rad"] < 0.05 and gap["worst_error_rad"] < 0.2  # the bound of docs/twin.md
    motion = load_motion(shipped_demo.out / "robot_motion.npz")
    order = [motion.joint_names.index(n) for n in log["joint_names"]]
    # the last frame commands the planned pose plus the sag compensation tau/kp: the servos sag back towards the plan
    np.testing.assert_allclose(log["measured"][-1], motion.joint_positions[-1, order], atol=0.06)
    assert gap["worst_joint"] in log["joint_names"]


@pytest.mark.slow(seconds=12)
@pytest.mark.parametrize("name", ["op3/chair_sit", "op3/chair_stand", "op3/box_step_up"])
def test_the_passing_robot_scale_scenes_play_on_the_twin_upright_to_the_end(
    name, op3_no_watchdog, twin_scene, tmp_path, capsys
):
    """op3/chair_sit, op3/chair_stand and op3/box_step_up (planned on the OP3's body; the box's 21 s in real
    time), synthesised, retargeted and passed by the dry-run with its robust sweep in tests/twin/test_twin_scenes.py
    (``twin_scene``): play --twin completes with the robot upright and the gap within docs/twin.md's bound."""
    import shutil

    motion, report = twin_scene(name)
    assert report["verdict"] == "pass", [c["name"] for c in report["checks"] if not c["passed"]]
    for file in (motion, motion.with_name("robot_motion.report.json")):  # play writes its log beside the motion
        shutil.copy(file, tmp_path)
    path = tmp_path / motion.name
    # 25 failed cycles (0.2 s) before a comm-loss stop, not 5: on the 2-core CI machine beside CPU-bound
    # tests the twin's physics once fell 82 ms behind the wall clock 13 s into op3/box_step_up's 21 s,
    # and the stop policy (tested in tests/twin/test_faults_twin.py) ended the run with exit 4
    code = main(
        ["play", str(path), "--robot", str(op3_no_watchdog.path), "--twin", "--yes", "--quiet",
         "--max-comm-failures", "25"]
    )  # fmt: skip
    captured = capsys.readouterr()
    assert code == 0, captured.out + captured.err
    log = load_playlog(tmp_path / "robot_motion.playlog.npz")
    assert log["stop_reason"] == "completed" and not log["meta"]["twin"]["fell"], captured.out
    assert log["meta"]["sim_gap"]["rms_rad"] < 0.05 and log["meta"]["sim_gap"]["worst_error_rad"] < 0.2
    # play --twin prints the twin's figures and the gap (checked on the demo's chair_stand play too)
    assert "twin: upright" in captured.out and f"RMS {log['meta']['sim_gap']['rms_rad']:.4f} rad" in captured.out
