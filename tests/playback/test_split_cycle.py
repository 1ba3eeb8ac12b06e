"""The loop on a bus with split transactions: the next goals are prepared while the bus carries
this cycle's packets, and each read is checked before the next goals are sent."""

from __future__ import annotations

import numpy as np
import pytest

from keyrobot.motion import load_motion
from keyrobot.playback import StopReason, play
from keyrobot.playback.streamer import BusCycle
from keyrobot.robot_config import load_robot_config
from tests.playback.fakes import InMemoryFakeBus, SplitFakeBus, make_played_files
from tests.playback.fakes import quiet_options as options


@pytest.fixture
def setup(tmp_path):
    motion_path, config_path = make_played_files(tmp_path, duration=0.6, start_pose="first")
    config = load_robot_config(config_path)
    first = load_motion(motion_path).joint_positions[0]
    return motion_path, config, first


def test_the_loop_splits_only_where_the_bus_can(setup):
    _, config, first = setup
    assert BusCycle(SplitFakeBus(config, start=first)).split
    assert not BusCycle(InMemoryFakeBus(config, start=first)).split


def test_a_split_play_completes_and_prepares_between_send_and_collect(setup):
    motion_path, config, first = setup
    bus = SplitFakeBus(config, start=first)
    result = play(motion_path, config, bus, options())
    assert result.completed and result.exit_code == 0
    assert np.allclose(bus.goals[-1], load_motion(motion_path).joint_positions[-1])
    calls = bus.calls
    sends = [k for k, c in enumerate(calls) if c.startswith("send")]
    assert len(sends) == result.summary.cycles
    for k, c in enumerate(calls):
        if c == "send+read":  # this cycle's read: the next goals are prepared before it is collected
            assert calls[k + 1 : k + 3] == ["prepare", "collect"] or calls[k + 1 : k + 2] == ["collect"]


def test_a_failed_check_stops_before_the_next_goals_are_sent(setup):
    motion_path, config, first = setup
    bus = SplitFakeBus(config, start=first)
    bus.on_read = lambda i: bus.frozen.__setitem__(1, True) if i == 20 else None
    result = play(motion_path, config, bus, options(max_tracking_error=0.1))
    assert result.stop_reason is StopReason.TRACKING_ERROR
    streamed = [c for c in bus.calls if c != "prepare"]
    assert streamed[-1] == "collect"  # the read that failed the check was the loop's last call
