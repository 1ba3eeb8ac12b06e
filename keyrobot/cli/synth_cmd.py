"""`keyrobot synth`: a scenario -> a character motion file (+ optional BVH and key-pose plot)."""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

from keyrobot.errors import InputError


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `synth` subcommand."""
    parser = subparsers.add_parser(
        "synth",
        help="synthesise a multi-contact character motion from a scenario",
        description="Plan the key-poses of a scenario (initial pose, goal poses given by contacts), "
        "interpolate them at a fixed rate and write the character motion file.",
    )
    parser.add_argument("scenario", help="scenario .toml path or a shipped name (e.g. chair_sit)")
    parser.add_argument("-o", "--output", required=True, help="motion file to write (.npz)")
    parser.add_argument("--bvh", help="also write a BVH file (y-up, metres, degrees)")
    parser.add_argument("--plot", help="also write a PNG of the key-poses and joint curves")
    parser.add_argument(
        "--fps", type=float, default=100.0, help="output frame rate [Hz] (10-1000, default 100)"
    )
    parser.add_argument(
        "--height", type=float, default=None, help="character height [m] (overrides the scenario)"
    )
    parser.add_argument(
        "--robot",
        default=None,
        help="plan on this robot's own body (a config path or a shipped name such as op3) instead of a "
        "human; overrides the scenario's [character]",
    )
    parser.set_defaults(func=run)


def _temp_beside(path: Path, suffix: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(handle)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(name, 0o666 & ~umask)
    return Path(name)


def run(args: argparse.Namespace) -> int:
    """Synthesise, then write every output to a temporary file and rename them all at the end."""
    from keyrobot.character.bvh import write_bvh
    from keyrobot.motion import save_motion
    from keyrobot.planning.plot import plot_synthesis
    from keyrobot.planning.scenario import load_scenario
    from keyrobot.planning.synthesize import synthesize

    out = Path(args.output)
    if out.suffix != ".npz":
        raise InputError(f"--output '{out}' must end in .npz")
    if args.bvh and Path(args.bvh).suffix.lower() != ".bvh":
        raise InputError(f"--bvh '{args.bvh}' must end in .bvh")
    if args.plot and Path(args.plot).suffix.lower() != ".png":
        raise InputError(f"--plot '{args.plot}' must end in .png")
    scenario = load_scenario(args.scenario)
    print(f"keyrobot synth: planning {scenario.name} ...", file=sys.stderr)
    result = synthesize(scenario, fps=args.fps, height=args.height, robot=args.robot)
    m = result.motion
    pending: list[tuple[Path, Path]] = []
    try:
        tmp = _temp_beside(out, ".npz")
        pending.append((save_motion(m, tmp), out))
        if args.bvh:
            target = Path(args.bvh)
            tmp = _temp_beside(target, ".bvh")
            write_bvh(
                tmp, result.skeleton, m.joint_positions, m.root_position, m.root_orientation, 1.0 / m.fps
            )
            pending.append((tmp, target))
        if args.plot:
            target = Path(args.plot)
            print("keyrobot synth: drawing the key-poses ...", file=sys.stderr)
            tmp = _temp_beside(target, ".png")
            plot_synthesis(result, tmp)
            pending.append((tmp, target))
        for tmp, target in pending:
            os.replace(tmp, target)
        pending = []
    finally:
        for tmp, _ in pending:
            tmp.unlink(missing_ok=True)
    counts: dict[str, int] = {}
    for kp in result.keyposes:
        counts[kp.name] = counts.get(kp.name, 0) + 1
    names = ", ".join(f"{n} x{c}" if c > 1 else n for n, c in counts.items())
    ms = 1000 * sum(result.seconds.values())
    print(
        f"{scenario.name}: {len(result.keyposes)} key-poses in {len(scenario.goals)} transition(s) ({names}); "
        f"{m.duration:.2f} s, {m.num_frames} frames at {m.fps:g} fps; computed in {ms:.0f} ms -> {out}"
    )
    return 0
