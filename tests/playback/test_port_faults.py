"""A port that dies or is taken: a named stop with exit 4, the policy attempted, the log complete.

The emulator process is the far end of the pty; killing it is what pulling a USB adapter looks
like to the driver (reads and writes fail with EIO, termios calls with ``termios.error``).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from keyrobot.cli import main
from keyrobot.dynamixel.bus import DynamixelBus
from keyrobot.dynamixel.emulator import emulated_bus
from keyrobot.errors import CommError, PortBusyError, PortLostError
from keyrobot.playback import PlaybackOptions, StopReason, play
from keyrobot.playback.telemetry import load_playlog
from keyrobot.robot_config import load_robot_config
from tests.playback.fakes import make_played_files

REPO = Path(__file__).resolve().parents[2]


def kill_far_end(emulator) -> None:
    """End the emulator process at once (the pty master closes with it)."""
    emulator._process.kill()
    emulator._process.wait()


class DyingBus(DynamixelBus):
    """A real bus whose far end is killed just before the goals of cycle ``at`` of the streaming loop
    (or of the soft start, with ``in_soft_start``) are sent."""

    def __init__(self, emulator, config, at: int, in_soft_start: bool = False) -> None:
        super().__init__(emulator.port, config)
        self.emulator, self.at, self.in_soft_start, self.sent = emulator, at, in_soft_start, 0

    def send_goals(self, goals, read_positions=False):
        # the streaming loop asks for positions with its goals; the soft start does not
        self.sent += bool(read_positions) != self.in_soft_start
        if self.sent == self.at:
            kill_far_end(self.emulator)
        return super().send_goals(goals, read_positions)


@pytest.fixture
def files(tmp_path):
    # a 500 ms bus watchdog: these tests inject port and bus faults, and a real-time stream beside a CPU-bound
    # test worker on 2 cores twice went 120 ms without a write, which a 100 ms watchdog stops; its trip is
    # injected where it is the subject (trip_watchdog), and the arming test reads the registers
    motion_path, config_path = make_played_files(tmp_path, duration=2.0, watchdog_ms=500)
    return motion_path, load_robot_config(config_path)


@pytest.mark.parametrize("policy", ["hold", "relax"])
def test_a_port_that_dies_mid_motion_is_comm_loss_with_the_policy_attempted_and_the_log_complete(
    files, policy
):
    motion_path, config = files
    with emulated_bus(config) as emulator:
        bus = DyingBus(emulator, config, at=60)
        result = play(
            motion_path, config, bus, PlaybackOptions(quiet=True, on_stop=policy, out=lambda m: None)
        )
    assert result.stop_reason is StopReason.COMM_LOSS and int(result.exit_code) == 4, result.detail
    assert "Input/output error" in result.detail or "returned no data" in result.detail, result.detail
    assert result.stop.policy == policy and not result.stop.ok
    assert result.stop.port_lost and "could not send the watchdog disarm" in result.stop.detail
    assert not bus.is_open
    log = load_playlog(result.log_path)
    assert log["stop_reason"] == "comm_loss"
    assert log["meta"]["stop_policy"] == policy and log["meta"]["stop_outcome"] == result.stop.detail
    assert log["slot"].size == result.summary.cycles >= 59  # every cycle up to the failure is in the log
    assert np.isfinite(log["commanded"]).all()


def test_a_failed_port_raises_port_lost_at_once_and_every_later_call_too(files):
    _, config = files
    with emulated_bus(config) as emulator:
        bus = DynamixelBus(emulator.port, config).open()
        bus.read_present_positions()
        kill_far_end(emulator)
        with pytest.raises(PortLostError, match="failed during") as first:
            bus.read_present_positions()
        with pytest.raises(PortLostError) as second:
            bus.write_goal_positions(np.zeros(len(config.joint_names)))
        assert second.value is first.value and isinstance(first.value, CommError)
        assert bus.stats.retries == 0  # a dead port is not retried
        bus.close()  # does not raise
        assert not bus.is_open


def test_sigterm_to_the_process_group_while_streaming_is_exit_4_with_the_log(tmp_path):
    """``timeout keyrobot play`` sends SIGTERM to the whole group: the command's own emulated bus dies
    with it, so the policy cannot reach the servos, and that is reported, not a traceback."""
    motion_path, config_path = make_played_files(tmp_path, duration=3.0)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    process = subprocess.Popen(
        [sys.executable, "-m", "keyrobot", "play", str(motion_path), "--robot", str(config_path), "--yes",
         "--quiet", "--on-stop", "relax"],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        start_new_session=True,
    )  # fmt: skip
    try:
        seen = []
        for line in process.stderr:  # the handlers are installed right after this line
            seen.append(line)
            if line.startswith("soft start:"):
                break
        time.sleep(1.0)  # the soft start lasts 0.7 s and the motion 3 s: the signal lands while it streams
        os.killpg(process.pid, signal.SIGTERM)
        out, err = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
    err = "".join(seen) + err
    assert process.returncode == 4, err
    assert "Traceback" not in err and "termios" not in err
    # whichever the command saw first, the signal or the dead port, the stop names the failed port
    stopped = next(line for line in err.splitlines() if line.startswith("keyrobot play: stopped:"))
    assert "port '" in stopped and "failed during" in stopped, stopped
    log = load_playlog(motion_path.with_name("robot_motion.playlog.npz"))
    assert log["stop_reason"] == "comm_loss" and log["meta"]["stop_policy"] == "relax"
    assert "stop: comm_loss" in out


def test_a_second_opener_of_a_port_is_refused_as_busy(files):
    _, config = files
    with emulated_bus(config) as emulator:
        with DynamixelBus(emulator.port, config) as first:
            with pytest.raises(PortBusyError, match=f"port '{emulator.port}' is busy"):
                DynamixelBus(emulator.port, config).open()
            first.read_present_positions()  # the holder is not disturbed
            first._transport.set_baud(57600)  # a baud change does not reopen (and so unlock) the port
            with pytest.raises(PortBusyError):
                DynamixelBus(emulator.port, config).open()
        with DynamixelBus(emulator.port, config) as again:  # free once closed
            again.read_present_positions()


def test_play_on_a_port_held_by_another_program_exits_4_naming_it_busy(files, capsys):
    motion_path, config = files
    with emulated_bus(config) as emulator, DynamixelBus(emulator.port, config) as holder:
        code = main(["play", str(motion_path), "--robot", str(config.path), "--port", emulator.port, "--yes",
                     "-q"])  # fmt: skip
        holder.read_present_positions()
        torque = [emulator.register(i, "torque_enable") for i in (1, 2, 3, 4)]
    err = capsys.readouterr().err
    assert code == 4, err
    assert err.count("\n") == 2 and f"port '{emulator.port}' is busy" in err.splitlines()[-1], err
    assert torque == [0, 0, 0, 0]
    assert not motion_path.with_name("robot_motion.playlog.npz").exists()


def test_two_play_commands_on_one_port_the_second_is_refused_the_first_completes(files):
    # the second command's start-up (about 1 s of imports) beside another test worker once starved the first
    # stream past 100 ms: the fixture's 500 ms watchdog
    motion_path, config = files
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    with emulated_bus(config) as emulator:

        def command(log: str) -> list[str]:
            return [sys.executable, "-m", "keyrobot", "play", str(motion_path), "--robot", str(config.path),
                    "--port", emulator.port, "--yes", "-q", "--log", str(motion_path.with_name(log))]  # fmt: skip

        first = subprocess.Popen(command("first.npz"), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True, env=env)  # fmt: skip
        try:
            for line in first.stderr:  # the port is open (and locked) once the soft start is planned
                if line.startswith("soft start:"):
                    break
            second = subprocess.run(command("second.npz"), stdin=subprocess.DEVNULL, capture_output=True,
                                    text=True, env=env, timeout=60)  # fmt: skip
            _out, err = first.communicate(timeout=60)
        finally:
            if first.poll() is None:
                first.kill()
    assert second.returncode == 4, second.stderr
    assert "is busy" in second.stderr and "Traceback" not in second.stderr
    assert first.returncode == 0, err
    assert load_playlog(motion_path.with_name("first.npz"))["stop_reason"] == "completed"
    assert not motion_path.with_name("second.npz").exists()


class TrippingBus(DynamixelBus):
    """A real bus on which servo ``servo_id``'s Bus Watchdog trips at streaming cycle ``at``."""

    def __init__(self, emulator, config, at: int, servo_id: int) -> None:
        super().__init__(emulator.port, config)
        self.emulator, self.at, self.servo_id, self.sent = emulator, at, servo_id, 0

    def send_goals(self, goals, read_positions=False):
        self.sent += bool(read_positions)
        if self.sent == self.at:
            self.emulator.trip_watchdog(self.servo_id)
        return super().send_goals(goals, read_positions)


def test_a_tripped_watchdog_is_named_as_the_cause_not_tracking(files):
    motion_path, config = files
    with emulated_bus(config) as emulator:
        bus = TrippingBus(emulator, config, at=40, servo_id=2)
        result = play(motion_path, config, bus, PlaybackOptions(quiet=True, out=lambda m: None))
        cleared = [emulator.register(i, "bus_watchdog") for i in (1, 2, 3, 4)]
    assert result.stop_reason is StopReason.WATCHDOG and int(result.exit_code) == 4, result.detail
    assert "bus watchdog tripped on l_sho_pitch" in result.detail and "tracking" not in result.detail
    assert result.stop.ok and cleared == [0, 0, 0, 0]  # the hold policy cleared it and re-sent the pose
    assert load_playlog(result.log_path)["stop_reason"] == "watchdog"


def test_the_watchdog_is_armed_only_as_streaming_begins(files):
    """A slow setup (retries under loss, a long confirmation) cannot trip it: it is off until then."""
    motion_path, config = files
    seen = {}

    def confirm(soft_start_s: float) -> bool:
        seen["at confirm"] = [emulator.register(i, "bus_watchdog") for i in (1, 2, 3, 4)]
        return True

    with emulated_bus(config) as emulator:
        result = play(motion_path, config, DynamixelBus(emulator.port, config),
                      PlaybackOptions(quiet=True, confirm=confirm, hold_last_s=0.0, out=lambda m: None))  # fmt: skip
    assert result.completed, result.detail
    assert seen["at confirm"] == [0, 0, 0, 0]


def test_the_summary_counts_the_packets_lost_under_injected_loss(files):
    motion_path, config = files
    with emulated_bus(config) as emulator:
        emulator.inject(drop=0.05, seed=2)
        bus = DynamixelBus(emulator.port, config)
        result = play(
            motion_path, config, bus, PlaybackOptions(quiet=True, hold_last_s=0.0, out=lambda m: None)
        )
        dropped = emulator.fault_counts()["drop"]
    s = result.summary
    assert result.completed, result.detail
    # the host sees a lost reply (a retry) but not a lost Sync Write, which has none
    assert 0 < s.bus_retries <= s.lost_packets <= dropped
    text = s.format()
    assert f"comm errors {s.lost_packets} packets lost or corrupt ({s.bus_retries} retried" in text, text
    assert f"{s.skipped_slots} skipped" in text
    assert load_playlog(result.log_path)["meta"]["summary"]["lost_packets"] == s.lost_packets


def test_a_port_that_dies_during_the_soft_start_is_comm_loss_with_the_log(files):
    motion_path, config = files
    with emulated_bus(config) as emulator:
        bus = DyingBus(emulator, config, at=20, in_soft_start=True)
        result = play(
            motion_path, config, bus, PlaybackOptions(quiet=True, on_stop="relax", out=lambda m: None)
        )
    assert result.stop_reason is StopReason.COMM_LOSS and int(result.exit_code) == 4, result.detail
    assert result.detail.startswith("soft start: port") and result.stop.port_lost
    log = load_playlog(result.log_path)
    # the goal write before torque on was the first send: the ramp died at its 19th cycle, nothing streamed
    assert log["stop_reason"] == "comm_loss" and log["meta"]["soft_start"]["cycles"] == 19
    assert log["slot"].size == 0


class FreezingBus(DynamixelBus):
    """A real bus whose far end freezes (SIGSTOP: the port stays open, nothing answers) at streaming cycle ``at``."""

    def __init__(self, emulator, config, at: int) -> None:
        super().__init__(emulator.port, config)
        self.emulator, self.at, self.sent = emulator, at, 0

    def send_goals(self, goals, read_positions=False):
        self.sent += bool(read_positions)
        if self.sent == self.at:
            os.kill(self.emulator._process.pid, signal.SIGSTOP)
        return super().send_goals(goals, read_positions)


def test_a_bus_that_goes_silent_mid_motion_is_exit_4_with_the_policy_tried_and_the_log(files):
    motion_path, config = files
    with emulated_bus(config) as emulator:
        bus = FreezingBus(emulator, config, at=50)
        try:
            result = play(
                motion_path, config, bus, PlaybackOptions(quiet=True, on_stop="relax", out=lambda m: None)
            )
        finally:
            os.kill(emulator._process.pid, signal.SIGCONT)
    # the retries of the silent reads outlast the bus watchdog, or 5 cycles fail: both are exit 4
    assert result.stop_reason in (StopReason.WATCHDOG, StopReason.COMM_LOSS), result.detail
    assert int(result.exit_code) == 4 and not result.stop.ok and not result.stop.port_lost
    assert "no status packet" in result.stop.detail
    log = load_playlog(result.log_path)
    assert log["stop_reason"] == result.stop_reason.value and log["meta"]["stop_policy"] == "relax"
