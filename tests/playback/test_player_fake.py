"""``play()`` against the in-memory fake bus: completion, every stop reason, both policies, the log."""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest

from keyrobot.errors import GateRefusedError, InputError, ServoMismatchError
from keyrobot.motion import load_motion
from keyrobot.playback import StopReason, play
from keyrobot.playback.telemetry import load_playlog
from keyrobot.robot_config import load_robot_config
from tests.playback.fakes import InMemoryFakeBus, VirtualTime, make_played_files, raise_comm
from tests.playback.fakes import quiet_options as options


@pytest.fixture
def setup(tmp_path):
    # 0.6 s of motion (76 slots at 125 Hz), the servos starting at the first frame (0.5 s soft start)
    motion_path, config_path = make_played_files(tmp_path, duration=0.6, start_pose="first")
    config = load_robot_config(config_path)
    first = load_motion(motion_path).joint_positions[0]
    return motion_path, config, InMemoryFakeBus(config, start=first)


def test_full_play_completes_and_holds(setup):
    motion_path, config, bus = setup
    result = play(motion_path, config, bus, options())
    assert result.completed and result.exit_code == 0
    motion = load_motion(motion_path)
    goals = np.array(bus.goals)
    assert np.all(goals >= config.lower) and np.all(goals <= config.upper)
    assert np.allclose(goals[-1], motion.joint_positions[-1])
    s = result.summary  # 1 s at 125 Hz plus the 0.05 s hold; a busy machine may skip a few slots
    assert s.slots == 76 + 6 and s.cycles + s.skipped_slots == s.slots and s.cycles >= 0.95 * s.slots
    assert bus.torque and ("watchdog", 100) in bus.events and bus.watchdog_ms == 0
    assert bus.events[-1] == ("close", False)
    log = load_playlog(result.log_path)
    assert result.log_path.name == "robot_motion.playlog.npz"
    assert log["stop_reason"] == "completed"
    assert log["commanded"].shape == (s.cycles, 4) and np.isfinite(log["measured"][1:]).all()  # row 0: health
    assert log["meta"]["summary"]["cycles"] == s.cycles


def test_the_last_cycle_reads_the_pose_even_on_a_health_slot(setup):
    motion_path, config, bus = setup
    # 82 slots (76 + the 0.05 s hold): a health read every 81 cycles would fall on the last one
    result = play(motion_path, config, bus, options(health_every_s=81 / 125))
    assert result.completed
    log = load_playlog(result.log_path)
    assert np.isfinite(log["measured"][-1]).all(), "the log must end on a measured pose"
    assert len(log["health_time_ns"]) >= 1


def test_the_stream_runs_with_the_heap_frozen_and_thaws_it_after(setup, monkeypatch):
    """Objects alive before the stream are out of the collector's passes while goals are written (a full
    collection of a large process outlasted the bus watchdog), and back in them after."""
    import gc

    motion_path, config, bus = setup
    frozen_during_writes: list[int] = []
    write = bus.write_goal_positions

    def recording_write(goals):
        frozen_during_writes.append(gc.get_freeze_count())
        return write(goals)

    monkeypatch.setattr(bus, "write_goal_positions", recording_write)
    before = gc.get_freeze_count()
    assert play(motion_path, config, bus, options()).completed
    assert min(frozen_during_writes) > before
    assert gc.get_freeze_count() == before


def test_relax_ramps_to_the_first_frame_and_switches_torque_off(setup):
    motion_path, config, bus = setup
    result = play(motion_path, config, bus, options(on_stop="relax"))
    assert result.completed and result.stop.policy == "relax" and not bus.torque
    first = load_motion(motion_path).joint_positions[0]
    assert np.allclose(bus.goals[-1], first)
    steps = np.abs(np.diff(np.array(bus.goals), axis=0)).max(axis=0) * 125
    assert np.all(steps <= config.max_velocity)
    assert bus.events[-1] == ("close", True)


def test_comm_failures_below_the_threshold_are_survived_and_counted(setup):
    motion_path, config, bus = setup
    bus.on_read = lambda i: raise_comm() if i % 10 == 0 and i < 60 else None
    result = play(motion_path, config, bus, options())
    assert result.completed
    assert result.summary.comm_errors == 5


def test_comm_loss_stops_with_exit_4(setup):
    motion_path, config, bus = setup
    bus.on_read = lambda i: raise_comm() if i > 50 else None
    result = play(motion_path, config, bus, options(max_comm_failures=3))
    assert result.stop_reason is StopReason.COMM_LOSS and result.exit_code == 4
    assert "3 consecutive cycles failed" in result.detail and "no status packet" in result.detail
    assert bus.torque  # hold
    assert load_playlog(result.log_path)["stop_reason"] == "comm_loss"


def test_hardware_error_stops_with_exit_5(setup):
    motion_path, config, bus = setup

    def trip(i: int) -> None:
        if i == 40:
            bus.hardware_error[2] = 32

    bus.on_read = trip
    result = play(motion_path, config, bus, options(health_every_s=0.08))
    assert result.stop_reason is StopReason.HARDWARE_ERROR and result.exit_code == 5
    assert "r_el" in result.detail and "overload" in result.detail


def test_stalled_servo_stops_with_tracking_error_exit_6(setup):
    motion_path, config, bus = setup
    bus.on_read = lambda i: bus.frozen.__setitem__(1, True) if i == 20 else None
    result = play(motion_path, config, bus, options(max_tracking_error=0.1))
    assert result.stop_reason is StopReason.TRACKING_ERROR and result.exit_code == 6
    assert "l_sho_pitch" in result.detail


def test_over_temperature_stops_with_exit_7(setup):
    motion_path, config, bus = setup
    bus.temperature_c[0] = 75.0
    result = play(motion_path, config, bus, options())
    assert result.stop_reason is StopReason.OVER_TEMPERATURE and result.exit_code == 7
    assert result.summary.cycles == 1


def test_config_playback_section_sets_the_thresholds(tmp_path):
    motion_path, config_path = make_played_files(
        tmp_path, duration=0.5, playback="max_temperature_c = 30.0\n"
    )
    config = load_robot_config(config_path)
    result = play(motion_path, config, InMemoryFakeBus(config), options())
    assert result.exit_code == 7 and "30 deg C limit" in result.detail


@pytest.mark.parametrize(
    ("signum", "reason", "code"), [(signal.SIGTERM, "sigterm", 143), (signal.SIGINT, "sigint", 130)]
)
def test_signals_stop_through_the_policy(setup, signum, reason, code):
    motion_path, config, bus = setup
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    bus.on_read = lambda i: os.kill(os.getpid(), signum) if i == 30 else None
    result = play(motion_path, config, bus, options(on_stop="relax"))
    assert result.stop_reason.value == reason and result.exit_code == code
    assert not bus.torque
    assert load_playlog(result.log_path)["stop_reason"] == reason
    # the handlers play found are back (SIG_IGN for SIGINT in a shell's background job, else Python's default)
    assert {s: signal.getsignal(s) for s in before} == before


def test_gate_runs_inside_play(setup):
    motion_path, config, bus = setup
    motion_path.with_name("robot_motion.report.json").unlink()
    with pytest.raises(GateRefusedError, match="no dry-run report"):
        play(motion_path, config, bus, options())
    assert not bus.events  # the bus was never opened
    with pytest.raises(GateRefusedError, match="in-memory motion"):
        play(load_motion(motion_path), config, bus, options())
    result = play(motion_path, config, bus, options(skip_safety_check_i_accept_the_risk=True))
    assert result.completed and result.gate is None


def test_servo_mismatch_refuses_before_torque(setup):
    motion_path, config, bus = setup
    bus.mismatch = "servo 3 (r_el) did not answer"
    with pytest.raises(ServoMismatchError, match="r_el"):
        play(motion_path, config, bus, options())
    assert not bus.torque and bus.events[-1] == ("close", True)


def test_declined_confirmation_moves_nothing(setup):
    motion_path, config, bus = setup
    asked = []
    with pytest.raises(InputError, match="cancelled"):
        play(motion_path, config, bus, options(confirm=lambda s: asked.append(s) or False))
    assert asked and asked[0] >= 0.5 and not bus.goals and not bus.torque


def test_overrun_keeps_the_time_axis(setup):
    motion_path, config, bus = setup
    clock = VirtualTime()
    bus.on_read = lambda i: clock.sleep(0.05) if i == 40 else None  # a read that takes 50 ms
    result = play(motion_path, config, bus, options(time_source=clock.source))
    assert result.completed and result.summary.skipped_slots >= 5 and result.summary.overruns >= 1
    assert result.summary.slots == 82


def test_signal_during_the_soft_start_stops_before_the_motion(setup):
    motion_path, config, bus = setup
    bus.on_write = lambda i: os.kill(os.getpid(), signal.SIGTERM) if i == 10 else None
    result = play(motion_path, config, bus, options())
    assert result.exit_code == 143 and result.summary.cycles == 0
    assert load_playlog(result.log_path)["meta"]["soft_start"]["cycles"] < 20


@pytest.mark.parametrize(("policy", "torque"), [("relax", False), ("hold", True)])
def test_an_unexpected_error_mid_stream_still_stops_safely_and_flushes_the_log(setup, policy, torque):
    motion_path, config, bus = setup

    def boom(i: int) -> None:
        if i == 25:
            raise RuntimeError("driver bug")

    bus.on_read = boom
    with pytest.raises(RuntimeError, match="driver bug"):
        play(motion_path, config, bus, options(on_stop=policy))
    log = load_playlog(motion_path.with_name("robot_motion.playlog.npz"))
    assert log["stop_reason"] == "error" and "driver bug" in log["meta"]["stop_detail"]
    assert log["meta"]["stop_policy"] == policy and np.isfinite(log["commanded"]).all()
    assert bus.torque is torque and bus.events[-1] == ("close", not torque)


def test_hardware_error_raised_by_the_bus_is_a_hardware_stop(setup):
    from keyrobot.errors import ServoHardwareError

    motion_path, config, bus = setup

    def trip(i: int) -> None:
        if i == 30:
            raise ServoHardwareError("r_el (id 3): hardware error latched: overload")

    bus.on_read = trip
    result = play(motion_path, config, bus, options())
    assert result.exit_code == 5 and "overload" in result.detail


def test_read_every_n_cycles(setup):
    motion_path, config, bus = setup
    result = play(motion_path, config, bus, options(read_every=4))
    log = load_playlog(result.log_path)
    measured_rows = np.flatnonzero(np.isfinite(log["measured"][:, 0]))
    # every 4th cycle, except cycle 0 where the 1 Hz health read takes the position read's place,
    # and the last cycle, which always reads
    last = log["slot"].size - 1
    expected = np.union1d(np.arange(4, log["slot"].size, 4), [last])
    assert result.completed and np.array_equal(measured_rows, expected)


def test_progress_line_on_a_tty():
    import io

    from keyrobot.playback.progress import ProgressLine

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    stream = Tty()
    line = ProgressLine(stream, interval_s=0.0)
    line.update(1.5, 3.0, 187, 376, 125.0, 0.01, 2, 0)
    line.finish()
    text = stream.getvalue()
    assert text.startswith("\r  t   1.50/3.00 s  frame 188/376   125.0 Hz") and "comm errors 2" in text
    assert text.endswith("\n")
    assert not ProgressLine(io.StringIO()).enabled  # not a TTY: silent


def test_a_stall_longer_than_the_bus_watchdog_stops_the_stream(setup):
    motion_path, config, bus = setup  # the config arms a 100 ms watchdog
    clock = VirtualTime()
    bus.on_read = lambda i: clock.sleep(0.15) if i == 40 else None
    result = play(motion_path, config, bus, options(time_source=clock.source))
    assert result.exit_code == 4 and "longer than the 100 ms bus watchdog" in result.detail


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [("read_every", 0, "read_every"), ("hold_last_s", -1.0, "hold_last_s"), ("rate_hz", 0.0, "rate_hz"),
     ("max_tracking_error", -0.1, "max_tracking_error")],
)  # fmt: skip
def test_bad_options_are_refused_before_the_bus_opens(setup, option, value, message):
    motion_path, config, bus = setup
    with pytest.raises(InputError, match=message):
        play(motion_path, config, bus, options(**{option: value}))
    assert not bus.events


def test_a_bus_the_caller_opened_stays_open(setup):
    motion_path, config, bus = setup
    bus.open()
    result = play(motion_path, config, bus, options(on_stop="relax"))
    assert result.completed and bus.is_open and not bus.torque
    assert ("close", True) not in bus.events and bus.events.count(("open", None)) == 1
