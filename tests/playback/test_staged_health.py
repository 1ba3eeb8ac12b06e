"""A periodic health read spread over consecutive cycles, one group read each (keyrobot.playback.streamer).

On a bus that splits it (``read_hardware_errors``, ``read_health_after``, as ``DynamixelBus`` does), the
Hardware Error Status, then temperature and voltage, then the bus watchdogs each take one cycle's position
read; a latched hardware error still stops the stream in the cycle that reads it, and an over-temperature in
the next. Two or three group reads in one cycle had overrun the period at the highest rates."""

from __future__ import annotations

import numpy as np
import pytest

from keyrobot.playback import StopReason, play
from keyrobot.playback.telemetry import load_playlog
from keyrobot.robot_config import load_robot_config
from tests.playback.fakes import Health, InMemoryFakeBus, make_played_files
from tests.playback.fakes import quiet_options as options

HEALTH_EVERY_S = 0.08  # 10 cycles at 125 Hz


class StagedFakeBus(InMemoryFakeBus):
    """The fake with the split health read and readable bus watchdogs; ``cycles`` lists, per goal write, the
    reads that followed it."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.cycles: list[list[str]] = []
        self.error_after: int | None = None  # Hardware Error Status reads before servo 2 reports an overload

    def write_goal_positions(self, q: np.ndarray) -> np.ndarray:
        self.cycles.append([])
        return super().write_goal_positions(q)

    def streamed(self, cycles: int) -> list[list[str]]:
        """The stream's ``cycles`` cycles: from the first health read (the soft start reads none; the stop
        policy's writes come after)."""
        first = next(k for k, reads in enumerate(self.cycles) if reads[:1] in (["errors"], ["health"]))
        return self.cycles[first : first + cycles]

    def _note(self, what: str) -> None:
        if self.cycles:
            self.cycles[-1].append(what)

    def read_present_positions(self) -> np.ndarray:
        self._note("positions")
        return super().read_present_positions()

    def read_hardware_errors(self) -> np.ndarray:
        self._note("errors")
        if self.error_after is not None:
            self.error_after -= 1
            if self.error_after < 0:
                self.hardware_error[2] = 32  # overload
        return self.hardware_error.copy()

    def read_health_after(self, hardware_error: np.ndarray) -> Health:
        self._note("temperature")
        return Health(np.asarray(hardware_error), self.temperature_c.copy(), np.full(len(self.present), 12.0))

    def read_health(self) -> Health:
        self._note("health")
        return super().read_health()

    def tripped_watchdogs(self) -> tuple[str, ...]:
        self._note("watchdogs")
        return ()


@pytest.fixture
def setup(tmp_path):
    motion_path, config_path = make_played_files(tmp_path, duration=0.6, start_pose="first")
    config = load_robot_config(config_path)
    from keyrobot.motion import load_motion

    return motion_path, config, StagedFakeBus(config, start=load_motion(motion_path).joint_positions[0])


def test_each_part_of_the_health_read_takes_one_cycle_in_place_of_its_position_read(setup):
    motion_path, config, bus = setup
    result = play(motion_path, config, bus, options(health_every_s=HEALTH_EVERY_S))
    assert result.completed
    streamed = bus.streamed(result.summary.cycles)
    assert all(len(reads) == 1 for reads in streamed[:-1])  # one group read per cycle, never two
    parts = {"errors": 0, "temperature": 1, "watchdogs": 2}
    for row, (reads,) in enumerate(streamed[:-1]):
        assert parts.get(reads, "positions") == (row % 10 if row % 10 < 3 else "positions"), (row, reads)
    log = load_playlog(result.log_path)
    unmeasured = np.flatnonzero(~np.isfinite(log["measured"][:, 0]))
    assert np.array_equal(unmeasured, [r for r in range(len(streamed) - 1) if r % 10 < 3])
    # one record per health read whose second cycle is not the last, which always reads the pose
    last = len(streamed) - 1
    assert len(log["health_time_ns"]) == len([r for r in range(0, last, 10) if r + 1 < last])


def test_a_hardware_error_stops_the_stream_in_the_cycle_that_reads_it(setup):
    motion_path, config, bus = setup
    bus.error_after = 2  # the third health read finds servo 2 overloaded
    result = play(motion_path, config, bus, options(health_every_s=HEALTH_EVERY_S))
    assert result.exit_code == 5 and "overload" in result.detail
    streamed = bus.streamed(result.summary.cycles)
    assert streamed[20] == ["errors", "temperature"]  # the rest of the health record at once, same cycle
    assert result.summary.cycles == 21  # no cycle after it


def test_an_over_temperature_stops_the_stream_in_the_next_cycle(setup):
    motion_path, config, bus = setup
    bus.temperature_c[1] = 95.0
    result = play(motion_path, config, bus, options(health_every_s=HEALTH_EVERY_S))
    assert result.stop_reason is StopReason.OVER_TEMPERATURE
    streamed = bus.streamed(result.summary.cycles)
    assert streamed[:2] == [["errors"], ["temperature"]] and result.summary.cycles == 2


def test_a_frequent_health_read_stays_in_one_cycle_so_the_others_read_positions(setup):
    motion_path, config, bus = setup
    result = play(motion_path, config, bus, options(health_every_s=3 / 125))  # every 3rd cycle
    assert result.completed
    streamed = bus.streamed(result.summary.cycles)
    for row, reads in enumerate(streamed[:-1]):
        assert reads == (["health", "watchdogs"] if row % 3 == 0 else ["positions"]), (row, reads)  # one cycle
