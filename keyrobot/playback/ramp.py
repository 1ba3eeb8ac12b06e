"""Velocity-limited ramps between two poses, streamed on deadlines (soft start, relax).

The ramp itself is ``keyrobot.streaming.soft_start`` (minimum jerk, peak velocity under
the joint limits), the same function the dry-run uses for its start.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from keyrobot.errors import CommError, PortLostError
from keyrobot.playback.bus_protocol import ServoBus
from keyrobot.playback.clock import REAL_TIME, DeadlineClock, TimeSource


@dataclass(frozen=True)
class Ramp:
    """``samples`` (M, J) [rad] at ``rate_hz``, from the start pose to the goal, lasting ``duration_s``."""

    duration_s: float
    samples: np.ndarray
    rate_hz: float


def plan_ramp(start: np.ndarray, goal: np.ndarray, robot_config: Any, rate_hz: float) -> Ramp:
    """A soft-start ramp from ``start`` to ``goal`` (J,) [rad] within the config's velocity limits."""
    from keyrobot import streaming

    start = np.clip(np.asarray(start, float), robot_config.lower, robot_config.upper)
    goal = np.asarray(goal, float)
    result = streaming.soft_start(start, goal, robot_config.max_velocity, rate_hz)
    duration = result.duration
    samples = np.asarray(result.positions, float).reshape(-1, goal.shape[0])
    if samples.shape[0] == 0 or not np.allclose(samples[-1], goal):
        samples = np.vstack([samples, goal])
    return Ramp(float(duration), samples, float(rate_hz))


@dataclass(frozen=True)
class RampOutcome:
    """How a streamed ramp went: cycles written, write failures, whether it was cut short, and the
    port failure that ended it (None while the port works)."""

    cycles: int
    comm_errors: int
    interrupted: bool
    last_goal: np.ndarray
    port_lost: PortLostError | None = None


def stream_ramp(
    bus: ServoBus,
    ramp: Ramp,
    spin_ns: int,
    should_stop: Callable[[], bool] | None = None,
    on_error: Callable[[str], None] | None = None,
    time_source: TimeSource = REAL_TIME,
) -> RampOutcome:
    """Write the ramp's samples at its rate on absolute deadlines (write only, no reads), in order.

    Write failures are counted and skipped (a ramp is best effort when the bus is failing), except a
    failed port: nothing more can be sent, so the ramp ends there; ``should_stop`` is polled once per
    cycle and cuts the ramp short.
    """
    clock = DeadlineClock(ramp.rate_hz, spin_ns=spin_ns, clock=time_source.now_ns, sleep=time_source.sleep)
    clock.start()
    n = ramp.samples.shape[0]
    errors = 0
    cycles = 0
    last = ramp.samples[0]
    while True:
        clock.next_slot()
        # one sample per cycle written: after an overrun the ramp takes longer, it never jumps ahead
        # (a skipped sample would be a step faster than the velocity limit)
        index = min(cycles, n - 1)
        if should_stop is not None and should_stop():
            return RampOutcome(cycles, errors, True, last)
        try:
            bus.write_goal_positions(ramp.samples[index])
            last = ramp.samples[index]
        except PortLostError as error:
            if on_error is not None:
                on_error(str(error))
            return RampOutcome(cycles + 1, errors + 1, True, last, error)
        except CommError as error:
            errors += 1
            if on_error is not None:
                on_error(str(error))
        cycles += 1
        if index == n - 1:
            return RampOutcome(cycles, errors, False, last)
