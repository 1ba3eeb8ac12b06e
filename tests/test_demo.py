"""`keyrobot demo` end to end: synth, retarget, simulate and play on the emulated bus, files checked."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from keyrobot.cli import main
from keyrobot.motion import load_motion, sha256_file

pytestmark = pytest.mark.slow(seconds=20)


@pytest.fixture(scope="module")
def demo_folder(shipped_demo) -> tuple[Path, int]:
    """The demo's folder and exit code (``shipped_demo``, tests/conftest.py: chair_stand, op3.toml under a
    500 ms bus watchdog, the video writers stubbed)."""
    return shipped_demo.out, shipped_demo.code


def test_demo_renders_the_dry_run_it_judged(demo_folder: tuple[Path, int], shipped_demo) -> None:
    from keyrobot.safety.video import video_available

    out, _ = demo_folder
    if video_available():  # why MP4 output is impossible here (no imageio-ffmpeg); empty when it works
        assert shipped_demo.videos == []
        return
    assert [path for _, path in shipped_demo.videos] == [out / "dry_run.mp4"]
    run = shipped_demo.videos[0][0]
    assert Path(run.motion_path) == out / "robot_motion.npz" and len(run.trace.t) > 0


def test_demo_writes_every_stage_file(demo_folder: tuple[Path, int]) -> None:
    out, _ = demo_folder
    for name in (
        "motion.npz",
        "motion.bvh",
        "keyposes.png",
        "robot_motion.npz",
        "robot_joints.png",
        "report.json",
    ):
        assert (out / name).stat().st_size > 0, name
    assert sorted(p.suffix for p in (out / "plots").iterdir()) and all(
        p.suffix == ".png" for p in (out / "plots").iterdir()
    )
    assert (out / "motion.bvh").read_text().startswith("HIERARCHY")
    character = load_motion(out / "motion.npz", kind="character")
    robot = load_motion(out / "robot_motion.npz", kind="robot")
    assert robot.metadata["robot"]["name"] == "op3"
    assert character.metadata["keyposes"][0]["name"] == "initial"


def test_demo_report_is_bound_to_the_robot_motion(demo_folder: tuple[Path, int]) -> None:
    out, _ = demo_folder
    report = json.loads((out / "report.json").read_text())
    assert report["motion"]["sha256"] == sha256_file(out / "robot_motion.npz")


def test_the_shipped_demo_passes_its_dry_run_and_plays_to_the_end(demo_folder: tuple[Path, int]) -> None:
    out, code = demo_folder
    report = json.loads((out / "report.json").read_text())
    failed = [check["name"] for check in report["checks"] if not check["passed"]]
    assert report["verdict"] == "pass", f"the shipped demo (chair_stand) fails its dry-run: {failed}"
    assert code == 0
    robot = load_motion(out / "robot_motion.npz")
    with np.load(out / "playlog.npz", allow_pickle=False) as data:
        assert str(data["stop_reason"]) == "completed"
        assert tuple(data["joint_names"]) == robot.joint_names
        # the stream ended on the motion's last frame, and the servos followed it
        np.testing.assert_allclose(data["commanded"][-1], robot.joint_positions[-1], atol=1e-6)
        assert np.nanmax(np.abs(data["measured"][-1] - robot.joint_positions[-1])) < 0.01


def test_a_demo_that_fails_half_way_leaves_no_folder(tmp_path: Path, monkeypatch, capsys) -> None:
    import keyrobot.cli.demo_cmd as demo
    from keyrobot.errors import RetargetError

    def refuse(*args, **kwargs):
        raise RetargetError("cannot map this motion (test)")

    monkeypatch.setattr(demo, "_retarget", refuse)  # after synth has written its three files
    out = tmp_path / "new" / "demo"
    code = main(["demo", "--scenario", "chair_stand", "--out", str(out), "--no-video", "--no-play"])
    assert code == 2, capsys.readouterr().err
    assert "cannot map this motion" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_the_demo_plays_the_motion_again_on_the_twin_and_films_it(demo_folder: tuple[Path, int], shipped_demo) -> None:
    from keyrobot.playback.telemetry import load_playlog
    from keyrobot.safety.video import video_available

    out, _ = demo_folder
    log = load_playlog(out / "twin_playlog.npz")
    assert log["stop_reason"] == "completed" and not log["meta"]["twin"]["fell"]
    assert log["meta"]["sim_gap"]["compared_cycles"] > 0
    if video_available():  # no MP4 writer here: no twin video asked for
        assert shipped_demo.twin_videos == []
        return
    videos = shipped_demo.twin_videos
    assert [path for _, path in videos] == [out / "twin.mp4"] and videos[0][0] > 100
