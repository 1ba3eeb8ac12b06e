"""`keyrobot simulate`: exit codes, reports beside the motions, batch, plots, video, bad input."""

from __future__ import annotations

import json

import motions as M  # noqa: N812
import numpy as np
import pytest

from keyrobot.cli import main
from keyrobot.motion import Motion, load_motion, save_motion, sha256_file


def test_safe_motion_exits_0_and_writes_the_report_beside_it(saved, capsys, tmp_path):
    path = tmp_path / "stand.npz"
    path.write_bytes(saved("stand", M.hold_stand).read_bytes())
    assert main(["simulate", str(path)]) == 0
    out = capsys.readouterr().out
    assert "verdict: PASS" in out and "balance" in out
    report = json.loads((tmp_path / "stand.report.json").read_text())
    assert report["verdict"] == "pass"
    # the robust sweep runs unless told otherwise: op3.toml's [safety] robust_variants
    assert report["robust"]["variants"] == 6 and report["robust"]["passed"] is True


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--robust", "-1"], "--robust -1 is outside the allowed range 0..100"),
        (["--timestep", "1"], "--timestep 1 is outside the allowed range 0.0005..0.005 s"),
        (["--rate", "nan"], "--rate nan is outside the allowed range 20..1000 Hz"),
    ],
)
def test_options_are_range_checked(saved, capsys, tmp_path, argv, message):
    assert (
        main(["simulate", str(saved("stand", M.hold_stand)), "--report", str(tmp_path / "r.json"), *argv])
        == 2
    )
    assert message in capsys.readouterr().err
    assert not (tmp_path / "r.json").exists()


def test_unsafe_motion_exits_1_and_still_writes_the_report(saved, capsys, tmp_path):
    report_path = tmp_path / "out" / "r.json"
    report_path.parent.mkdir()  # an output's folder must exist (checked before the dry-run starts)
    assert main(["simulate", str(saved("beyond_limit", M.beyond_limit)), "--report", str(report_path)]) == 1
    assert "verdict: FAIL (joint_limits" in capsys.readouterr().out
    assert json.loads(report_path.read_text())["verdict"] == "fail"


def test_threshold_override_from_the_command_line(saved, tmp_path):
    report_path = tmp_path / "r.json"
    code = main(
        [
            "simulate",
            str(saved("stand", M.hold_stand)),
            "--report",
            str(report_path),
            "--set",
            "max_torque=0.1",
        ]
    )
    assert code == 1
    report = json.loads(report_path.read_text())
    assert report["failed"][0] == "torque_saturation"
    assert report["settings"]["thresholds"] == {"max_torque": 0.1}


def test_batch_runs_in_parallel_with_one_report_each(saved, capsys, tmp_path):
    paths = []
    for name, builder in (("stand", M.hold_stand), ("beyond_limit", M.beyond_limit)):
        path = tmp_path / f"{name}.npz"
        path.write_bytes(saved(name, builder).read_bytes())
        paths.append(str(path))
    assert main(["simulate", *paths, "-j", "2"]) == 1
    out = capsys.readouterr().out
    assert "stand.npz" in out and "beyond_limit.npz" in out and "joint_limits" in out
    assert json.loads((tmp_path / "stand.report.json").read_text())["verdict"] == "pass"
    assert json.loads((tmp_path / "beyond_limit.report.json").read_text())["verdict"] == "fail"


@pytest.mark.slow(seconds=4)
def test_plots_are_written(saved, tmp_path):
    out = tmp_path / "plots"
    assert (
        main(
            [
                "simulate",
                str(saved("squat", M.squat)),
                "--report",
                str(tmp_path / "r.json"),
                "--plots",
                str(out),
                "-q",
            ]
        )
        == 0
    )
    assert sorted(p.name for p in out.iterdir()) == ["balance.png", "joints.png", "torques.png"]
    assert all(p.stat().st_size > 10_000 for p in out.iterdir())


@pytest.mark.slow(seconds=3)
def test_video_is_written_off_screen(saved, tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    video = tmp_path / "stand.mp4"
    code = main(
        [
            "simulate",
            str(saved("stand", M.hold_stand)),
            "--report",
            str(tmp_path / "r.json"),
            "--video",
            str(video),
            "-q",
        ]
    )
    assert code == 0 and video.stat().st_size > 1000


def test_character_motion_is_bad_input(make_motion, capsys, tmp_path):
    path = save_motion(make_motion(kind="character"), tmp_path / "character.npz")
    assert main(["simulate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "this command needs a robot motion" in err
    assert not (tmp_path / "character.report.json").exists()


def test_config_not_matching_the_motion_joints_is_bad_input(op3, capsys, tmp_path):
    motion = M.hold_stand(op3)
    fields = {
        n: getattr(motion, n)
        for n in (
            "kind",
            "fps",
            "times",
            "root_position",
            "root_orientation",
            "contact_names",
            "target_names",
            "contact_targets",
            "metadata",
        )
    }
    short = Motion(
        joint_names=motion.joint_names[1:], joint_positions=motion.joint_positions[:, 1:], **fields
    )
    path = save_motion(short, tmp_path / "short.npz")
    assert main(["simulate", str(path), "--robot", "op3"]) == 2
    assert "does not match the joints" in capsys.readouterr().err


def test_corrupt_file_is_bad_input(capsys, tmp_path):
    path = tmp_path / "corrupt.npz"
    path.write_bytes(b"not a zip file at all")
    assert main(["simulate", str(path)]) == 2
    assert "not a readable motion" in capsys.readouterr().err


def test_motion_without_a_recorded_config_needs_robot_option(op3, capsys, tmp_path):
    motion = M.hold_stand(op3)
    motion.provenance = {"tool_version": "test"}
    path = save_motion(motion, tmp_path / "anon.npz")
    assert main(["simulate", str(path)]) == 2
    assert (
        "its provenance names no robot config (provenance.robot_config); pass --robot"
        in capsys.readouterr().err
    )
    assert main(["simulate", str(path), "--robot", "op3", "--robust", "0", "-q"]) == 0


def test_the_recorded_config_is_used_never_a_shipped_namesake(op3, capsys, tmp_path):
    custom = tmp_path / "op3.toml"  # a custom config that is also named op3
    custom.write_text(
        op3.path.read_text().replace('mjcf = "../../sim/robots/op3/op3.xml"', f'mjcf = "{op3.mjcf_path}"')
    )
    motion = M.hold_stand(op3)
    motion.provenance = {"tool_version": "test", "robot_config": str(custom)}
    motion.metadata["robot"]["config_sha256"] = sha256_file(custom)
    path = save_motion(motion, tmp_path / "custom.npz")
    assert main(["simulate", str(path), "--robust", "0", "-q"]) == 0
    report = json.loads((tmp_path / "custom.report.json").read_text())
    assert report["robot_config"]["path"] == str(custom.resolve())
    custom.write_text(
        custom.read_text() + "\n# edited\n"
    )  # its bytes changed: not the config it was made for
    assert main(["simulate", str(path), "--robust", "0"]) == 2
    assert "was made with robot config" in capsys.readouterr().err
    custom.unlink()  # gone: exit 2, and no shipped op3 in its place
    assert main(["simulate", str(path), "--robust", "0"]) == 2
    assert f"the robot config it was made for, {custom}, does not exist" in capsys.readouterr().err
    assert main(["simulate", str(path), "--robot", "op3", "--robust", "0"]) == 2  # another SHA-256


def test_bad_scene_geom_is_bad_input(op3, capsys, tmp_path):
    motion = M.hold_stand(op3)
    motion.metadata["scene"] = {"objects": [{"name": "x", "geoms": [{"type": "mesh", "size": [1]}]}]}
    path = save_motion(motion, tmp_path / "mesh.npz")
    assert main(["simulate", str(path)]) == 2
    assert "allowed: box, capsule, cylinder" in capsys.readouterr().err


def test_view_without_display_says_so(saved, capsys, tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    code = main(
        ["simulate", str(saved("stand", M.hold_stand)), "--report", str(tmp_path / "r.json"), "--view", "-q"]
    )
    assert code == 0
    assert "--view needs a display" in capsys.readouterr().err


def test_batch_with_a_bad_file_exits_2(saved, tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"junk")
    good = tmp_path / "stand.npz"
    good.write_bytes(saved("stand", M.hold_stand).read_bytes())
    assert main(["simulate", str(good), str(bad)]) == 2
    captured = capsys.readouterr()
    assert "ERROR" in captured.out and "bad.npz" in captured.err
    assert np.isfinite(json.loads((tmp_path / "stand.report.json").read_text())["checks"][0]["worst"])


def test_parser_and_package_import_do_not_load_mujoco():
    import subprocess
    import sys

    code = (
        "import sys, keyrobot.safety, keyrobot.cli.simulate_cmd;"
        "from keyrobot.cli import build_parser; build_parser();"
        "print('mujoco' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_stand_start_without_stand_keyframe_stands_in_the_mapped_neutral_posture(
    op3, saved, capsys, tmp_path
):
    """A model without keyframes (MuJoCo Menagerie's OP3) stands in the joint mapping's neutral posture."""
    import re

    xml = op3.mjcf_path.read_text()
    (tmp_path / "op3.xml").write_text(re.sub(r"<keyframe>.*?</keyframe>", "", xml, flags=re.S))
    toml = op3.path.read_text().replace('mjcf = "../../sim/robots/op3/op3.xml"', 'mjcf = "op3.xml"')
    config = tmp_path / "op3.toml"
    config.write_text(toml)
    motion = load_motion(saved("stand", M.hold_stand))
    motion.provenance = {"tool_version": "test", "robot_config": str(config)}
    motion.metadata["robot"]["config_sha256"] = sha256_file(config)
    path = save_motion(motion, tmp_path / "stand.npz")
    code = main(
        ["simulate", str(path), "--start", "stand", "--robust", "0", "--report", str(tmp_path / "r.json")]
    )
    err = capsys.readouterr().err
    assert code == 0, err
    assert "keyframe" not in err
