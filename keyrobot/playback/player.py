"""``play()``: gate, start, stream, stop policy, telemetry — the library entry point.

The order of a run: the gate (a passing dry-run report bound to this motion and robot
config), open the bus, verify the servos, configure them, read the present pose, plan
the soft start, ask for confirmation, torque on, arm the watchdog, ramp to the first
frame, stream, hold the last frame, and on every way out the stop policy and the log.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from keyrobot.errors import GateRefusedError, InputError
from keyrobot.playback.bus_protocol import ServoBus
from keyrobot.playback.clock import DEFAULT_SPIN_NS, REAL_TIME, DeadlineClock, TimeSource
from keyrobot.playback.exit_codes import ExitCode, StopReason
from keyrobot.playback.gate import GateDecision, check_gate
from keyrobot.playback.limits import HOLD_LAST_RANGE_S, RATE_RANGE_HZ
from keyrobot.playback.monitor import (
    DEFAULT_MAX_COMM_FAILURES,
    DEFAULT_MAX_TEMPERATURE_C,
    DEFAULT_MAX_TRACKING_ERROR,
    Monitor,
    MonitorLimits,
    Verdict,
)
from keyrobot.playback.progress import ProgressLine
from keyrobot.playback.ramp import plan_ramp, stream_ramp
from keyrobot.playback.safe_stop import POLICIES, StopOutcome, execute_stop
from keyrobot.playback.signals import StopFlag, stop_on_signals
from keyrobot.playback.streamer import LoopSettings, Streamer, signal_verdict
from keyrobot.playback.telemetry import Telemetry, TelemetrySummary
from keyrobot.playback.trajectory import build_command_stream
from keyrobot.realtime import realtime_scheduling, short_collector_pauses

DEFAULT_RATE_HZ = 125.0


@dataclass
class PlaybackOptions:
    """Settings of one run. ``None`` thresholds take the config's ``[playback]`` value, else the default.

    Attributes:
        rate_hz: command rate [Hz].
        read_every: read present positions every N cycles.
        health_every_s: read hardware error / temperature / voltage every this many seconds.
        max_comm_failures: consecutive failed cycles before a comm-loss stop.
        max_tracking_error: [rad]; max_temperature_c: [deg C].
        on_stop: ``hold`` or ``relax``.
        hold_last_s: how long the last frame is streamed before the policy [s].
        log_path: telemetry file; None = ``<motion stem>.playlog.npz`` (no file for an in-memory motion).
        confirm: called with the soft-start duration [s] before torque goes on; False cancels.
        gate: a decision from :func:`check_gate`; None = run the gate here (needs a motion path).
        report_path, min_robust_pass_rate: passed to the gate.
        skip_safety_check_i_accept_the_risk: play without a report (the caller warns loudly).
        quiet: no progress line; progress_stream: where it goes (stderr).
        install_signal_handlers: route SIGINT/SIGTERM to a clean stop (main thread only).
        spin_ns: busy-wait window before each deadline [ns].
        time_source: the clock the deadlines run on (real time; the fake bus's tests pass a virtual one).
        realtime: stream (soft start and motion) at SCHED_FIFO priority (``keyrobot.realtime``);
            when the system does not allow it, a warning and normal priority. The playlog's meta says which.
        out: where messages go (a function of one string).
    """

    rate_hz: float | None = None
    read_every: int = 1
    health_every_s: float = 1.0
    max_comm_failures: int | None = None
    max_tracking_error: float | None = None
    max_temperature_c: float | None = None
    on_stop: str | None = None
    hold_last_s: float = 0.25
    log_path: str | Path | None = None
    confirm: Callable[[float], bool] | None = None
    gate: GateDecision | None = None
    report_path: str | Path | None = None
    min_robust_pass_rate: float | None = None
    skip_safety_check_i_accept_the_risk: bool = False
    quiet: bool = False
    progress_stream: TextIO | None = None
    install_signal_handlers: bool = True
    spin_ns: int = DEFAULT_SPIN_NS
    time_source: TimeSource = REAL_TIME
    realtime: bool = False
    out: Callable[[str], None] = field(default=lambda message: print(message, file=sys.stderr))


@dataclass(frozen=True)
class PlaybackResult:
    """How a run ended: reason, exit code, explanation, figures, the stop policy's outcome, the log."""

    stop_reason: StopReason
    exit_code: ExitCode
    detail: str
    summary: TelemetrySummary
    stop: StopOutcome
    soft_start_s: float
    log_path: Path | None
    gate: GateDecision | None

    @property
    def completed(self) -> bool:
        """True when the whole motion was played."""
        return self.stop_reason is StopReason.COMPLETED


def _setting(explicit: Any, section: dict[str, Any], key: str, default: Any) -> Any:
    return explicit if explicit is not None else section.get(key, default)


# the numbers of a robot config's [playback] table: (low, high, low end excluded, integer)
_SECTION_RANGES: dict[str, tuple[float, float, bool, bool]] = {
    "rate_hz": (*RATE_RANGE_HZ, False, False),
    "max_comm_failures": (1, 1000, False, True),
    "max_tracking_error": (0.0, math.pi, True, False),
    "max_temperature_c": (0.0, 100.0, True, False),
}


def check_playback_section(section: dict[str, Any], source: Any) -> None:
    """Refuse a ``[playback]`` value of the wrong type or outside its range, naming file, key and range."""
    for key, (low, high, open_low, integer) in _SECTION_RANGES.items():
        if key not in section:
            continue
        value = section[key]
        number = isinstance(value, int | float) and not isinstance(value, bool)
        inside = (
            number and math.isfinite(value) and (value > low if open_low else value >= low) and value <= high
        )
        if not inside or (integer and not isinstance(value, int)):
            allowed = f"{'> ' if open_low else ''}{low:g}..{high:g}" + (" (an integer)" if integer else "")
            raise InputError(f"robot config {source}: key 'playback.{key}' is {value!r}, allowed: {allowed}")
    if "on_stop" in section and section["on_stop"] not in POLICIES:
        raise InputError(
            f"robot config {source}: key 'playback.on_stop' is {section['on_stop']!r}, allowed: "
            + ", ".join(POLICIES)
        )


def _check_options(options: PlaybackOptions) -> None:
    """Refuse option values outside their ranges (``InputError``, exit 2), naming the option."""
    if options.read_every < 1:
        raise InputError(f"read_every (--read-every) is {options.read_every}, allowed: an integer >= 1")
    low, high = HOLD_LAST_RANGE_S
    if not low <= options.hold_last_s <= high:
        raise InputError(f"hold_last_s (--hold-last) is {options.hold_last_s}, allowed: {low:g}..{high:g} s")
    if not (options.health_every_s > 0 and math.isfinite(options.health_every_s)):
        raise InputError(f"health_every_s is {options.health_every_s}, allowed: a finite time > 0 s")
    low, high = RATE_RANGE_HZ
    if options.rate_hz is not None and not low <= options.rate_hz <= high:
        raise InputError(f"rate_hz (--rate) is {options.rate_hz}, allowed: {low:g}..{high:g} Hz")
    for name in ("max_comm_failures", "max_tracking_error", "max_temperature_c"):
        value = getattr(options, name)
        if value is not None and not (value > 0 and math.isfinite(value)):
            raise InputError(f"{name} is {value}, allowed: a finite value > 0")


def _check_rate(rate_hz: float, watchdog_ms: int) -> None:
    """The rate (also a config's ``[playback] rate_hz``) in range, and fast enough for the watchdog."""
    low, high = RATE_RANGE_HZ
    if not low <= rate_hz <= high:
        raise InputError(f"rate_hz (--rate) is {rate_hz:g}, allowed: {low:g}..{high:g} Hz")
    if watchdog_ms and 1e3 / rate_hz > watchdog_ms / 2:
        raise InputError(
            f"rate_hz (--rate) is {rate_hz:g} Hz: a period longer than half the {watchdog_ms} ms bus "
            f"watchdog ([bus] watchdog_ms) would trip it; allowed: >= {2e3 / watchdog_ms:g} Hz"
        )


def _resolve(motion: Any, robot_config: Any) -> tuple[Any, Path | None, Any]:
    from keyrobot.motion import load_motion
    from keyrobot.robot_config import load_robot_config

    motion_path = None
    if isinstance(motion, str | Path):
        motion_path = Path(motion)
        motion = load_motion(motion_path)
    if isinstance(robot_config, str | Path):
        robot_config = load_robot_config(robot_config)
    return motion, motion_path, robot_config


def _gate(
    motion_path: Path | None, robot_config: Any, options: PlaybackOptions, rate_hz: float
) -> GateDecision | None:
    if options.gate is not None:
        return options.gate
    if options.skip_safety_check_i_accept_the_risk:
        return None
    if motion_path is None:
        raise GateRefusedError(
            "play() got an in-memory motion and no gate decision: pass the motion's path, or "
            "options.gate=check_gate(motion_path, robot_config.path)"
        )
    return check_gate(
        motion_path, robot_config, options.report_path, options.min_robust_pass_rate, rate_hz=rate_hz
    )


def play(
    motion: Any, robot_config: Any, bus: ServoBus, options: PlaybackOptions | None = None
) -> PlaybackResult:
    """Play a robot motion on a servo bus, at a fixed rate, behind the safety gate.

    Args:
        motion: a ``Motion`` or the path of a robot motion ``.npz``.
        robot_config: a ``RobotConfig``, a path or a shipped name.
        bus: a ``DynamixelBus`` or any :class:`ServoBus`. A closed bus is opened and closed by play();
            an open one (``is_open``) is left open for the caller.
        options: :class:`PlaybackOptions`.

    Returns:
        A :class:`PlaybackResult`; stops from the monitor or a signal are results, not exceptions.

    Raises:
        GateRefusedError: no passing report bound to the motion (exit 3).
        ServoMismatchError: the servos on the bus are not the configured ones (exit 3).
        CommError: the bus failed before streaming started (exit 4).
        InputError: bad motion/options, or the confirmation was declined (exit 2).
    """
    options = options or PlaybackOptions()
    _check_options(options)
    motion, motion_path, robot_config = _resolve(motion, robot_config)
    section = robot_config.section("playback") if hasattr(robot_config, "section") else {}
    check_playback_section(section, getattr(robot_config, "path", "(in memory)"))
    rate_hz = float(_setting(options.rate_hz, section, "rate_hz", DEFAULT_RATE_HZ))
    on_stop = str(_setting(options.on_stop, section, "on_stop", "hold"))
    if on_stop not in POLICIES:
        raise InputError(f"unknown --on-stop policy '{on_stop}': choose one of {', '.join(POLICIES)}")
    limits = MonitorLimits(
        int(_setting(options.max_comm_failures, section, "max_comm_failures", DEFAULT_MAX_COMM_FAILURES)),
        float(
            _setting(options.max_tracking_error, section, "max_tracking_error", DEFAULT_MAX_TRACKING_ERROR)
        ),
        float(_setting(options.max_temperature_c, section, "max_temperature_c", DEFAULT_MAX_TEMPERATURE_C)),
    )
    watchdog_ms = int(getattr(robot_config.bus, "watchdog_ms", 0) or 0)
    _check_rate(rate_hz, watchdog_ms)
    gate = _gate(motion_path, robot_config, options, rate_hz)
    if gate is not None and gate.rate_hz is not None and abs(gate.rate_hz - rate_hz) > 1e-9:
        raise GateRefusedError(
            f"the gate passed a report for {gate.rate_hz:g} Hz, play streams at {rate_hz:g} Hz"
        )
    commands = build_command_stream(motion, robot_config, rate_hz)
    settings = LoopSettings(
        options.read_every,
        max(1, round(options.health_every_s * rate_hz)),
        options.hold_last_s,
        watchdog_ms / 1e3,
    )
    log_path = Path(options.log_path) if options.log_path is not None else None
    if log_path is None and motion_path is not None:
        log_path = motion_path.with_name(f"{motion_path.stem}.playlog.npz")
    names = tuple(robot_config.joint_names)
    hold_slots = round(settings.hold_last_s * rate_hz)
    telemetry = Telemetry(names, commands.n + hold_slots + 1, rate_hz)
    telemetry.extra.update(
        motion=str(motion_path) if motion_path else None,
        robot_config=str(robot_config.path),
        gate="skipped" if gate is None or gate.skipped else str(gate.report_path),
        gate_record=gate.record() if gate is not None else None,
        on_stop=on_stop,
        limits={
            "max_comm_failures": limits.max_comm_failures,
            "max_tracking_error": limits.max_tracking_error,
            "max_temperature_c": limits.max_temperature_c,
        },
    )
    say = options.out
    opened_here = not getattr(bus, "is_open", False)
    if opened_here:
        bus.open()
    torque_was_on = False
    try:
        bus.verify()
        bus.configure()
        present = np.asarray(bus.read_present_positions(), float)
        if gate is not None:
            gate.check_start_pose(present, names)  # the soft start from here is the one simulated
        ramp = plan_ramp(present, commands.first, robot_config, rate_hz)
        outside = (present < robot_config.lower - 0.05) | (present > robot_config.upper + 0.05)
        if np.any(outside):
            joints = ", ".join(n for n, o in zip(names, outside, strict=True) if o)
            say(f"warning: present pose outside the configured limits at {joints}; the start clamps it")
        say(
            f"soft start: {ramp.duration_s:.2f} s to the first frame, then {commands.duration_s:.2f} s of "
            f"motion at {rate_hz:g} Hz ({commands.n} frames), on stop: {on_stop}"
        )
        if options.confirm is not None and not options.confirm(ramp.duration_s):
            raise InputError("playback cancelled at the confirmation prompt; nothing moved")
        flag = StopFlag()
        with stop_on_signals(flag, options.install_signal_handlers), short_collector_pauses():
            bus.write_goal_positions(np.clip(present, robot_config.lower, robot_config.upper))
            bus.set_torque(True)
            torque_was_on = True
            if watchdog_ms:
                bus.set_watchdog(watchdog_ms)
            # SCHED_FIFO for the stream alone (soft start and motion: select-based reads): the register writes
            # around it busy-wait for their replies in the SDK and, at that priority, starve what delivers them
            with realtime_scheduling(options.realtime) as why_not:
                telemetry.extra["realtime"] = why_not is None
                if options.realtime and why_not is not None:
                    say(f"warning: --realtime: {why_not}; streaming at normal priority")
                verdict, last = _run(
                    bus, commands, ramp, robot_config, limits, telemetry, settings, flag, options
                )
            stop = execute_stop(
                on_stop, bus, last, robot_config, commands.first, rate_hz, options.spin_ns, options.time_source
            )
            verdict = _worst(verdict, stop)
    except BaseException as error:
        # An unexpected error (a driver bug, a bad value): still run the policy and keep the log.
        if torque_was_on and not telemetry.stop_reason:
            telemetry.stop_reason = "error"
            telemetry.stop_detail = f"{type(error).__name__}: {error}"
            last = _last_commanded(telemetry, commands.first)
            outcome = execute_stop(
                on_stop, bus, last, robot_config, commands.first, rate_hz, options.spin_ns, options.time_source
            )
            telemetry.stop_policy, telemetry.stop_outcome = outcome.policy, outcome.detail
            _count_bus_errors(telemetry, bus)
            _save(telemetry, log_path, say)
        _close(bus, opened_here, torque_off=not torque_was_on or on_stop == "relax", say=say)
        raise
    _count_bus_errors(telemetry, bus)
    telemetry.stop_reason = verdict.reason.value
    telemetry.stop_detail = verdict.detail
    telemetry.stop_policy = stop.policy
    telemetry.stop_outcome = stop.detail
    saved = _save(telemetry, log_path, say)
    _close(bus, opened_here, torque_off=stop.policy == "relax", say=say)
    summary = telemetry.summary()
    return PlaybackResult(
        verdict.reason, verdict.reason.exit_code, verdict.detail, summary, stop, ramp.duration_s, saved, gate
    )


def _run(
    bus: ServoBus,
    commands: Any,
    ramp: Any,
    robot_config: Any,
    limits: MonitorLimits,
    telemetry: Telemetry,
    settings: LoopSettings,
    flag: StopFlag,
    options: PlaybackOptions,
) -> tuple[Verdict, np.ndarray]:
    """Soft start, then the stream; returns the verdict and the last commanded pose."""
    ramp_outcome = stream_ramp(
        bus, ramp, options.spin_ns, should_stop=lambda: bool(flag), time_source=options.time_source
    )
    telemetry.extra["soft_start"] = {
        "duration_s": ramp.duration_s,
        "cycles": ramp_outcome.cycles,
        "comm_errors": ramp_outcome.comm_errors,
    }
    if ramp_outcome.port_lost is not None:
        return Verdict(StopReason.COMM_LOSS, f"soft start: {ramp_outcome.port_lost}"), ramp_outcome.last_goal
    if ramp_outcome.interrupted:
        return signal_verdict(flag), ramp_outcome.last_goal
    progress = ProgressLine(options.progress_stream, enabled=not options.quiet)
    streamer = Streamer(
        bus,
        commands,
        DeadlineClock(
            commands.rate_hz, options.spin_ns, clock=options.time_source.now_ns, sleep=options.time_source.sleep
        ),
        Monitor(limits, tuple(robot_config.joint_names)),
        telemetry,
        settings,
        flag,
        progress,
    )
    try:
        verdict = streamer.run()
    finally:
        progress.finish()
    return verdict, streamer.last_commanded


def _count_bus_errors(telemetry: Telemetry, bus: ServoBus) -> None:
    """Copy the bus's counters since open (setup, soft start, stream and stop) into the telemetry:
    retried transactions, and every transaction that went unanswered or corrupt (retried or failed)."""
    stats = getattr(bus, "stats", None)
    retries, failures = int(getattr(stats, "retries", 0)), int(getattr(stats, "failures", 0))
    telemetry.bus_retries = retries
    telemetry.lost_packets = retries + failures


def _worst(verdict: Verdict, stop: StopOutcome) -> Verdict:
    """A stop whose policy could not reach the servos because the port failed is a communication loss,
    whatever ended the stream (a signal, a tracking error): the robot is not in the policy's state."""
    if not stop.port_lost or verdict.reason is StopReason.COMM_LOSS:
        return verdict
    return Verdict(
        StopReason.COMM_LOSS,
        f"{verdict.detail}; then the port failed, so the {stop.policy} policy did not reach the servos: "
        f"{stop.port_lost}",
    )


def _last_commanded(telemetry: Telemetry, fallback: np.ndarray) -> np.ndarray:
    """The last fully commanded row of the log, else ``fallback``."""
    rows = telemetry.commanded[: telemetry.count]
    finite = np.flatnonzero(np.isfinite(rows).all(axis=1))
    return rows[finite[-1]] if finite.size else fallback


def _save(telemetry: Telemetry, path: Path | None, say: Callable[[str], None]) -> Path | None:
    if path is None:
        return None
    try:
        return telemetry.save(path)
    except OSError as error:
        say(f"warning: could not write the telemetry log {path}: {error}")
        return None


def _close(bus: ServoBus, opened_here: bool, torque_off: bool, say: Callable[[str], None]) -> None:
    """Close a bus play() opened; a caller's open bus stays open (torque switched off if asked)."""
    try:
        if opened_here:
            bus.close(torque_off=torque_off)
        elif torque_off:
            bus.set_torque(False)
    except Exception as error:  # closing must not hide the real outcome
        say(f"warning: closing the bus failed: {error}")
