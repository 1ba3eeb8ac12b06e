"""The twin's command-line options: mixes it cannot honour are one line and exit 2, before anything runs."""

from __future__ import annotations

import pytest

from keyrobot.cli import main


@pytest.fixture
def motion_file(tmp_path, op3):
    from motions import hold_stand, save

    return save(hold_stand(op3, seconds=0.2), tmp_path, "stand")


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--view"], "--view shows the twin: add --twin"),
        (["--video", "x.mp4"], "--video shows the twin: add --twin"),
        (["--twin-start", "stand"], "--twin-start shows the twin: add --twin"),
        (["--twin", "--port", "/dev/ttyUSB0"], "--twin plays on a simulated robot: leave out --port"),
        (["--twin", "--video", "twin.avi"], "--video twin.avi: the file must end in .mp4"),
    ],
)
def test_play_refuses_twin_options_it_cannot_honour(motion_file, extra, message, capsys):
    code = main(["play", str(motion_file), "--skip-safety-check-i-accept-the-risk", "--yes", *extra])
    err = capsys.readouterr().err
    assert code == 2 and message in err
    assert not motion_file.with_name("stand.playlog.npz").exists()


def test_view_without_a_display_says_why(motion_file, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["play", str(motion_file), "--twin", "--view", "--yes"]) == 2
    assert "--view needs a display (no DISPLAY or WAYLAND_DISPLAY here)" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--scene", "m.npz"], "mockbus --scene belongs to the twin: add --physics"),
        (["--no-harness"], "mockbus --no-harness belongs to the twin: add --physics"),
        (["--physics", "--scene", "missing.npz"], "--scene missing.npz: no such motion file"),
    ],
)
def test_mockbus_refuses_twin_options_without_physics(extra, message, capsys):
    assert main(["mockbus", *extra]) == 2
    assert message in capsys.readouterr().err


def test_mockbus_physics_without_a_scene_cannot_start_at_a_first_frame(capsys):
    assert main(["mockbus", "--physics", "--start", "first_frame"]) == 2
    assert "--start first_frame needs --scene MOTION.npz" in capsys.readouterr().err


def test_mockbus_physics_refuses_realtime(capsys):
    assert main(["mockbus", "--physics", "--realtime"]) == 2
    assert "mockbus --realtime is for the ideal bus" in capsys.readouterr().err
