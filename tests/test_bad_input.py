"""Bad input on every command: exit 2, one line on stderr naming the option and its range, no traceback,
no file written (outputs are checked before the work starts)."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest

from keyrobot.cli import main
from keyrobot.motion import save_motion
from tests.playback.fakes import make_played_files, write_report
from tests.retarget.support import squat_motion


def _method99(source: Path, target: Path) -> Path:
    """A copy of a valid .npz whose members claim an unknown compression method (zipfile raises
    NotImplementedError for it)."""
    data = bytearray(source.read_bytes())
    for signature, offset in ((b"PK\x03\x04", 8), (b"PK\x01\x02", 10)):
        at = data.find(signature)
        while at >= 0:
            data[at + offset : at + offset + 2] = struct.pack("<H", 99)
            at = data.find(signature, at + 4)
    target.write_bytes(bytes(data))
    return target


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    """A tiny robot config, a robot motion with its report, a character motion, damaged motions."""
    root = tmp_path_factory.mktemp("bad_input")
    motion_path, config_path = make_played_files(root, duration=1.0)
    save_motion(squat_motion(seconds=1.0, fps=50.0), root / "character.npz")
    for name, make in (
        ("method99.npz", lambda p: _method99(motion_path, p)),
        ("garbage.npz", lambda p: p.write_bytes(b"PK\x03\x04 not really a zip")),
    ):
        path = root / name
        make(path)
        write_report(path, config_path)  # a passing report bound to it: the file itself must be refused
    for name, table in (("pb_nan", "max_tracking_error = nan\n"), ("pb_rate", "rate_hz = 1e9\n")):
        (root / name).mkdir()
        make_played_files(root / name, duration=1.0, playback=table)  # a bad [playback] table
    (root / "a_file").write_text("not a folder")
    (root / "a_folder").mkdir()
    return root


PLAY = ["play", "robot_motion.npz", "--robot", "tiny.toml", "--yes", "-q"]
SIM = ["simulate", "robot_motion.npz", "--robot", "tiny.toml"]
SYNTH = ["synth", "chair_sit", "-o", "out.npz"]
RETARGET = ["retarget", "character.npz", "-o", "ok.npz"]

# (arguments, what the one line must name)
CASES = [
    ([*PLAY, "--rate", "1e9"], ["--rate", "1e9", "20..1000 Hz"]),
    ([*PLAY, "--rate", "0.001"], ["--rate", "0.001", "20..1000 Hz"]),
    ([*PLAY, "--rate", "nan"], ["--rate", "nan"]),
    ([*PLAY, "--rate", "-125"], ["--rate", "-125"]),
    ([*PLAY, "--hold-last", "inf"], ["--hold-last", "inf", "0..60 s"]),
    ([*PLAY, "--hold-last", "-1"], ["--hold-last", "-1"]),
    ([*PLAY, "--hold-last", "1e7"], ["--hold-last", "1e7"]),
    ([*PLAY, "--read-every", "0"], ["--read-every", "0", "1..1000"]),
    ([*PLAY, "--max-comm-failures", "0"], ["--max-comm-failures", "0"]),
    ([*PLAY, "--max-tracking-error", "nan"], ["--max-tracking-error", "nan", "rad"]),
    ([*PLAY, "--max-tracking-error", "0"], ["--max-tracking-error", "0"]),
    ([*PLAY, "--max-temperature", "inf"], ["--max-temperature", "inf", "deg C"]),
    ([*PLAY, "--min-robust-pass-rate", "nan"], ["--min-robust-pass-rate", "nan", "0..1"]),
    ([*PLAY, "--min-robust-pass-rate", "2"], ["--min-robust-pass-rate", "2", "0..1"]),
    ([*PLAY, "--baud", "12345"], ["--baud", "12345", "standard Dynamixel rate"]),
    ([*PLAY, "--log", "/proc/keyrobot.playlog.npz"], ["--log", "/proc/keyrobot.playlog.npz"]),
    ([*PLAY, "--log", "nodir/run.npz"], ["--log", "nodir/run.npz", "does not exist"]),
    ([*PLAY, "--log", "a_folder"], ["--log", "a_folder", "folder"]),
    ([*PLAY, "--simulate-first", "--report", "a_file/r.json"], ["--report", "a_file/r.json"]),
    (
        ["play", "method99.npz", "--robot", "tiny.toml", "--yes", "-q"],
        ["method99.npz", "NotImplementedError"],
    ),
    (["play", "garbage.npz", "--robot", "tiny.toml", "--yes", "-q"], ["garbage.npz", "not a readable"]),
    (
        ["play", "pb_nan/robot_motion.npz", "--robot", "pb_nan/tiny.toml", "--yes", "-q"],
        ["playback.max_tracking_error", "nan", "pb_nan/tiny.toml"],
    ),
    (
        ["play", "pb_rate/robot_motion.npz", "--robot", "pb_rate/tiny.toml", "--yes", "-q"],
        ["playback.rate_hz", "1000000000.0", "20..1000"],
    ),
    (["scan", "--ids", "1-1000000000"], ["--ids", "1-1000000000", "0..252"]),
    (["scan", "--latency-ms", "-1"], ["--latency-ms", "-1", "0..255 ms"]),
    (["scan", "--latency-ms", "nan"], ["--latency-ms", "nan", "0..255 ms"]),
    (["scan", "--latency-ms", "inf"], ["--latency-ms", "inf"]),
    (["scan", "--baud", "12345"], ["--baud", "12345"]),
    (["mockbus", "--baud", "12345"], ["--baud", "12345"]),
    ([*SIM, "--timestep", "1"], ["--timestep", "1", "0.0005..0.005 s"]),
    ([*SIM, "--timestep", "0"], ["--timestep", "0"]),
    ([*SIM, "--timestep", "0.004", "--rate", "500"], ["--timestep", "0.004", "--rate"]),
    ([*SIM, "--timestep", "nan"], ["--timestep", "nan"]),
    ([*SIM, "--rate", "1e9"], ["--rate", "1e9", "Hz"]),
    ([*SIM, "--rate", "0"], ["--rate", "0"]),
    ([*SIM, "--robust", "-1"], ["--robust", "-1"]),
    ([*SIM, "--seed", "-1"], ["--seed", "-1"]),
    ([*SIM, "--jobs", "0"], ["--jobs", "0"]),
    ([*SIM, "--set", "max_torque=nan"], ["--set", "max_torque=nan", "finite"]),
    ([*SIM, "--set", "slip=inf"], ["--set", "slip=inf", "finite"]),
    ([*SIM, "--report", "/proc/r.json"], ["--report", "/proc/r.json"]),
    ([*SIM, "--report", "nodir/r.json"], ["--report", "nodir/r.json"]),
    ([*SIM, "--plots", "a_file"], ["--plots", "a_file"]),
    ([*SIM, "--video", "nodir/v.mp4"], ["--video", "nodir/v.mp4"]),
    (["simulate", "method99.npz", "--robot", "tiny.toml"], ["method99.npz", "not a readable"]),
    ([*SYNTH, "--fps", "nan"], ["--fps", "nan", "10..1000 Hz"]),
    ([*SYNTH, "--fps", "1e9"], ["--fps", "1e9"]),
    ([*SYNTH, "--height", "0"], ["--height", "0", "1..2.5 m"]),
    ([*SYNTH, "--height", "nan"], ["--height", "nan"]),
    ([*SYNTH, "--bvh", "nodir/m.bvh"], ["--bvh", "nodir/m.bvh"]),
    (["synth", "chair_sit", "-o", "/proc/m.npz"], ["--output", "/proc/m.npz"]),
    (["synth", "chair_sit", "-o", "a_file/m.npz"], ["--output", "a_file/m.npz", "not a folder"]),
    ([*RETARGET, "--margin", "-1"], ["--margin", "-1", "0..0.5 rad"]),
    ([*RETARGET, "--margin", "nan"], ["--margin", "nan"]),
    ([*RETARGET, "--json", "nodir/r.json"], ["--json", "nodir/r.json", "does not exist"]),
    ([*RETARGET, "--plot", "/proc/p.png"], ["--plot", "/proc/p.png"]),
    (["retarget", "character.npz", "-o", "/proc/ok.npz"], ["--output", "/proc/ok.npz"]),
    (["retarget", "method99.npz", "-o", "ok.npz"], ["method99.npz", "not a readable"]),
    (["demo", "--out", "a_file"], ["--out", "a_file"]),
    (["demo", "--out", "/proc/demo"], ["--out", "/proc/demo"]),
    (["demo", "--scenario", "no_such_scenario", "--out", "new_demo"], ["no_such_scenario"]),
    (["demo", "--robot", "no_such_robot", "--out", "new_demo/sub"], ["no_such_robot"]),
]


def _files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.mark.parametrize(("argv", "named"), CASES, ids=[" ".join(argv[:1] + argv[4:]) for argv, _ in CASES])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(argv, named, folder, monkeypatch, capsys):
    monkeypatch.chdir(folder)
    before = _files(folder)
    try:
        code = main(argv)
    except SystemExit as exit_:  # argparse's own errors
        code = exit_.code
    captured = capsys.readouterr()
    err = [line for line in captured.err.splitlines() if line.strip()]
    assert code == 2, captured.err
    assert "Traceback" not in captured.err
    assert err and "error:" in err[-1], captured.err
    # one line: bad input is refused before anything is announced
    assert len(err) == 1, captured.err
    for word in named:
        assert word in err[-1], (word, err[-1])
    assert _files(folder) == before  # nothing written, no temporary file, no folder
