"""``play()`` and ``keyrobot play`` against the Protocol 2.0 emulator (real SDK, pty, separate process).

Full play inside the limits, timing over 10 s, and every fault path: packet loss survived, a servo
pulled mid-motion, an overload trip, SIGTERM and Ctrl-C on the command as a subprocess.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from keyrobot.dynamixel.bus import DynamixelBus
from keyrobot.dynamixel.emulator import emulated_bus
from keyrobot.dynamixel.joints import resolve_joints
from keyrobot.motion import load_motion
from keyrobot.playback import PlaybackOptions, StopReason, play
from keyrobot.playback.telemetry import load_playlog
from keyrobot.playback.trajectory import build_command_stream
from keyrobot.robot_config import load_robot_config
from tests.playback.fakes import make_played_files

REPO = Path(__file__).resolve().parents[2]


def options(**kw) -> PlaybackOptions:
    kw.setdefault("quiet", True)
    kw.setdefault("hold_last_s", 0.1)
    kw.setdefault("out", lambda m: None)
    return PlaybackOptions(**kw)


def goal_record_rad(emulator, config) -> dict[str, np.ndarray]:
    """The emulator's record of goal writes, per joint, converted back to radians."""
    record = emulator.goal_record()
    out = {}
    for joint in resolve_joints(config):
        ticks = np.array([t for _, t in record.get(joint.servo_id, [])], float)
        centre = joint.model.position_centre + joint.offset_ticks
        out[joint.name] = (ticks - centre) / (joint.sign * joint.model.ticks_per_radian)
    return out


def tick_rad(config) -> float:
    return 1.0 / resolve_joints(config)[0].model.ticks_per_radian


def later(delay_s: float, action) -> threading.Timer:
    timer = threading.Timer(delay_s, action)
    timer.daemon = True
    timer.start()
    return timer


@pytest.fixture
def files(tmp_path):
    motion_path, config_path = make_played_files(tmp_path, duration=2.0)
    return motion_path, load_robot_config(config_path)


def test_full_play_reaches_every_frame_inside_the_limits(files):
    motion_path, config = files
    motion = load_motion(motion_path)
    with emulated_bus(config) as emulator:
        result = play(motion_path, config, DynamixelBus(emulator.port, config), options())
        goals = goal_record_rad(emulator, config)
        torque = [emulator.register(j.servo_id, "torque_enable") for j in resolve_joints(config)]
    assert result.completed and result.exit_code == 0, result.detail
    log = load_playlog(result.log_path)
    slots = log["slot"]
    total = 251 + round(0.1 * 125)
    # Every slot of the time axis is either written or (after an overrun on a busy machine) counted
    # as skipped; each written goal is the motion at its slot's time, and the last one is the last frame.
    assert slots[-1] == total - 1 and slots.size + result.summary.skipped_slots == total
    assert slots.size >= 0.95 * total  # a loaded machine may skip a few (counted above)
    stream = build_command_stream(motion, config, 125.0)
    expected = stream.positions[np.minimum(slots, stream.n - 1)]
    assert np.allclose(log["commanded"], expected)
    tick = tick_rad(config)
    last = motion.joint_positions[-1]
    for k, name in enumerate(config.joint_names):
        q = goals[name]
        assert q.size >= slots.size
        assert q.min() >= config.lower[k] - tick and q.max() <= config.upper[k] + tick
        assert abs(q[-1] - last[k]) <= tick
    assert torque == [1] * len(torque)  # hold: torque stays on


@pytest.mark.slow(seconds=11)
def test_timing_over_10_s_at_125_hz(tmp_path):
    """At real-time priority where the system allows it (``play --realtime``; normal priority elsewhere), so
    the other worker of a loaded CI machine does not decide the figures."""
    motion_path, config_path = make_played_files(tmp_path, duration=10.0)
    config = load_robot_config(config_path)
    with emulated_bus(config, realtime=True) as emulator:
        result = play(motion_path, config, DynamixelBus(emulator.port, config),
                      options(hold_last_s=0.0, realtime=True))  # fmt: skip
    s = result.summary
    assert result.completed, result.detail
    # The deadlines keep the 125 Hz grid whatever the load: no slot lost from the count and no drift. How many
    # slots a loaded machine skips is a benchmark figure (benchmarks/bench_playback.py: at most 0.1 % to count
    # as sustained), not a test's: here at most 5 %, so a loop that misses every other slot still fails.
    assert s.slots == 1251 and s.cycles + s.skipped_slots == s.slots and s.skipped_slots <= 62, s
    assert abs(s.achieved_rate_hz / 125.0 - s.cycles / s.slots) < 0.01, s
    assert s.last_deadline_error_ms < 4.0, s  # the last deadline on time: no drift
    log = load_playlog(result.log_path)
    span_s = (log["woke_ns"][-1] - log["woke_ns"][0]) / 1e9
    assert abs(span_s - 10.0) < 0.01, span_s


def test_packet_loss_below_the_threshold_is_survived_and_counted(files):
    motion_path, config = files
    with emulated_bus(config) as emulator:
        bus = DynamixelBus(emulator.port, config)
        later(1.2, lambda: emulator.inject(drop=0.03, seed=3))
        result = play(motion_path, config, bus, options())
        dropped = emulator.fault_counts()["drop"]
    assert result.completed, result.detail
    assert dropped > 0
    assert result.summary.comm_errors + result.summary.bus_retries > 0  # recovered by retries or counted
    log = load_playlog(result.log_path)
    assert log["comm_error"].sum() == result.summary.comm_errors


@pytest.mark.parametrize(("policy", "torque"), [("hold", 1), ("relax", 0)])
def test_servo_pulled_mid_motion_is_comm_loss_exit_4(files, policy, torque):
    motion_path, config = files
    with emulated_bus(config) as emulator:
        later(1.6, lambda: emulator.remove_servo(2))
        result = play(motion_path, config, DynamixelBus(emulator.port, config), options(on_stop=policy))
        enabled = {j.servo_id: emulator.register(j.servo_id, "torque_enable") for j in resolve_joints(config)}
    assert result.stop_reason is StopReason.COMM_LOSS and result.exit_code == 4, result.detail
    assert "5 consecutive cycles failed" in result.detail
    assert all(
        enabled[i] == torque for i in (1, 3, 4)
    )  # the servos still on the bus end in the policy's state
    if policy == "relax":
        assert "l_sho_pitch" in result.stop.detail  # the missing servo is named, the others were done
    log = load_playlog(result.log_path)
    assert log["stop_reason"] == "comm_loss" and log["meta"]["stop_policy"] == policy


def test_overload_trip_is_hardware_error_exit_5_and_relaxes(files):
    motion_path, config = files
    with emulated_bus(config) as emulator:
        later(1.6, lambda: emulator.trip_hardware_error(3, 5))
        result = play(motion_path, config, DynamixelBus(emulator.port, config), options(on_stop="relax"))
        torque = [emulator.register(j.servo_id, "torque_enable") for j in resolve_joints(config)]
        goals = goal_record_rad(emulator, config)
    assert result.stop_reason is StopReason.HARDWARE_ERROR and result.exit_code == 5, result.detail
    assert "overload" in result.detail
    assert torque == [0] * len(torque)
    first = load_motion(motion_path).joint_positions[0]
    for k in (0, 1, 3):  # the healthy servos ramped back to the first frame
        assert abs(goals[config.joint_names[k]][-1] - first[k]) <= tick_rad(config)
    assert load_playlog(result.log_path)["stop_reason"] == "hardware_error"


@pytest.mark.parametrize(
    ("signum", "policy", "code", "reason", "torque"),
    [(signal.SIGTERM, "relax", 143, "sigterm", 0), (signal.SIGINT, "hold", 130, "sigint", 1)],
)
def test_signal_to_the_command_stops_safely(files, signum, policy, code, reason, torque):
    motion_path, config = files
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    with emulated_bus(config) as emulator:
        process = subprocess.Popen(
            [sys.executable, "-m", "keyrobot", "play", str(motion_path), "--robot", str(config.path),
             "--port", emulator.port, "--yes", "--quiet", "--on-stop", policy],
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        )  # fmt: skip
        try:
            for line in process.stderr:  # wait until streaming is about to start
                if line.startswith("soft start:"):
                    break
            time.sleep(1.5)
            process.send_signal(signum)
            out, err = process.communicate(timeout=20)
        finally:
            if process.poll() is None:
                process.kill()
        enabled = [emulator.register(j.servo_id, "torque_enable") for j in resolve_joints(config)]
    assert process.returncode == code, (out, err)
    assert f"stop: {reason}" in out
    log = load_playlog(motion_path.with_name("robot_motion.playlog.npz"))
    assert log["stop_reason"] == reason and log["meta"]["stop_policy"] == policy
    assert enabled == [torque] * len(enabled)


def test_command_without_port_plays_on_a_fresh_emulated_bus(tmp_path, capsys):
    from keyrobot.cli import main

    motion_path, config_path = make_played_files(tmp_path, duration=1.0)
    code = main(["play", str(motion_path), "--robot", str(config_path), "--yes", "--quiet", "--log",
                 str(tmp_path / "run.npz")])  # fmt: skip
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "playing on a fresh emulated bus" in captured.err and "gate passed" in captured.err
    assert "stop: completed" in captured.out and "telemetry log:" in captured.out
    assert load_playlog(tmp_path / "run.npz")["stop_reason"] == "completed"


def test_simulate_first_writes_the_report_then_plays(tmp_path, capsys, monkeypatch):
    import json

    import keyrobot.safety
    from keyrobot.cli import main
    from tests.playback.fakes import write_report as complete_report

    motion_path, config_path = make_played_files(tmp_path, duration=0.5)
    motion_path.with_name("robot_motion.report.json").unlink()
    calls = []

    def dry_run(path, robot_config, options=None):
        calls.append((Path(path), robot_config.name, options))
        rate = getattr(options, "kw", {}).get("rate_hz", 125.0)
        scratch = complete_report(Path(path), robot_config.path, path=tmp_path / "scratch.json",
                                  settings={"rate_hz": rate})  # fmt: skip
        return json.loads(scratch.read_text())

    def write_report(report, path):
        Path(path).write_text(json.dumps(report))
        return Path(path)

    class DryRunOptions:  # stands in for keyrobot.safety.DryRunOptions
        def __init__(self, **kw):
            self.kw = kw

        def __eq__(self, other):
            return isinstance(other, DryRunOptions) and other.kw == self.kw

    monkeypatch.setattr(keyrobot.safety, "dry_run", dry_run, raising=False)
    monkeypatch.setattr(keyrobot.safety, "write_report", write_report, raising=False)
    monkeypatch.setattr(keyrobot.safety, "DryRunOptions", DryRunOptions, raising=False)
    code = main(
        ["play", str(motion_path), "--robot", str(config_path), "--simulate-first", "--yes", "--quiet"]
    )
    err = capsys.readouterr().err
    assert code == 0, err
    # the dry-run streams at play's rate and runs the config's robust variants (robust left to the config)
    assert calls == [(motion_path, "tiny", DryRunOptions(rate_hz=125.0))]
    assert motion_path.with_name("robot_motion.report.json").is_file()
    assert "dry-run verdict 'pass'" in err
    code = main(["play", str(motion_path), "--robot", str(config_path), "--simulate-first", "--yes", "--quiet",
                 "--rate", "100", "--min-robust-pass-rate", "0.9"])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    assert calls[-1][2] == DryRunOptions(rate_hz=100.0)


def test_a_missing_servo_refuses_before_torque_exit_3(files, capsys):
    from keyrobot.cli import main

    motion_path, config = files
    with emulated_bus(config.joints[:3]) as emulator:  # the fourth servo (l_el, id 4) is not on the bus
        code = main(
            ["play", str(motion_path), "--robot", str(config.path), "--port", emulator.port, "--yes", "-q"]
        )
        torque = [emulator.register(i, "torque_enable") for i in (1, 2, 3)]
    err = capsys.readouterr().err
    assert code == 3, err
    assert "l_el" in err or "id 4" in err
    assert torque == [0, 0, 0]


def test_the_package_docstring_example_runs_on_the_shipped_op3_config(tmp_path, capsys, monkeypatch):
    import textwrap

    import keyrobot.playback
    from keyrobot.motion import save_motion
    from tests.playback.fakes import make_robot_motion, write_report

    config = load_robot_config("op3")
    motion = make_robot_motion(config, duration=1.0, amplitude=0.1)
    middle = (config.lower + config.upper) / 2
    wave = 0.1 * np.sin(np.linspace(0.0, 2 * np.pi, motion.times.size))[:, None]
    motion = type(motion)(**{**motion.__dict__, "joint_positions": middle + wave * np.ones(middle.size)})
    motion_path = save_motion(motion, tmp_path / "robot_motion.npz")
    write_report(Path(motion_path), config.path)
    doc = keyrobot.playback.__doc__
    start = doc.rindex("\n", 0, doc.index("from keyrobot.dynamixel.bus")) + 1
    block = []
    for line in doc[start:].splitlines():  # the indented block, up to the first unindented line
        if line.strip() and not line.startswith("      "):
            break
        block.append(line)
    example = textwrap.dedent("\n".join(block)).strip()
    monkeypatch.chdir(tmp_path)
    with emulated_bus(config) as emulator:
        code = example.replace('"/dev/ttyUSB0"', repr(emulator.port))
        exec(compile(code, "keyrobot.playback docstring", "exec"), {})
        torque = [emulator.register(j.servo_id, "torque_enable") for j in resolve_joints(config)]
    out = capsys.readouterr().out
    assert out.startswith("0 cycles") and "stop: completed" in out
    assert torque == [0] * 20  # relax
