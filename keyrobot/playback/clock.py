"""Absolute-deadline scheduler on a monotonic clock.

Slot ``i`` of a stream is due at ``origin + i * period``; deadlines never drift because
they are computed from the origin, not from the previous wake-up (``sleep(period -
elapsed)`` loops drift). The wait sleeps until ``spin`` before the deadline and then
busy-waits, so the wake-up error is the clock read cost, not the OS sleep granularity.
The spin window adapts: it tracks how late ``time.sleep`` wakes (a high percentile of the
last 128 sleeps, plus a margin), so an idle machine spins little and a loaded one more.
On an overrun (the next deadline is already past) the time axis is kept: the scheduler
skips to the latest slot that is due and reports how many slots it skipped, instead of
slowing the motion down or re-basing the origin.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

NS_PER_S = 1_000_000_000
DEFAULT_SPIN_NS = 1_000_000  # the starting window: about the p99 oversleep of time.sleep measured here
MIN_SPIN_NS = 300_000
MAX_SPIN_NS = 2_000_000
_OVERSLEEP_WINDOW = 128
_OVERSLEEP_PERCENTILE = 98.0
_SPIN_MARGIN_NS = 100_000


class TimeSource(NamedTuple):
    """What deadlines run on: a monotonic clock [ns] and a sleep [s]. Real time on a bus; a test of the
    in-memory fake bus passes a virtual one, so a play takes no wall time (the emulated bus keeps real time)."""

    now_ns: Callable[[], int] = time.perf_counter_ns
    sleep: Callable[[float], None] = time.sleep


REAL_TIME = TimeSource()


@dataclass(slots=True)
class Slot:
    """One scheduled cycle: its index on the time axis, deadline and wake-up time [ns]."""

    index: int
    deadline_ns: int
    woke_ns: int
    skipped: int  # slots skipped just before this one (0 when on time)
    late: bool  # the deadline had already passed when the previous cycle finished


class DeadlineClock:
    """Fixed-rate deadlines from a monotonic nanosecond clock.

    Args:
        rate_hz: cycles per second (> 0).
        spin_ns: how long before a deadline to stop sleeping and spin [ns] (the starting value
            when ``adaptive``).
        adaptive: re-fit the spin window every 128 sleeps to the 98th percentile of the measured
            oversleep plus 0.1 ms, within 0.3..2 ms.
        clock: monotonic clock in ns (``time.perf_counter_ns``); injectable for tests.
        sleep: sleep function in seconds; injectable for tests.
    """

    def __init__(
        self,
        rate_hz: float,
        spin_ns: int = DEFAULT_SPIN_NS,
        clock: Callable[[], int] = time.perf_counter_ns,
        sleep: Callable[[float], None] = time.sleep,
        adaptive: bool = True,
    ) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate must be > 0 Hz, got {rate_hz}")
        self.rate_hz = float(rate_hz)
        self.period_ns = NS_PER_S / self.rate_hz
        self.spin_ns = int(spin_ns)
        self.adaptive = adaptive
        self._oversleep = np.zeros(_OVERSLEEP_WINDOW, np.int64)
        self._sleeps = 0
        self.clock = clock
        self._sleep = sleep
        self.origin_ns: int | None = None
        self._last_index = -1

    def now_ns(self) -> int:
        """The monotonic clock [ns]."""
        return self.clock()

    def start(self, origin_ns: int | None = None) -> None:
        """Set slot 0's deadline (default: one spin window from now) and reset the slot counter."""
        self.origin_ns = self.clock() + self.spin_ns if origin_ns is None else int(origin_ns)
        self._last_index = -1

    def deadline_ns(self, index: int) -> int:
        """Deadline of slot ``index`` [ns]."""
        if self.origin_ns is None:
            raise RuntimeError("DeadlineClock.start() must be called before deadlines are asked for")
        return self.origin_ns + round(index * self.period_ns)

    def wait_until(self, deadline_ns: int) -> int:
        """Sleep, then spin, until ``deadline_ns``; returns the wake-up time [ns]."""
        now = self.clock()
        remaining = deadline_ns - now - self.spin_ns
        if remaining > 0:
            self._sleep(remaining / NS_PER_S)
            woke = self.clock()
            if self.adaptive:
                self._learn(woke - (now + remaining))
            now = woke
        while now < deadline_ns:
            now = self.clock()
        return now

    def _learn(self, oversleep_ns: int) -> None:
        self._oversleep[self._sleeps % _OVERSLEEP_WINDOW] = oversleep_ns
        self._sleeps += 1
        if self._sleeps % _OVERSLEEP_WINDOW == 0:
            fitted = np.percentile(self._oversleep, _OVERSLEEP_PERCENTILE) + _SPIN_MARGIN_NS
            self.spin_ns = int(min(max(fitted, MIN_SPIN_NS), MAX_SPIN_NS))

    def next_slot(self) -> Slot:
        """Wait for the next slot, or skip ahead to the latest due slot after an overrun."""
        index = self._last_index + 1
        deadline = self.deadline_ns(index)
        now = self.clock()
        if now < deadline:
            woke = self.wait_until(deadline)
            self._last_index = index
            return Slot(index, deadline, woke, 0, False)
        origin = self.origin_ns
        assert origin is not None  # deadline_ns() above raised otherwise
        due = int((now - origin) // self.period_ns)  # latest slot whose deadline has passed
        due = max(due, index)
        self._last_index = due
        return Slot(due, self.deadline_ns(due), now, due - index, True)

    def skip_to(self, index: int) -> None:
        """Make ``index`` the next slot :meth:`next_slot` returns (used to end a stream early)."""
        self._last_index = index - 1
