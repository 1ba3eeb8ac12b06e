"""`keyrobot play`: stream a gated robot motion to Dynamixel servos at a fixed rate.

Only the argument handling, prompts and printing live here; the work is in
:mod:`keyrobot.playback`. The safety stage is imported lazily (``--simulate-first`` only)
so playback runs on a robot's small computer without MuJoCo.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from keyrobot.errors import InputError, KeyrobotError
from keyrobot.playback.exit_codes import EXIT_CODES_EPILOG, ExitCode

SKIP_FLAG = "--skip-safety-check-i-accept-the-risk"
ROBUST_VARIANTS = 8  # robust dry-run variants run by --simulate-first with --min-robust-pass-rate

_BANNER = f"""
!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!
!!  {SKIP_FLAG}: THE SAFETY GATE IS OFF.
!!  This motion has NOT been checked against a passing dry-run report for this
!!  exact file and robot config. It may hit joint limits, collide or fall.
!!  Keep clear of the robot and have the power switch at hand.
!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!
"""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `play` subcommand."""
    parser = subparsers.add_parser(
        "play",
        help="play a dry-run-checked robot motion on Dynamixel servos",
        description=textwrap.fill(
            "Play a robot motion on Dynamixel servos at a fixed rate, behind a safety gate: the motion needs a "
            "passing dry-run report whose SHA-256 of motion and robot config match. Starts with a "
            "velocity-limited ramp to the first frame; stops on comm loss, hardware error, tracking error, "
            "over-temperature, Ctrl-C or SIGTERM, then applies --on-stop. Without --port it plays on a fresh "
            "emulated bus. Thresholds default to the robot config's [playback] table, then to the values shown.",
            width=100,
        ),
        epilog=EXIT_CODES_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("motion", type=Path, help="robot motion .npz (from `keyrobot retarget`)")
    parser.add_argument("--port", help="serial port of the servo bus (default: a fresh emulated bus)")
    parser.add_argument("--baud", type=int, help="baud rate (default: the robot config's [bus] baud)")
    parser.add_argument("--rate", type=float, metavar="HZ", help="command rate in Hz (default 125)")
    parser.add_argument("--report", type=Path, help="dry-run report (default <motion stem>.report.json)")
    parser.add_argument("--robot", help="robot config path or shipped name (default: the motion's robot)")
    parser.add_argument(
        "--min-robust-pass-rate", type=float, metavar="X", help="require a robust pass rate >= X"
    )
    parser.add_argument(
        "--simulate-first", action="store_true", help="run the dry-run first, write its report"
    )
    parser.add_argument(
        SKIP_FLAG, action="store_true", dest="skip_gate", help="play without a report (experts)"
    )
    parser.add_argument("--yes", "-y", action="store_true", help="no confirmation or countdown before moving")
    parser.add_argument(
        "--on-stop",
        choices=("hold", "relax"),
        help="on every stop: hold = keep the last commanded pose, torque on (default); "
        "relax = ramp to the safe pose within the velocity limits, then torque off",
    )
    parser.add_argument(
        "--read-every", type=int, default=1, metavar="N", help="read positions every N cycles"
    )
    parser.add_argument(
        "--max-comm-failures", type=int, metavar="N", help="stop after N consecutive failed cycles (5)"
    )
    parser.add_argument(
        "--max-tracking-error", type=float, metavar="RAD", help="tracking stop threshold (0.35)"
    )
    parser.add_argument(
        "--max-temperature", type=float, metavar="C", help="stop above this servo temperature (70 deg C)"
    )
    parser.add_argument("--hold-last", type=float, default=0.25, metavar="S", help="hold the last frame S s")
    parser.add_argument("--log", type=Path, help="telemetry log (default <motion stem>.playlog.npz)")
    parser.add_argument("--quiet", "-q", action="store_true", help="no live progress line")
    twin = parser.add_argument_group("digital twin (docs/twin.md)")
    twin.add_argument(
        "--twin", action="store_true",
        help="play on the MuJoCo twin: the emulated bus with simulated physics behind its servos; prints the "
        "sim-to-sim gap against the dry-run and writes it into the playlog",
    )  # fmt: skip
    twin.add_argument(
        "--twin-start", choices=("stand", "first_frame", "seated"),
        help="where the twin's robot starts (default first_frame, as the dry-run)",
    )  # fmt: skip
    twin.add_argument(
        "--view", action="store_true", help="open the MuJoCo viewer on the twin (needs a display)"
    )
    twin.add_argument("--video", type=Path, metavar="MP4", help="record the twin off-screen to this MP4")
    parser.set_defaults(func=run)


def robot_config_for(motion_path: Path, spec: str | None) -> Any:
    """The robot config: ``--robot``, else the motion's ``metadata.robot.name``, else its provenance path."""
    from keyrobot.motion import load_motion
    from keyrobot.resources import robot_config_path
    from keyrobot.robot_config import load_robot_config

    if spec:
        return load_robot_config(spec)
    motion = load_motion(motion_path)
    name = (motion.metadata.get("robot") or {}).get("name")
    if name:
        try:
            return load_robot_config(robot_config_path(name))
        except InputError:
            pass
    recorded = motion.provenance.get("robot_config")
    if recorded and Path(recorded).is_file():
        return load_robot_config(recorded)
    raise InputError(
        f"{motion_path} names no robot config that can be found (metadata robot name {name!r}, "
        f"provenance robot_config {recorded!r}); pass --robot"
    )


def _simulate_first(
    motion_path: Path, robot_config: Any, report: Path | None, rate: float | None, robust: bool
) -> Path:
    """Run the dry-run through ``keyrobot.safety`` and write its report; returns the report path.

    The dry-run streams at the playback rate (``--rate``) and, when a robust pass rate is demanded,
    runs robust variants too.
    """
    try:
        from keyrobot import safety

        dry_run, write_report = safety.dry_run, safety.write_report
    except (ImportError, AttributeError) as error:
        raise InputError(
            "--simulate-first needs the safety stage (keyrobot.safety.dry_run), which this install does "
            f"not provide ({error}); run `keyrobot simulate` where MuJoCo is installed and copy the report"
        ) from None
    path = report or motion_path.with_name(f"{motion_path.stem}.report.json")
    settings: dict[str, Any] = {}
    if rate:
        settings["rate_hz"] = rate
    if robust:
        settings["robust"] = ROBUST_VARIANTS
    options_type = getattr(safety, "DryRunOptions", None)
    print(f"keyrobot play: running the dry-run of {motion_path.name} ...", file=sys.stderr)
    if settings and options_type is not None:
        result = dry_run(motion_path, robot_config, options_type(**settings))
    else:
        result = dry_run(motion_path, robot_config)
    write_report(result, path)
    print(f"keyrobot play: dry-run verdict {result.get('verdict')!r}, report {path}", file=sys.stderr)
    return path


def _confirm_on_tty(countdown_s: int = 3) -> Callable[[float], bool]:
    def confirm(soft_start_s: float) -> bool:
        answer = input(f"The robot will move to the first frame over {soft_start_s:.1f} s. Start? [y/N] ")
        if answer.strip().lower() not in ("y", "yes"):
            return False
        for remaining in range(countdown_s, 0, -1):
            print(f"  starting in {remaining} ...", file=sys.stderr)
            time.sleep(1.0)
        return True

    return confirm


@contextmanager
def open_port(port: str | None, robot_config: Any, baud: int | None = None) -> Iterator[str]:
    """The given port, or the pty of a fresh emulated bus for ``robot_config`` (stopped afterwards)."""
    if port:
        yield port
        return
    try:
        from keyrobot.dynamixel.emulator import emulated_bus
    except ImportError as error:
        raise InputError(
            f"no --port given and the bus emulator is not available ({error}); pass --port"
        ) from None
    print("keyrobot play: no --port: playing on a fresh emulated bus", file=sys.stderr)
    with emulated_bus(robot_config, baud=baud) as emulator:
        yield emulator.port


def run(args: argparse.Namespace) -> int:
    """Gate, confirm, play, print the summary; returns the exit code."""
    from keyrobot.playback import PlaybackOptions, play
    from keyrobot.playback.gate import check_gate, skipped_gate

    if not args.motion.is_file():
        raise InputError(f"motion file {args.motion} does not exist")
    if args.read_every < 1:
        raise InputError(f"--read-every must be >= 1, got {args.read_every}")
    from keyrobot.cli.twin_run import check_twin_options

    check_twin_options(args)
    robot_config = robot_config_for(args.motion, args.robot)
    report = args.report
    if args.skip_gate:
        print(_BANNER, file=sys.stderr)
        gate = skipped_gate(args.motion, robot_config.path)
    else:
        if args.simulate_first:
            robust = args.min_robust_pass_rate is not None
            report = _simulate_first(args.motion, robot_config, report, args.rate, robust)
        gate = check_gate(args.motion, robot_config.path, report, args.min_robust_pass_rate)
        print(f"keyrobot play: gate passed ({gate.report_path})", file=sys.stderr)
    confirm = None
    if not args.yes:
        if not sys.stdin.isatty():
            print(
                "keyrobot play: error: stdin is not a terminal, so no confirmation can be asked: "
                "pass --yes to start without one",
                file=sys.stderr,
            )
            return int(ExitCode.USAGE)
        confirm = _confirm_on_tty()
    options = PlaybackOptions(
        rate_hz=args.rate,
        read_every=args.read_every,
        max_comm_failures=args.max_comm_failures,
        max_tracking_error=args.max_tracking_error,
        max_temperature_c=args.max_temperature,
        on_stop=args.on_stop,
        hold_last_s=args.hold_last,
        log_path=args.log,
        confirm=confirm,
        gate=gate,
        quiet=args.quiet,
    )
    twin_lines: list[str] = []
    if args.twin:
        from keyrobot.cli.twin_run import twin_session

        with twin_session(robot_config, args.motion, args.twin_start, args.view, args.baud) as twin:
            bus = _make_bus(twin.port, robot_config, args.baud)
            result = play(args.motion, robot_config, bus, options)
            twin_lines = twin.finish(result.log_path, args.video, result.summary.target_rate_hz)
    else:
        with open_port(args.port, robot_config, args.baud) as port:
            bus = _make_bus(port, robot_config, args.baud)
            result = play(args.motion, robot_config, bus, options)
    print(result.summary.format())
    for line in twin_lines:
        print(line)
    print(f"stop policy {result.stop.policy}: {result.stop.detail}")
    if result.log_path is not None:
        print(f"telemetry log: {result.log_path}")
    if not result.completed:
        print(f"keyrobot play: stopped: {result.detail} (exit {int(result.exit_code)})", file=sys.stderr)
    return int(result.exit_code)


def _make_bus(port: str, robot_config: Any, baud: int | None) -> Any:
    try:
        from keyrobot.dynamixel.bus import DynamixelBus
    except ImportError as error:
        raise KeyrobotError(
            f"the servo bus driver (keyrobot.dynamixel.bus) is not available: {error}"
        ) from None
    return DynamixelBus(port, robot_config, baud=baud)
