"""`keyrobot retarget`: map a character motion onto a robot, within its limits; print the report."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `retarget` subcommand."""
    parser = subparsers.add_parser(
        "retarget",
        help="map a character motion onto the robot (IK with balance, limits, self-collision)",
        description="Retarget a character motion (.npz from `keyrobot synth`) onto a robot: scale by leg "
        "length, whole-body IK per frame with frozen stance contacts, the CoM over the support polygon, "
        "joint limits with a margin and no self-collision, then time scaling for the velocity and "
        "acceleration limits. Writes a robot motion and prints the retargeting report.",
    )
    parser.add_argument("motion", type=Path, help="character motion file (.npz)")
    parser.add_argument(
        "--robot", default="op3", help="robot config: a .toml path or a shipped name (default op3)"
    )
    parser.add_argument("-o", "--output", type=Path, required=True, help="robot motion file to write (.npz)")
    parser.add_argument(
        "--plot", type=Path, default=None, help="write joint curves against their limits (PNG)"
    )
    parser.add_argument("--margin", type=float, default=None, metavar="RAD",
                        help="joint limit margin [rad] (default: the config's retarget.joint_margin)")  # fmt: skip
    parser.add_argument("--json", type=Path, default=None, help="also write the report as JSON")
    parser.add_argument(
        "--allow-misses",
        action="store_true",
        help="write the motion even when a contact misses its target by more than 10 mm "
        "(by default retarget then exits 1 and writes only the report)",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Load, retarget, save atomically, print the report; errors become exit code 2 (in cli.main).
    A contact missed by more than 10 mm: the report is written and printed, the motion is not (exit 1)."""
    import json
    import sys

    from keyrobot.cli.outputs import staged
    from keyrobot.motion import load_motion, save_motion
    from keyrobot.retarget import RetargetOptions, format_report, retarget
    from keyrobot.retarget.misses import MISS_TOLERANCE, contact_misses
    from keyrobot.robot_config import load_robot_config

    robot = load_robot_config(args.robot)
    motion = load_motion(args.motion)
    planned_for = (motion.metadata.get("character") or {}).get("robot")
    if isinstance(planned_for, str) and planned_for != robot.name:
        print(f"keyrobot retarget: warning: {args.motion} was planned on {planned_for}'s own body; it is mapped onto "
              f"{robot.name} as a scaled character, so its contacts are only as exact as the two bodies are alike "
              f"(plan it on {robot.name} with `keyrobot synth SCENARIO --robot {args.robot}`)", file=sys.stderr)  # fmt: skip
    options = RetargetOptions(joint_margin=args.margin, input_path=args.motion)
    robot_motion, report = retarget(motion, robot, options)
    misses = contact_misses(report)
    report["misses"] = misses
    if misses and not args.allow_misses:
        if args.json is not None:
            with staged() as outputs:  # the report alone: the motion is not written
                outputs.temporary(args.json).write_text(json.dumps(report, indent=2, sort_keys=True))
                outputs.commit()
        print(format_report(report))
        for line in misses:
            print(f"keyrobot retarget: {line}", file=sys.stderr)
        print(
            f"keyrobot retarget: {len(misses)} contact(s) missed by more than {1e3 * MISS_TOLERANCE:.0f} mm; "
            f"no motion written (--allow-misses writes it anyway)",
            file=sys.stderr,
        )
        return 1
    with staged() as outputs:  # every output, or none (the paths were checked before the work)
        if args.plot is not None:
            from keyrobot.retarget.plot import plot_joints

            plot_joints(robot_motion, robot, outputs.temporary(args.plot), margin=report["joint_margin"])
        save_motion(robot_motion, outputs.temporary(args.output))
        if args.json is not None:
            outputs.temporary(args.json).write_text(json.dumps(report, indent=2, sort_keys=True))
        outputs.commit()
    print(format_report(report))
    print(f"wrote {args.output}")
    return 0
