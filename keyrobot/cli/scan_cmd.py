"""`keyrobot scan`: list the Dynamixel servos that answer on a port (or on an emulated bus)."""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from keyrobot.errors import CommError, InputError

if TYPE_CHECKING:
    from keyrobot.dynamixel.bus import DynamixelBus
    from keyrobot.dynamixel.records import ScanResult


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `scan` subcommand."""
    parser = subparsers.add_parser(
        "scan",
        help="list the servos that answer (ID, model, firmware, joint, hardware error)",
        description="Ping the bus and print what answers. Without --port, scans a fresh emulated bus "
        "of the robot (default op3).",
    )
    parser.add_argument("--port", help="serial device, e.g. /dev/ttyUSB0 (default: an emulated bus)")
    rate = parser.add_mutually_exclusive_group()
    rate.add_argument("--baud", type=int, help="baud rate [bit/s] (default: the robot config's [bus] baud)")
    rate.add_argument("--all-bauds", action="store_true", help="try every standard baud rate")
    parser.add_argument("--robot", default="op3", help="robot config path or shipped name (default op3)")
    parser.add_argument(
        "--ids", help="IDs to ping one by one, e.g. '1-20,25' (default: one broadcast ping per baud)"
    )
    parser.add_argument("--latency-ms", type=float, help="USB adapter latency used in timeouts (default 16)")
    parser.set_defaults(func=run)


def parse_ids(spec: str) -> list[int]:
    """'1-3,7' -> [1, 2, 3, 7]; ``InputError`` for anything else or IDs outside 0..252."""
    spans: list[tuple[int, int]] = []
    try:
        for part in spec.split(","):
            lo, _, hi = part.strip().partition("-")
            spans.append((int(lo), int(hi or lo)))
    except ValueError:
        raise InputError(f"--ids '{spec}': use numbers and ranges like '1-20,25'") from None
    if any(not (0 <= first <= 252 and 0 <= last <= 252) for first, last in spans):  # 1-1e9 is never a list
        raise InputError(f"--ids '{spec}': servo IDs must be within 0..252")
    ids = [i for first, last in spans for i in range(first, last + 1)]
    if not ids:
        raise InputError(f"--ids '{spec}': servo IDs must be within 0..252 (the range is empty)")
    return ids


def run(args: argparse.Namespace) -> int:
    """Scan and print a table; exit 0 when at least one servo answers, 4 when none does."""
    from keyrobot.dynamixel.bus import DynamixelBus
    from keyrobot.dynamixel.joints import load_robot
    from keyrobot.dynamixel.models import STANDARD_BAUDS, model_by_name

    if args.baud is not None and args.baud not in STANDARD_BAUDS:
        raise InputError(
            f"--baud {args.baud} is not a standard Dynamixel rate; use one of {list(STANDARD_BAUDS)}"
        )
    ids = parse_ids(args.ids) if args.ids else None
    robot = load_robot(args.robot)
    bauds = list(STANDARD_BAUDS) if args.all_bauds else [args.baud or int(robot.bus.baud)]
    if args.port:
        results = _scan(DynamixelBus(args.port, robot, latency_ms=args.latency_ms), ids, bauds)
        where = args.port
    else:
        from keyrobot.dynamixel.emulator import emulated_bus

        with emulated_bus(robot) as emu:
            results = _scan(DynamixelBus(emu.port, robot, latency_ms=args.latency_ms), ids, bauds)
            where = f"{emu.port} (emulated {getattr(robot, 'name', 'robot')} bus)"
    rates = ", ".join(str(b) for b in bauds)
    if not results:
        raise CommError(
            f"no servo answered on {where} at {rates} bit/s: check baud rate, IDs, power and cabling"
        )
    print(f"# {len(results)} servo(s) on {where}")
    print(f"{'baud':>8}  {'id':>3}  {'model':<12} {'number':>6}  {'fw':>3}  {'joint':<14} hardware_error")
    for r in results:
        hw = "?" if r.hardware_error is None else f"0x{r.hardware_error:02X}"
        model = model_by_name(r.model_name) if r.model_name else None
        if r.hardware_error and model is not None:
            bits = [n for b, n in model.hardware_error_bits.items() if r.hardware_error & (1 << b)]
            hw += f" ({', '.join(bits)})"
        name = r.model_name or "unknown"
        print(
            f"{r.baud:>8}  {r.servo_id:>3}  {name:<12} {r.model_number:>6}  {r.firmware:>3}  {r.joint or '-':<14} {hw}"
        )
    sys.stdout.flush()
    return 0


def _scan(bus: DynamixelBus, ids: list[int] | None, bauds: list[int]) -> list[ScanResult]:
    bus.open()
    try:
        return bus.scan(ids=ids, bauds=bauds)
    finally:
        bus.close(torque_off=False)
