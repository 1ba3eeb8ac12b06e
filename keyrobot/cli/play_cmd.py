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
        "--min-robust-pass-rate",
        type=float,
        metavar="X",
        help="require a robust pass rate >= X in [0, 1] (default and floor: the robot config's [safety] "
        "min_robust_pass_rate); 0 plays a report without a robust sweep, recorded in the playlog",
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
    parser.add_argument(
        "--realtime", action="store_true",
        help="stream at real-time priority (Linux SCHED_FIFO; needs root or CAP_SYS_NICE, else a warning), and "
        "run a fresh emulated bus at it too: far fewer late cycles on a loaded machine (docs/hardware.md)",
    )  # fmt: skip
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


def read_motion_once(path: Path) -> tuple[bytes, Any]:
    """The motion file's bytes, read once, and the motion parsed from those very bytes (what is hashed by the
    gate is what is played)."""
    from keyrobot.motion import load_motion

    if not path.is_file():
        raise InputError(f"motion file {path} does not exist")
    try:
        data = path.read_bytes()
    except OSError as error:
        raise InputError(f"motion file {path} is unreadable: {error}") from None
    return data, load_motion(path, data=data)


def robot_config_for(motion: Any, motion_path: Path, spec: str | None) -> Any:
    """The robot config: ``--robot``, else the one the motion was made for (path and SHA-256 in its
    provenance); never a shipped config of the same name."""
    from keyrobot.safety.config_source import config_for_motion

    return config_for_motion(motion, spec, str(motion_path))


def stream_rate(args_rate: float | None, robot_config: Any) -> float:
    """The rate play will stream at: ``--rate``, else the config's ``[playback] rate_hz``, else 125 Hz."""
    from keyrobot.playback.player import DEFAULT_RATE_HZ

    if args_rate is not None:
        return float(args_rate)
    return float(robot_config.section("playback").get("rate_hz", DEFAULT_RATE_HZ))


def _simulate_first(motion_path: Path, robot_config: Any, report: Path | None, rate: float) -> Path:
    """Run the dry-run through ``keyrobot.safety`` and write its report; returns the report path.

    The dry-run streams at the playback rate and always runs the robot config's robust variants.
    """
    try:
        from keyrobot import safety

        dry_run, write_report = safety.dry_run, safety.write_report
        options_type = safety.DryRunOptions
    except (ImportError, AttributeError) as error:
        raise InputError(
            "--simulate-first needs the safety stage (keyrobot.safety.dry_run), which this install does "
            f"not provide ({error}); run `keyrobot simulate` where MuJoCo is installed and copy the report"
        ) from None
    path = report or motion_path.with_name(f"{motion_path.stem}.report.json")
    print(
        f"keyrobot play: running the dry-run of {motion_path.name} (with its robust variants) ...",
        file=sys.stderr,
    )
    result = dry_run(motion_path, robot_config, options_type(rate_hz=rate))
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


def emulated_setups(robot_config: Any, baud: int | None, pose: dict[str, float] | None) -> Any:
    """Servo setups of an emulated bus whose servos start at ``pose`` (joint -> rad), the dry-run's start
    pose: the emulated robot is put down where the simulated one was."""
    from dataclasses import replace

    from keyrobot.dynamixel.emulator import setups_from
    from keyrobot.dynamixel.joints import resolve_joints

    setups = setups_from(robot_config, baud)
    if not pose:
        return setups
    joints = {j.servo_id: j for j in resolve_joints(robot_config)}
    out = []
    for setup in setups:
        joint = joints.get(setup.servo_id)
        if joint is not None and joint.name in pose:
            ticks = round(joint.ticks(min(max(pose[joint.name], joint.min_position), joint.max_position)))
            setup = replace(setup, position=int(ticks))
        out.append(setup)
    return out


@contextmanager
def open_port(
    port: str | None, robot_config: Any, baud: int | None = None, start_pose: dict[str, float] | None = None,
    realtime: bool = False,
) -> Iterator[str]:  # fmt: skip
    """The given port, or the pty of a fresh emulated bus for ``robot_config`` (stopped afterwards), its
    servos at ``start_pose`` when given, its process at SCHED_FIFO with ``realtime``."""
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
    with emulated_bus(emulated_setups(robot_config, baud, start_pose), realtime=realtime) as emulator:
        if realtime and emulator.realtime_problem:
            print(f"keyrobot play: warning: the emulated bus answers at normal priority: {emulator.realtime_problem}",
                  file=sys.stderr)  # fmt: skip
        yield emulator.port


def run(args: argparse.Namespace) -> int:
    """Gate, confirm, play, print the summary; returns the exit code."""
    from keyrobot.playback import PlaybackOptions, play
    from keyrobot.playback.gate import check_gate, check_pass_rate_option, skipped_gate
    from keyrobot.playback.player import check_playback_section

    if args.read_every < 1:
        raise InputError(f"--read-every must be >= 1, got {args.read_every}")
    from keyrobot.cli.twin_run import check_twin_options

    check_twin_options(args)
    check_pass_rate_option(args.min_robust_pass_rate)
    data, motion = read_motion_once(args.motion)
    robot_config = robot_config_for(motion, args.motion, args.robot)
    check_playback_section(robot_config.section("playback"), robot_config.path)
    rate = stream_rate(args.rate, robot_config)
    report = args.report
    if args.skip_gate:
        print(_BANNER, file=sys.stderr)
        gate = skipped_gate(args.motion, robot_config.path, motion_bytes=data)
    else:
        if args.simulate_first:
            report = _simulate_first(args.motion, robot_config, report, rate)
        gate = check_gate(
            args.motion, robot_config, report, args.min_robust_pass_rate, rate_hz=rate, motion_bytes=data
        )
        waived = " (robust sweep waived by --min-robust-pass-rate 0)" if gate.robust_waived else ""
        print(f"keyrobot play: gate passed ({gate.report_path}){waived}", file=sys.stderr)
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
        rate_hz=rate,
        read_every=args.read_every,
        max_comm_failures=args.max_comm_failures,
        max_tracking_error=args.max_tracking_error,
        max_temperature_c=args.max_temperature,
        on_stop=args.on_stop,
        hold_last_s=args.hold_last,
        log_path=args.log or args.motion.with_name(f"{args.motion.stem}.playlog.npz"),
        confirm=confirm,
        gate=gate,
        quiet=args.quiet,
        realtime=args.realtime,
    )
    twin_lines: list[str] = []
    if args.twin:
        from keyrobot.cli.twin_run import twin_session

        # --realtime is the host's alone here: the twin's physics catches up in bursts, and at SCHED_FIFO those
        # keep the kernel's tty worker (normal priority) from delivering the replies (exit 4 seen on op3/chair_stand)
        with twin_session(robot_config, args.motion, args.twin_start, args.view, args.baud) as twin:
            bus = _make_bus(twin.port, robot_config, args.baud)
            result = play(motion, robot_config, bus, options)  # the bytes the gate hashed
            twin_lines = twin.finish(result.log_path, args.video, result.summary.target_rate_hz)
    else:
        with open_port(args.port, robot_config, args.baud, gate.start_pose, args.realtime) as port:
            bus = _make_bus(port, robot_config, args.baud)
            result = play(motion, robot_config, bus, options)  # the bytes the gate hashed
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
