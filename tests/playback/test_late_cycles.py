"""A cycle that starts late sends its goals without the position read, so that it ends in time
(keyrobot.playback.streamer); never two in a row, never after a failed cycle, and a cycle that only wrote goals
does not count as having communicated."""

from __future__ import annotations

import numpy as np
import pytest

from keyrobot.errors import CommError
from keyrobot.motion import load_motion
from keyrobot.playback import StopReason, play
from keyrobot.playback.telemetry import load_playlog
from keyrobot.robot_config import load_robot_config
from tests.playback.fakes import InMemoryFakeBus, VirtualTime, make_played_files
from tests.playback.fakes import quiet_options as options


@pytest.fixture
def setup(tmp_path):
    motion_path, config_path = make_played_files(tmp_path, duration=0.6, start_pose="first")
    config = load_robot_config(config_path)
    return motion_path, config, InMemoryFakeBus(config, start=load_motion(motion_path).joint_positions[0])


def _stalls(bus: InMemoryFakeBus, clock: VirtualTime, writes: set[int], seconds: float) -> None:
    """The goal writes numbered in ``writes`` take ``seconds`` (the bus or the host stalled)."""
    bus.on_write = lambda n: clock.sleep(seconds) if n in writes else None


def test_a_late_cycle_leaves_its_read_out_and_the_next_one_reads(setup):
    motion_path, config, bus = setup
    clock = VirtualTime()
    first = 80  # well into the stream (the soft start writes come first)
    _stalls(bus, clock, {first, first + 1}, 0.012)  # two writes of 12 ms each at 125 Hz (8 ms)
    result = play(motion_path, config, bus, options(time_source=clock.source))
    assert result.completed
    log = load_playlog(result.log_path)
    measured = np.isfinite(log["measured"][:, 0])
    s = result.summary
    assert s.overruns >= 2 and s.shed_reads >= 1
    rows = np.flatnonzero(~measured)
    # the rows left unread: the health read's (row 0) and the shed ones, never two neighbours after row 0
    shed = rows[rows > 0]
    assert len(shed) == s.shed_reads and np.all(np.diff(shed) > 1), shed


def test_a_failing_read_is_never_hidden_by_shed_or_write_only_cycles(setup):
    """Reads every 2nd cycle and a servo gone from the bus: the cycles that only write goals do not reset the
    run of failed reads, so the stream stops on the communication loss."""
    motion_path, config, bus = setup

    def gone(n: int) -> None:
        if n > 30:
            raise CommError("no status packet from servo 3")

    bus.on_read = gone
    result = play(motion_path, config, bus, options(read_every=2))
    assert result.stop_reason is StopReason.COMM_LOSS and result.exit_code == 4, result.detail
    assert "5 consecutive cycles failed" in result.detail
