"""`keyrobot simulate`: the MuJoCo safety dry-run of robot motions and its report."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from keyrobot.errors import InputError, KeyrobotError


def _override(text: str) -> tuple[str, float]:
    key, sep, value = text.partition("=")
    try:
        if not sep:
            raise ValueError
        return key.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not KEY=NUMBER (e.g. max_torque=3.5)") from None


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `simulate` subcommand."""
    from keyrobot.safety.options import STARTS
    from keyrobot.safety.thresholds import SPECS

    parser = subparsers.add_parser(
        "simulate",
        help="dry-run robot motions in MuJoCo and write a safety report",
        description="Play robot motions in MuJoCo with the same command stream as the hardware, run the safety "
        "checks and write <stem>.report.json beside each motion. Exit 0 safe, 1 unsafe, 2 bad input.",
    )
    parser.add_argument("motions", nargs="+", type=Path, help="robot motion .npz file(s)")
    parser.add_argument(
        "--robot",
        help="robot config path or shipped name (default: the one the motion was made for, by the path and "
        "SHA-256 in its provenance; its SHA-256 must match in either case)",
    )
    parser.add_argument(
        "--report", type=Path, help="report path (one motion only; default <stem>.report.json)"
    )
    parser.add_argument(
        "--plots", type=Path, metavar="DIR", help="write PNG plots into DIR (one motion only)"
    )
    parser.add_argument(
        "--video", type=Path, metavar="MP4", help="render an MP4 off-screen (one motion only)"
    )
    parser.add_argument(
        "--view", action="store_true", help="replay in MuJoCo's passive viewer (needs a display)"
    )
    parser.add_argument("--rate", type=float, default=125.0, help="streaming rate [Hz] (default 125)")
    parser.add_argument("--timestep", type=float, default=0.002, help="physics time step [s] (default 0.002)")
    parser.add_argument(
        "--start", choices=STARTS, default="first_frame", help="start procedure (default first_frame)"
    )
    parser.add_argument(
        "--robust",
        type=int,
        default=None,
        metavar="N",
        help="run N perturbed variants (default: the robot config's [safety] robust_variants; 0: none, "
        "and play then refuses the report unless given --min-robust-pass-rate 0)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the robust variants (default 0)")
    parser.add_argument("-j", "--jobs", type=int, default=1, help="worker processes for several motions")
    parser.add_argument(
        "--set",
        dest="overrides",
        type=_override,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=f"override a threshold; keys: {', '.join(SPECS)}",
    )
    parser.add_argument("-q", "--quiet", action="store_true", help="print only the verdict line")
    parser.set_defaults(func=run)


def _single(args: argparse.Namespace, options) -> int:
    from keyrobot.safety.api import dry_run_full
    from keyrobot.safety.batch import default_report_path
    from keyrobot.safety.report import format_table, write_report

    motion = args.motions[0]
    video = args.video
    if video:
        from keyrobot.safety.video import video_available

        missing = video_available()
        if missing:
            print(f"keyrobot simulate: --video skipped: {missing}", file=sys.stderr)
            video = None
    report, run_ = dry_run_full(motion, args.robot, options)
    path = write_report(report, args.report or default_report_path(motion))
    text = format_table(report)
    verdict_line = next(line for line in text.splitlines() if line.startswith("verdict:"))
    print(verdict_line if args.quiet else text)
    print(f"report: {path}")
    if args.plots:
        from keyrobot.safety.plots import write_plots

        for plot in write_plots(run_, args.plots):
            print(f"plot: {plot}")
    if video:
        from keyrobot.safety.video import write_video

        try:
            print(f"video: {write_video(run_, video)}")
        except KeyrobotError as error:
            print(f"keyrobot simulate: --video failed: {error}", file=sys.stderr)
    if args.view:
        from keyrobot.safety.video import view

        try:
            view(run_)
        except KeyrobotError as error:
            print(f"keyrobot simulate: {error}", file=sys.stderr)
    return 0 if report["verdict"] == "pass" else 1


def run(args: argparse.Namespace) -> int:
    """Dry-run the motion(s); exit 0 when every motion is safe, 1 when one is unsafe, 2 on bad input."""
    import os

    if args.video and not os.environ.get("MUJOCO_GL") and not os.environ.get("DISPLAY"):
        os.environ["MUJOCO_GL"] = "egl"  # off-screen rendering without a display (before MuJoCo loads)
    from keyrobot.safety.batch import batch_exit_code, format_batch, run_batch
    from keyrobot.safety.options import DryRunOptions

    if (args.robust is not None and not 0 <= args.robust <= 100) or args.jobs < 1:
        raise InputError(f"--robust is {args.robust}, allowed [0, 100]; --jobs is {args.jobs}, allowed >= 1")
    options = DryRunOptions(
        rate_hz=args.rate,
        timestep=args.timestep,
        start=args.start,
        thresholds=dict(args.overrides),
        robust=args.robust,
        seed=args.seed,
    )
    if len(args.motions) == 1:
        return _single(args, options)
    if args.report or args.plots or args.video or args.view:
        raise InputError(
            "--report, --plots, --video and --view take one motion; several motions get "
            "<stem>.report.json each"
        )
    items = run_batch(args.motions, args.robot, options, jobs=args.jobs)
    print(format_batch(items))
    for item in items:
        if item["error"]:
            print(f"keyrobot simulate: error: {item['motion']}: {item['error']}", file=sys.stderr)
    return batch_exit_code(items)
