"""`keyrobot play` refuses (exit 3, reason printed) before touching any bus; no TTY without --yes is exit 2."""

from __future__ import annotations

import numpy as np
import pytest

from keyrobot.cli import main
from keyrobot.motion import load_motion, save_motion
from keyrobot.playback.telemetry import load_playlog
from keyrobot.robot_config import load_robot_config
from tests.playback.fakes import InMemoryFakeBus, make_played_files, make_robot_motion, write_report


@pytest.fixture
def files(tmp_path):
    return make_played_files(tmp_path, duration=0.5)


def run(capsys, *argv) -> tuple[int, str]:
    code = main(["play", *map(str, argv), "--port", "/dev/null-never-opened"])
    return code, capsys.readouterr().err


def test_no_report_exit_3(files, capsys):
    motion, config = files
    motion.with_name("robot_motion.report.json").unlink()
    code, err = run(capsys, motion, "--robot", config, "--yes")
    assert code == 3
    assert "keyrobot play: error: no dry-run report for robot_motion.npz" in err


def test_failing_report_exit_3(files, capsys):
    motion, config = files
    write_report(motion, config, verdict="fail")
    code, err = run(capsys, motion, "--robot", config, "--yes")
    assert code == 3 and "has verdict 'fail', not 'pass'; failed checks: joint_limits" in err


def test_report_for_another_file_exit_3(files, capsys, tmp_path):
    motion, config = files
    other = tmp_path / "other.report.json"
    write_report(motion, config, path=other, motion_sha="ab" * 32)
    code, err = run(capsys, motion, "--robot", config, "--report", other, "--yes")
    assert code == 3 and "is for another motion file" in err


def _error_lines(err: str) -> list[str]:
    return [line for line in err.splitlines() if "error:" in line]


def test_a_loosened_report_exit_3_naming_what_differs(files, capsys):
    motion, config = files
    write_report(motion, config, thresholds={"max_torque": 5.0, "balance_margin": -0.1, "slip": 0.1})
    code, err = run(capsys, motion, "--robot", config, "--yes")
    assert code == 3
    (line,) = _error_lines(err)
    assert (
        "less strict than robot config tiny.toml [safety]: max_torque 5 N m is above the config's 3.3" in line
    )
    assert "balance_margin -0.1 m is below the config's 0.005" in line and "slip 0.1 m is above" in line


def test_a_rate_mismatch_exit_3(files, capsys):
    motion, config = files
    code, err = run(capsys, motion, "--robot", config, "--rate", "50", "--yes")
    assert code == 3
    (line,) = _error_lines(err)
    assert "the report streamed at 125.0 Hz, play streams at 50 Hz" in line


def test_a_report_without_robust_sweep_needs_an_explicit_waiver(files, capsys, tmp_path, monkeypatch):
    motion, config = files
    write_report(motion, config, robust=None)
    code, err = run(capsys, motion, "--robot", config, "--yes")
    assert code == 3 and "holds no robust sweep" in err
    fake = _fake_bus(monkeypatch, config)
    code, err = run(capsys, motion, "--robot", config, "--yes", "--quiet", "--min-robust-pass-rate", "0")
    assert code == 0, err
    assert "robust sweep waived by --min-robust-pass-rate 0" in err
    log = load_playlog(motion.with_name("robot_motion.playlog.npz"))
    assert log["meta"]["gate_record"]["robust_waived"] is True and fake.goals


@pytest.mark.parametrize("value", ["nan", "2", "-1", "inf"])
def test_pass_rate_option_out_of_range_exit_2(files, capsys, value):
    motion, config = files
    code, err = run(capsys, motion, "--robot", config, "--yes", "--min-robust-pass-rate", value)
    assert code == 2
    (line,) = _error_lines(err)
    assert f"--min-robust-pass-rate {value}" in line and "outside the allowed range 0..1" in line


def _fake_bus(monkeypatch, config_path, start=None):
    """Route `play --port ...` to an in-memory fake bus (starting at ``start``, default all zeros)."""
    bus = InMemoryFakeBus(load_robot_config(config_path), start=start)
    monkeypatch.setattr("keyrobot.cli.play_cmd._make_bus", lambda port, config, baud: bus)
    return bus


def test_a_start_pose_mismatch_exit_3_before_torque(files, capsys, monkeypatch):
    motion, config = files
    first = load_motion(motion).joint_positions[0]  # the report's start pose is all zeros
    bus = _fake_bus(monkeypatch, config, start=first)
    code, err = run(capsys, motion, "--robot", config, "--yes", "--quiet")
    assert code == 3
    (line,) = _error_lines(err)
    names = load_robot_config(config).joint_names
    assert "differs from the dry-run's start pose by more than 0.1 rad at 4 joint(s)" in line
    assert all(name in line for name in names)
    assert not bus.torque and bus.goals == [] and ("torque", True) not in bus.events


def test_a_file_swapped_after_the_gate_is_not_what_is_played(files, capsys, monkeypatch, tmp_path):
    import keyrobot.cli.play_cmd as play_cmd
    import keyrobot.playback.gate as gate

    motion, config = files
    bus = _fake_bus(monkeypatch, config)
    original = load_motion(motion)
    other = make_robot_motion(load_robot_config(config), duration=0.5, amplitude=-0.4)  # its own motion
    swapped = save_motion(other, tmp_path / "other.npz")
    passed = gate.check_gate

    def check_then_swap(*args, **kwargs):
        decision = passed(*args, **kwargs)
        motion.write_bytes(swapped.read_bytes())  # swapped right after "gate passed"
        return decision

    monkeypatch.setattr(gate, "check_gate", check_then_swap)
    code, err = run(capsys, motion, "--robot", config, "--yes", "--quiet")
    assert code == 0, err
    assert load_motion(motion).joint_positions[5].tolist() == other.joint_positions[5].tolist()
    played = np.array(bus.goals)
    # every motion frame streamed is the gated motion's, none the swapped one's
    assert np.any(np.all(np.isclose(played, original.joint_positions[-1]), axis=1))
    assert not np.any(np.all(np.isclose(played, other.joint_positions[-1]), axis=1))
    assert play_cmd.read_motion_once  # the command reads the file once


def test_robot_config_comes_from_the_motion_provenance(files, capsys):
    motion, _config = files
    motion.with_name("robot_motion.report.json").unlink()
    code, err = run(capsys, motion, "--yes")
    assert code == 3 and "no dry-run report" in err


def test_no_tty_without_yes_exit_2(files, capsys, monkeypatch):
    motion, config = files
    monkeypatch.setattr("sys.stdin.isatty", lambda: False)
    code, err = run(capsys, motion, "--robot", config)
    assert code == 2 and "pass --yes" in err


def test_simulate_first_without_safety_stage_is_clear(files, capsys, monkeypatch):
    import sys
    import types

    import keyrobot
    import keyrobot.safety

    stub = types.ModuleType("keyrobot.safety")  # an install whose safety stage has no dry_run
    stub.__path__ = keyrobot.safety.__path__  # its submodules (used by other commands) still import
    monkeypatch.setitem(sys.modules, "keyrobot.safety", stub)
    monkeypatch.setattr(keyrobot, "safety", stub, raising=False)
    motion, config = files
    code, err = run(capsys, motion, "--robot", config, "--simulate-first", "--yes")
    assert code == 2 and "--simulate-first needs the safety stage" in err


def test_help_documents_exit_codes(capsys):
    with pytest.raises(SystemExit):
        main(["play", "--help"])
    out = capsys.readouterr().out
    for line in (
        "0    the motion completed",
        "3    gate refused",
        "4    communication lost",
        "143  terminated",
    ):
        assert line in out
    assert "--skip-safety-check-i-accept-the-risk" in out


def test_playback_never_imports_mujoco():
    import subprocess
    import sys

    code = (
        "import sys, keyrobot.playback, keyrobot.cli.play_cmd, keyrobot.dynamixel.bus;"
        "from keyrobot.cli import build_parser; build_parser();"
        "print('mujoco' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
