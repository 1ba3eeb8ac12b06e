"""`keyrobot demo`: the whole pipeline on one shipped scenario, ending on the emulated servo bus.

synth -> retarget -> simulate -> play, each through its library call, every file
written into one folder. The play stage goes through the same safety gate as
`keyrobot play`: a motion whose dry-run fails is not played.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from keyrobot.errors import InputError, KeyrobotError

DEFAULT_OUT = Path("keyrobot-demo")


@dataclass
class DemoResult:
    """What one scenario's run produced: the verdict, the playback outcome and the files written."""

    scenario: str
    verdict: str = "not run"
    played: str = "not run"
    files: list[Path] = field(default_factory=list)
    seconds: float = 0.0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `demo` subcommand."""
    parser = subparsers.add_parser(
        "demo",
        help="run synth, retarget, simulate and play on a shipped scenario (emulated bus)",
        description="Synthesise a shipped scenario, retarget it onto the default robot (OP3-class), dry-run it "
        "in MuJoCo and play it on a fresh emulated servo bus, then once more on the MuJoCo twin (twin.mp4 beside "
        "dry_run.mp4, the sim-to-sim gap printed). Every file lands in --out.",
    )
    parser.add_argument(
        "--scenario", default="chair_stand", help="shipped scenario name or path (default chair_stand)"
    )
    parser.add_argument(
        "--all", action="store_true", help="run every shipped scenario and end with a verdict table"
    )
    parser.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT}/)"
    )
    parser.add_argument("--robot", default="op3", help="robot config path or shipped name (default op3)")
    parser.add_argument("--no-video", action="store_true", help="skip the off-screen MP4 of the dry-run")
    parser.add_argument("--no-play", action="store_true", help="stop after the dry-run")
    parser.add_argument(
        "--no-twin", action="store_true",
        help="skip playing the motion again on the MuJoCo twin (its video twin.mp4 and the sim-to-sim gap)",
    )  # fmt: skip
    parser.set_defaults(func=run)


def _stage(index: int, name: str, message: str) -> float:
    print(f"[{index}/4] {name}: {message}", file=sys.stderr, flush=True)
    return time.perf_counter()


def run_scenario(
    scenario_spec: str, robot_spec: str, out: Path, video: bool = True, play: bool = True, twin: bool = True
) -> DemoResult:
    """Run the four stages on one scenario, writing into ``out``; returns what happened."""
    from keyrobot.character.bvh import write_bvh
    from keyrobot.motion import load_motion, save_motion
    from keyrobot.planning.plot import plot_synthesis
    from keyrobot.planning.scenario import load_scenario
    from keyrobot.planning.synthesize import synthesize
    from keyrobot.robot_config import load_robot_config

    started = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    scenario = load_scenario(scenario_spec)
    result = DemoResult(scenario=scenario.name)
    robot = load_robot_config(robot_spec)

    t0 = _stage(1, "synth", f"planning {scenario.name}")
    synthesis = synthesize(scenario)
    motion = synthesis.motion
    paths = {name: out / name for name in ("motion.npz", "motion.bvh", "keyposes.png")}
    save_motion(motion, paths["motion.npz"])
    write_bvh(
        paths["motion.bvh"], synthesis.skeleton, motion.joint_positions, motion.root_position,
        motion.root_orientation, 1.0 / motion.fps,
    )  # fmt: skip
    plot_synthesis(synthesis, paths["keyposes.png"])
    result.files += paths.values()
    print(
        f"      {len(synthesis.keyposes)} key-poses, {motion.duration:.2f} s, {motion.num_frames} frames "
        f"({time.perf_counter() - t0:.1f} s)"
    )

    t0 = _stage(2, "retarget", f"onto {robot.name}")
    robot_motion, retarget_report = _retarget(load_motion(paths["motion.npz"]), robot, paths["motion.npz"])
    robot_path = save_motion(robot_motion, out / "robot_motion.npz")
    from keyrobot.retarget.plot import plot_joints

    result.files += [robot_path, plot_joints(robot_motion, robot, out / "robot_joints.png")]
    print(f"      {_retarget_summary(retarget_report)} ({time.perf_counter() - t0:.1f} s)")

    t0 = _stage(3, "simulate", "MuJoCo dry-run with every check")
    report, dry = _dry_run(robot_path, robot)
    from keyrobot.safety import write_report
    from keyrobot.safety.plots import write_plots

    report_path = write_report(report, out / "report.json")
    result.files += [report_path, *write_plots(dry, out / "plots")]
    result.verdict = report["verdict"]
    failed = ", ".join(c["name"] for c in report["checks"] if not c["passed"]) or "none"
    print(f"      verdict {report['verdict']} (failed checks: {failed}) ({time.perf_counter() - t0:.1f} s)")
    if video:
        from keyrobot.safety.video import video_available, write_video

        missing = video_available()
        if missing:
            print(f"      video skipped: {missing}")
        else:
            result.files.append(write_video(dry, out / "dry_run.mp4"))

    if play:
        result.played = _play(robot_path, report_path, robot, out / "playlog.npz", result)
        if twin and result.verdict == "pass":
            _play_twin(robot_path, report_path, robot, out, video, result, dry)
    result.seconds = time.perf_counter() - started
    return result


def _retarget(motion: Any, robot: Any, source: Path) -> tuple[Any, dict[str, Any]]:
    from keyrobot.retarget import RetargetOptions, retarget

    return retarget(motion, robot, RetargetOptions(input_path=source))


def _retarget_summary(report: dict[str, Any]) -> str:
    """One line from the retargeting report: scale, slow-down, limit and balance margins, contacts."""
    worst = min(report["joints"], key=lambda joint: joint["worst_margin"])
    unreached = [c["effector"] for c in report["contacts"] if not c["reached"]]
    balance = report["balance"].get("margin_mm")
    balance_text = "not checked" if balance is None else f"{balance:.1f} mm"
    return (
        f"scale {report['scale']:.3f}, slowed x{report['time_scaling']['factor']:.2f} to "
        f"{report['time_scaling']['duration']:.2f} s, worst limit margin {worst['worst_margin']:.3f} rad "
        f"({worst['name']}), balance margin {balance_text}, "
        f"contacts {'all reached' if not unreached else 'missed: ' + ', '.join(unreached)}"
    )


def _dry_run(robot_path: Path, robot: Any) -> tuple[dict[str, Any], Any]:
    """The dry-run at the rate play streams, always with the robot config's robust variants."""
    from keyrobot.cli.play_cmd import stream_rate
    from keyrobot.safety.api import dry_run_full
    from keyrobot.safety.options import DryRunOptions

    return dry_run_full(robot_path, robot, DryRunOptions(rate_hz=stream_rate(None, robot), robust=None))


def _play(robot_path: Path, report_path: Path, robot: Any, log_path: Path, result: DemoResult) -> str:
    from keyrobot.cli.play_cmd import emulated_setups, read_motion_once, stream_rate
    from keyrobot.dynamixel.bus import DynamixelBus
    from keyrobot.dynamixel.emulator import emulated_bus
    from keyrobot.errors import GateRefusedError
    from keyrobot.playback import PlaybackOptions, play
    from keyrobot.playback.gate import check_gate

    t0 = _stage(4, "play", "streaming on a fresh emulated Protocol 2.0 bus (real dynamixel-sdk over a pty)")
    data, motion = read_motion_once(robot_path)
    rate = stream_rate(None, robot)
    try:
        gate = check_gate(robot_path, robot, report_path, None, rate_hz=rate, motion_bytes=data)
    except GateRefusedError as refusal:
        print(f"      not played: {refusal}")
        return "refused by the gate"
    # the emulated robot is put down at the dry-run's start pose, as a real one must be
    with emulated_bus(emulated_setups(robot, None, gate.start_pose)) as emulator:
        bus = DynamixelBus(emulator.port, robot)
        options = PlaybackOptions(rate_hz=rate, gate=gate, log_path=log_path, quiet=True)
        outcome = play(motion, robot, bus, options)
    if outcome.log_path is not None:
        result.files.append(outcome.log_path)
    summary = outcome.summary
    print(f"      {summary.format()} ({time.perf_counter() - t0:.1f} s)")
    return "completed" if outcome.completed else f"stopped: {outcome.detail}"


def _play_twin(
    robot_path: Path, report_path: Path, robot: Any, out: Path, video: bool, result: DemoResult, dry: Any
) -> None:
    """Play the motion again on the MuJoCo twin: its video beside the dry-run's, the sim-to-sim gap printed."""
    from keyrobot.cli.twin_run import twin_session
    from keyrobot.dynamixel.bus import DynamixelBus
    from keyrobot.playback import PlaybackOptions, play
    from keyrobot.playback.gate import check_gate
    from keyrobot.safety.video import video_available

    t0 = time.perf_counter()
    print(
        "      and on the digital twin (the same bus, MuJoCo physics behind the servos)",
        file=sys.stderr,
        flush=True,
    )
    gate = check_gate(robot_path, robot.path, report_path, None)
    log_path = out / "twin_playlog.npz"
    mp4 = out / "twin.mp4" if video and not video_available() else None
    try:
        with twin_session(robot, robot_path, None) as session:
            bus = DynamixelBus(session.port, robot)
            outcome = play(robot_path, robot, bus, PlaybackOptions(gate=gate, log_path=log_path, quiet=True))
            lines = session.finish(outcome.log_path, mp4, outcome.summary.target_rate_hz, dry)
    except KeyrobotError as error:  # the twin is an extra: its failure does not undo the demo's verdict
        print(f"      twin playback failed: {error}")
        return
    if outcome.log_path is not None:
        result.files.append(outcome.log_path)
    if mp4 is not None:
        result.files.append(mp4)
    state = "completed" if outcome.completed else f"stopped: {outcome.detail}"
    for line in [f"twin playback {state}", *lines]:
        print(f"      {line}")
    print(f"      ({time.perf_counter() - t0:.1f} s)")


def run(args: argparse.Namespace) -> int:
    """Run the demo on one scenario (or all with --all); exit 0 only when every motion passed and played."""
    from keyrobot.cli.outputs import created_folders
    from keyrobot.resources import shipped_scenarios

    names = shipped_scenarios() if args.all else [args.scenario]
    if not names:
        raise InputError("no shipped scenarios found in the installed package")
    from keyrobot.planning.scenario import load_scenario
    from keyrobot.robot_config import load_robot_config

    load_robot_config(args.robot)  # bad input is refused before anything is announced or written
    for name in names:
        load_scenario(name)
    results = []
    fresh = created_folders(args.out)  # a demo that fails removes the folders it made
    for name in names:
        folder = args.out / Path(name).stem if args.all else args.out
        print(f"== keyrobot demo: {Path(name).stem} -> {folder}/", file=sys.stderr)
        made = fresh or created_folders(folder)
        try:
            results.append(
                run_scenario(
                    name, args.robot, folder, video=not args.no_video, play=not args.no_play, twin=not args.no_twin
                )
            )
        except BaseException:
            if made:
                shutil.rmtree(made[0], ignore_errors=True)
            raise
    print()
    print(f"{'scenario':<16} {'dry-run':<8} {'playback':<24} {'time':>7}")
    for r in results:
        print(f"{r.scenario:<16} {r.verdict:<8} {r.played:<24} {r.seconds:6.1f}s")
    print(f"files in {args.out}/")
    ok = all(r.verdict == "pass" and r.played in ("completed", "not run") for r in results)
    return 0 if ok else 1
