"""The whole gate path with the real safety stage: ``keyrobot play --simulate-first`` dry-runs in MuJoCo
(the test imports MuJoCo, playback itself never does), then plays a passing motion on the emulated bus
and refuses a failing one (exit 3)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "safety"))

from motions import beyond_limit, hold_stand, save  # the safety tests' model-built robot motions

from keyrobot.cli import main
from keyrobot.playback.telemetry import load_playlog
from keyrobot.robot_config import load_robot_config


@pytest.fixture(scope="module")
def op3():
    return load_robot_config("op3")


def test_simulate_first_then_play_a_standing_motion(op3, tmp_path, capsys):
    motion_path = save(hold_stand(op3, seconds=1.0), tmp_path, "stand")
    code = main(["play", str(motion_path), "--simulate-first", "--yes", "--quiet"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "dry-run verdict 'pass'" in captured.err and "gate passed" in captured.err
    assert (tmp_path / "stand.report.json").is_file()
    assert load_playlog(tmp_path / "stand.playlog.npz")["stop_reason"] == "completed"


def test_simulate_first_refuses_a_motion_past_a_joint_limit(op3, tmp_path, capsys):
    motion_path = save(beyond_limit(op3), tmp_path, "head")
    code = main(["play", str(motion_path), "--simulate-first", "--yes", "--quiet"])
    err = capsys.readouterr().err
    assert code == 3, err
    assert "has verdict 'fail', not 'pass'; failed checks:" in err and "head_pan" in err
    assert not (tmp_path / "head.playlog.npz").exists()  # nothing moved
