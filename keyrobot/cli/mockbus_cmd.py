"""`keyrobot mockbus`: run an emulated servo bus for a robot and print its pseudo-terminal path.

With ``--physics`` the servos are the joints of the MuJoCo twin (``keyrobot.twin``, imported only then).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `mockbus` subcommand."""
    parser = subparsers.add_parser(
        "mockbus",
        help="emulate the robot's servos behind a pseudo-terminal",
        description="Start an emulated Dynamixel bus with the robot's servos (IDs, models, baud from the "
        "config) and print the pty path on the first line of stdout; runs until Ctrl-C or SIGTERM.",
    )
    parser.add_argument("--robot", default="op3", help="robot config path or shipped name (default op3)")
    parser.add_argument(
        "--wire-timing", action="store_true", help="pace replies at the wire time of the baud"
    )
    parser.add_argument("--baud", type=int, help="servo baud rate [bit/s] (default: the config's [bus] baud)")
    parser.add_argument(
        "--realtime", action="store_true",
        help="answer at real-time priority (Linux SCHED_FIFO, above a `play --realtime` host; needs root or "
        "CAP_SYS_NICE, else a warning)",
    )  # fmt: skip
    twin = parser.add_argument_group("digital twin (docs/twin.md)")
    twin.add_argument(
        "--physics",
        action="store_true",
        help="drive the servos by MuJoCo physics (the twin) instead of ideal servos",
    )
    twin.add_argument(
        "--scene", type=Path, metavar="MOTION", help="robot motion whose scene objects the twin gets"
    )
    twin.add_argument(
        "--start", choices=("stand", "first_frame", "seated"),
        help="where the twin's robot starts (default stand; first_frame and seated need --scene)",
    )  # fmt: skip
    twin.add_argument(
        "--no-harness", dest="harness", action="store_false",
        help="do not hold the base until every servo has torque on (a limp robot then falls at once)",
    )  # fmt: skip
    twin.add_argument(
        "--view", action="store_true", help="open the MuJoCo viewer on the twin (needs a display)"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Serve until interrupted; exit 0 on Ctrl-C or SIGTERM."""
    from keyrobot.dynamixel.emulator import emulated_bus
    from keyrobot.dynamixel.joints import load_robot
    from keyrobot.dynamixel.models import STANDARD_BAUDS
    from keyrobot.errors import InputError

    if args.baud is not None and args.baud not in STANDARD_BAUDS:
        raise InputError(
            f"--baud {args.baud} is not a standard Dynamixel rate; use one of {list(STANDARD_BAUDS)}"
        )
    robot = load_robot(args.robot)
    bus = _bus(args, robot, emulated_bus)
    stop = threading.Event()

    def on_signal(signum: int, frame: object) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        with bus as emu:
            if emu.realtime and emu.realtime_problem:
                print(f"keyrobot mockbus: warning: answering at normal priority: {emu.realtime_problem}",
                      file=sys.stderr)  # fmt: skip
            baud = args.baud or int(robot.bus.baud)
            print(emu.port, flush=True)
            ids = ", ".join(str(i) for i in sorted(j.servo_id for j in robot.joints))
            kind = "simulated (MuJoCo twin, 2 ms physics)" if args.physics else "ideal"
            print(
                f"keyrobot mockbus: {len(robot.joints)} {kind} servos (ids {ids}) at {baud} bit/s on {emu.port}; "
                "Ctrl-C to stop",
                file=sys.stderr,
                flush=True,
            )
            while not stop.wait(0.2):
                pass
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    print("keyrobot mockbus: stopped", file=sys.stderr)
    return 0


def _bus(args: argparse.Namespace, robot: Any, emulated_bus: Any) -> AbstractContextManager:
    """The ideal emulated bus, or with ``--physics`` the twin's; twin options without it are refused."""
    from keyrobot.errors import InputError

    if not args.physics:
        for flag, value in (("--scene", args.scene), ("--start", args.start), ("--view", args.view),
                            ("--no-harness", not args.harness)):  # fmt: skip
            if value:
                raise InputError(f"mockbus {flag} belongs to the twin: add --physics")
        return emulated_bus(robot, wire_timing=args.wire_timing, baud=args.baud, realtime=args.realtime)
    if args.realtime:
        raise InputError(
            "mockbus --realtime is for the ideal bus: the twin's physics at SCHED_FIFO would keep the kernel's tty "
            "worker from delivering its replies; leave out --realtime or --physics"
        )
    if args.scene is not None and not args.scene.is_file():
        raise InputError(f"--scene {args.scene}: no such motion file")
    if args.view:
        from keyrobot.twin.video import display_missing

        if missing := display_missing():
            raise InputError(missing)
    from keyrobot.twin import twin_bus

    return twin_bus(robot, args.scene, args.start or "stand", view=args.view, harness=args.harness,
                    baud=args.baud, wire_timing=args.wire_timing)  # fmt: skip
