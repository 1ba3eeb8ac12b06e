"""The fixed-rate loop: one sync write of goals per cycle, reads at their own rates, checks.

Per cycle (slot ``i`` due at ``i / rate``): check the stop flag, write goal row ``i``,
every ``read_every`` cycles read present positions (tracking error against the previous
goal), every ``health_every`` cycles read hardware error / temperature / voltage instead (on a bus
that splits the read, one group read per cycle over consecutive cycles: ``_health_stage``). After an
overrun the clock skips to the latest due slot (the time axis is kept). The loop returns
a :class:`~keyrobot.playback.monitor.Verdict`; it never applies the stop policy itself.

On a bus that splits its transactions (``DynamixelBus``: ``prepare_goals``, ``send_goals``,
``collect_positions``) the goals and the position request leave in one port write, and the loop
uses the time the bus needs to carry them (most of a cycle at the highest rates) to log the cycle
and prepare the next cycle's goals; the read is still checked before the next goals are sent.
"""

from __future__ import annotations

import signal
from dataclasses import dataclass
from typing import Any

import numpy as np

from keyrobot.errors import CommError, PortLostError, ServoHardwareError
from keyrobot.playback.bus_protocol import ServoBus
from keyrobot.playback.clock import DeadlineClock
from keyrobot.playback.exit_codes import StopReason
from keyrobot.playback.monitor import Monitor, Verdict
from keyrobot.playback.progress import ProgressLine
from keyrobot.playback.signals import StopFlag
from keyrobot.playback.telemetry import Telemetry
from keyrobot.playback.trajectory import CommandStream

_ALERT_HEALTH_EVERY = 10  # cycles: a status alert bit triggers a health read at most this often
# cycles: a health read this rare or rarer is spread over consecutive cycles (Streamer._health_stage); a more
# frequent one stays in one cycle, so that most cycles still read positions
_STAGED_HEALTH_EVERY = 10


@dataclass(frozen=True)
class LoopSettings:
    """Read cadence in cycles (>= 1), how long to hold the last frame [s] before the policy, and the
    servos' bus watchdog [s] (0 = off): a gap between goal writes longer than it means the servos
    have stopped on their own, and continuing would make them jump, so the stream stops."""

    read_every: int = 1
    health_every: int = 125
    hold_last_s: float = 0.25
    watchdog_s: float = 0.0

    def __post_init__(self) -> None:
        if self.read_every < 1 or self.health_every < 1:
            raise ValueError("read_every and health_every must be >= 1 cycle")


class BusCycle:
    """The loop's view of the bus: goals prepared ahead, sent with the position request, and the
    positions collected later, on a bus that supports it; plain write and read otherwise."""

    def __init__(self, bus: ServoBus) -> None:
        self.bus = bus
        self.split = all(hasattr(bus, n) for n in ("prepare_goals", "send_goals", "collect_positions"))

    def prepare(self, q: np.ndarray) -> Any:
        """Goals ready to send (clamped, checked, encoded where the bus can)."""
        return self.bus.prepare_goals(q) if self.split else q  # type: ignore[attr-defined]

    def send(self, prepared: Any, read: bool) -> np.ndarray:
        """Send goals (and request positions when ``read``); the clamped mask."""
        if self.split:
            return self.bus.send_goals(prepared, read_positions=read)  # type: ignore[attr-defined]
        return self.bus.write_goal_positions(prepared)

    def collect(self) -> np.ndarray:
        """Present positions [rad] (requested by :meth:`send` on a splitting bus)."""
        if self.split:
            return self.bus.collect_positions()  # type: ignore[attr-defined]
        return self.bus.read_present_positions()


def signal_verdict(flag: StopFlag) -> Verdict:
    """The verdict for the signal recorded in ``flag``."""
    if flag.signum == signal.SIGTERM:
        return Verdict(StopReason.SIGTERM, "terminated (SIGTERM)")
    return Verdict(StopReason.SIGINT, "interrupted (Ctrl-C / SIGINT)")


class Streamer:
    """Runs one command stream through a bus, recording telemetry and consulting the monitor."""

    def __init__(
        self,
        bus: ServoBus,
        commands: CommandStream,
        clock: DeadlineClock,
        monitor: Monitor,
        telemetry: Telemetry,
        settings: LoopSettings,
        stop_flag: StopFlag,
        progress: ProgressLine | None = None,
    ) -> None:
        self.bus = bus
        self.cycle = BusCycle(bus)
        self._next: tuple[int, Any] | None = None  # (goal row, goals prepared for it)
        self.commands = commands
        self.clock = clock
        self.monitor = monitor
        self.telemetry = telemetry
        self.settings = settings
        self.stop_flag = stop_flag
        self.progress = progress
        self.last_commanded = commands.first.copy()
        self._watchdog_ns = int(settings.watchdog_s * 1e9)
        self._last_write_ns = 0
        self._health_row = -_ALERT_HEALTH_EVERY
        # a health read spread over cycles (_health_stage): the hardware errors read in its first cycle, and
        # whether its last cycle, the bus watchdogs, is still due
        self._staged_health = settings.health_every >= _STAGED_HEALTH_EVERY and all(
            hasattr(bus, n) for n in ("read_hardware_errors", "read_health_after")
        )
        self._pending_errors: np.ndarray | None = None
        self._watchdog_due = False
        self._shed_last = False  # the last cycle due to read positions left its read out (it started late)
        # the last slot's index: the motion's last frame, then the hold
        self._end_index = commands.n - 1 + round(settings.hold_last_s * commands.rate_hz)

    def run(self) -> Verdict:
        """Stream every slot, then hold the last frame; returns why it ended."""
        end = self._end_index
        self.clock.start()
        while True:
            slot = self.clock.next_slot()
            index = min(slot.index, end)
            verdict = self._cycle(index, slot.deadline_ns, slot.woke_ns, slot.skipped, slot.late)
            if verdict is not None:
                return verdict
            if index >= end:
                return Verdict(StopReason.COMPLETED, "the motion completed; last frame held")

    def _cycle(self, index: int, deadline_ns: int, woke_ns: int, skipped: int, late: bool) -> Verdict | None:
        if self.stop_flag:
            return signal_verdict(self.stop_flag)
        tel = self.telemetry
        gap_ns = woke_ns - self._last_write_ns
        if self._watchdog_ns and self._last_write_ns and gap_ns > self._watchdog_ns:
            return Verdict(
                StopReason.WATCHDOG,
                f"no goal written for {gap_ns / 1e6:.0f} ms, longer than the {self._watchdog_ns / 1e6:.0f} ms bus "
                "watchdog: the servos have stopped on their own (the host stalled, or retries on a silent bus "
                "took that long)",
            )
        row = tel.begin_cycle(index, deadline_ns, woke_ns, skipped, late)
        goal_row = min(index, self.commands.n - 1)
        goal = self.commands.positions[goal_row]
        prepared = self._prepared(goal_row)
        reference = self.last_commanded
        failed: str | None = None
        # A health read (two group reads) takes the place of that cycle's position read, so the
        # cycle stays inside its period on a slow bus. The last cycle always reads the pose, so the
        # log ends on a measured pose.
        final = index >= self._end_index
        stage = self._health_stage(row, final)
        read_due = (row % self.settings.read_every == 0 or final) and not stage
        if read_due and late and not final and not self._shed_last and not self.monitor.consecutive_failures:
            # this cycle starts late (its deadline passed while the last one ran): its goals go without the
            # position read, most of a cycle's wire time, so it ends in time. Every late cycle had waited for its
            # read, and one host or bus stall of 2 ms made the next nine late at 290 Hz on 1 Mbps (0.2 ms of
            # slack each). Never two reads shed in a row (under a lasting overrun every other cycle still reads),
            # nor after a cycle that failed to communicate (its retries made this one late).
            read_due, self._shed_last = False, True
            tel.shed_reads += 1
        elif read_due:
            self._shed_last = False
        try:
            clamped = self.cycle.send(prepared, read_due)
            self._last_write_ns = self.clock.now_ns()
            tel.clamped[row] = bool(np.any(clamped))
            self.last_commanded = goal
        except ServoHardwareError as error:
            return self._hardware(row, error)
        except PortLostError as error:
            return self._port_lost(row, goal, "goal write", error)
        except CommError as error:
            failed = f"goal write: {error}"
        tel.written_ns[row] = self._last_write_ns if failed is None else self.clock.now_ns()
        tel.commanded[row] = goal
        self._prepare(goal_row + 1)  # while the bus carries this cycle's packets
        verdict: Verdict | None = None
        if failed is None and read_due:
            try:
                measured = self.cycle.collect()
                tel.measured[row] = measured
                error_rad, verdict = self.monitor.tracking(measured, reference)
                tel.tracking_error[row] = error_rad
            except ServoHardwareError as error:
                return self._hardware(row, error)
            except PortLostError as error:
                return self._port_lost(row, goal, "position read", error)
            except CommError as error:
                failed = f"position read: {error}"
        alert = bool(getattr(self.bus, "alerts", None)) and row - self._health_row >= _ALERT_HEALTH_EVERY
        confirmed = read_due  # the cycle heard from the servos (a sync write has no reply)
        if failed is None and (stage or verdict is not None or alert):
            # Health is read on its own cadence, and at once when a status packet carried the alert
            # bit or tracking fails: a servo that tripped a hardware error loses torque, and the
            # true cause should be reported.
            try:
                verdict = self._read_health(row, stage if verdict is None and not alert else 0, verdict)
                confirmed = confirmed or stage != 3  # the watchdog check keeps quiet about a failed read
            except ServoHardwareError as error:
                return self._hardware(row, error)
            except PortLostError as error:
                return self._port_lost(row, goal, "health read", error)
            except CommError as error:
                self._pending_errors, self._watchdog_due = None, False
                failed = f"health read: {error}"
        if failed is not None:
            tel.record_comm_error(row, failed)
            verdict = self.monitor.comm_failed(failed) or verdict
        elif confirmed:  # a cycle that only wrote goals neither breaks nor extends a run of failed ones
            self.monitor.comm_ok()
        if verdict is not None and verdict.reason in (StopReason.TRACKING_ERROR, StopReason.COMM_LOSS):
            # a servo whose watchdog tripped stops and refuses goals: it lags (tracking) or, on a
            # lossy bus, it is what the failed cycles did; name the true cause
            verdict = self._watchdog_verdict() or verdict
        if self.progress is not None and self.progress.enabled:
            self._show(index, tel)
        return verdict

    def _health_stage(self, row: int, final: bool) -> int:
        """Which part of the periodic health read this cycle carries in place of its position read (0: none).

        On a bus that splits it (``read_hardware_errors``, ``read_health_after``), with a health read every
        ``_STAGED_HEALTH_EVERY`` cycles or rarer, the parts go on consecutive cycles, one group read each: 1 the
        Hardware Error Status, 2 temperature and voltage, 3 the bus watchdogs when armed. Each such cycle is
        shorter on the wire than one that reads positions; the two or three reads in one cycle overran the period
        at the highest rates, and the cycles after it started late until the slack made it up (at 265 Hz on
        1 Mbps: 12 late cycles in 3 s, all after a health read). Elsewhere every part goes in the first cycle (1)."""
        if final:
            return 0
        phase = row % self.settings.health_every
        if phase == 0:
            return 1
        if phase == 1 and self._pending_errors is not None:
            return 2
        if phase == 2 and self._watchdog_due:
            return 3
        return 0

    def _read_health(self, row: int, stage: int, verdict: Verdict | None) -> Verdict | None:
        """Read this cycle's part of the health (``stage``, :meth:`_health_stage`; 0: the whole health at
        once, after a tracking verdict or a status alert), record it and return the monitor's verdict."""
        bus, staged = self.bus, self._staged_health
        if stage == 3:
            self._watchdog_due = False
            return self._watchdog_verdict()
        if stage == 1 and staged:
            errors = bus.read_hardware_errors()  # type: ignore[attr-defined]
            if not np.any(errors):
                self._pending_errors = errors  # temperature and voltage in the next cycle
                return verdict
            health = bus.read_health_after(errors)  # type: ignore[attr-defined]
        elif stage == 2:
            health = bus.read_health_after(self._pending_errors)  # type: ignore[attr-defined]
        else:
            health = bus.read_health()
        self._pending_errors = None
        self._health_row = row
        self.telemetry.record_health(self.clock.now_ns(), health)
        verdict = self.monitor.health(health) or verdict
        if verdict is None and stage:  # the periodic read: then the bus watchdogs
            watchdogs = self._watchdog_ns and getattr(bus, "tripped_watchdogs", None) is not None
            if stage == 2 and watchdogs:
                self._watchdog_due = True
            else:
                verdict = self._watchdog_verdict()
        return verdict

    def _prepared(self, goal_row: int) -> Any:
        """The goals of ``goal_row``, prepared during the previous cycle when it guessed right."""
        if self._next is None or self._next[0] != goal_row:
            self._prepare(goal_row)
        assert self._next is not None
        return self._next[1]

    def _prepare(self, goal_row: int) -> None:
        goal_row = min(goal_row, self.commands.n - 1)
        if self._next is None or self._next[0] != goal_row:
            self._next = (goal_row, self.cycle.prepare(self.commands.positions[goal_row]))

    def _watchdog_verdict(self) -> Verdict | None:
        """A watchdog verdict when a servo's Bus Watchdog has tripped (on a bus that can tell)."""
        tripped_watchdogs = getattr(self.bus, "tripped_watchdogs", None)
        if tripped_watchdogs is None or not self._watchdog_ns:
            return None
        try:
            tripped = tripped_watchdogs()
        except CommError:
            return None
        if not tripped:
            return None
        return Verdict(
            StopReason.WATCHDOG,
            f"the bus watchdog tripped on {', '.join(tripped)}: no packet reached "
            f"{'it' if len(tripped) == 1 else 'them'} within {self._watchdog_ns / 1e6:.0f} ms, so "
            f"{'it' if len(tripped) == 1 else 'they'} stopped and refused goals (packet loss or a stalled host)",
        )

    def _port_lost(self, row: int, goal: np.ndarray, what: str, error: PortLostError) -> Verdict:
        """The port failed: no retry can help, so the stream stops at once (a communication loss)."""
        tel = self.telemetry
        if not np.isfinite(tel.commanded[row]).all():
            tel.commanded[row] = goal
            tel.written_ns[row] = self.clock.now_ns()
        tel.record_comm_error(row, f"{what}: {error}")
        return Verdict(StopReason.COMM_LOSS, f"{what}: {error}")

    def _hardware(self, row: int, error: Exception) -> Verdict:
        self.telemetry.commanded[row] = self.last_commanded
        return Verdict(StopReason.HARDWARE_ERROR, str(error))

    def _show(self, index: int, tel: Telemetry) -> None:
        assert self.progress is not None
        n = tel.count
        rate = jitter = float("nan")
        if n >= 2:
            span = tel.woke_ns[n - 1] - tel.woke_ns[max(0, n - 64)]
            cycles = min(n, 64) - 1
            rate = cycles * 1e9 / span if span > 0 else float("nan")
            jitter = abs((tel.woke_ns[n - 1] - tel.woke_ns[n - 2]) / 1e6 - 1e3 / self.commands.rate_hz)
        frame = min(index, self.commands.n - 1)
        self.progress.update(
            float(self.commands.times[frame]),
            self.commands.duration_s,
            frame,
            self.commands.n,
            rate,
            jitter,
            tel.comm_errors,
            tel.overruns,
        )
