"""`play --twin` and `demo`: a motion played on the twin, then the sim-to-sim gap and the video.

Wires three stages the lower layers keep apart: the emulated bus with the twin behind it
(``keyrobot.twin``), the playback, and the dry-run of the same motion (``keyrobot.safety``)
that the measured positions are compared with.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from keyrobot.errors import InputError

TILT_FALLEN_RAD = 0.8  # torso this far from upright at any time: the twin's robot fell
SETTLE_MAX_S = 3.0  # after the stream ends, watch the twin this long at most for a fall still under way
SETTLE_STILL_RAD = 0.005  # tilt changing less than this per poll: the robot has come to rest
SETTLE_POLL_S = 0.2


def settled_pose(plant: Any, max_s: float = SETTLE_MAX_S) -> dict[str, Any]:
    """The twin's pose once it has come to rest (or fallen) after the stream stopped.

    A stop (tracking, relax) ends the stream while a tipping robot is still on its way down,
    as a real one would be; reading the pose at that instant calls a fall "upright".
    """
    pose = plant("pose")
    deadline = time.monotonic() + max_s
    while time.monotonic() < deadline and pose["max_tilt_rad"] <= TILT_FALLEN_RAD:
        time.sleep(SETTLE_POLL_S)
        before, pose = pose, plant("pose")
        if abs(pose["tilt_rad"] - before["tilt_rad"]) < SETTLE_STILL_RAD:
            break
    return pose


def check_twin_options(args: Any) -> None:
    """Refuse option mixes the twin cannot honour (exit 2), before anything moves or is written."""
    if not args.twin:
        for flag, value in (
            ("--view", args.view),
            ("--video", args.video),
            ("--twin-start", args.twin_start),
        ):
            if value:
                raise InputError(f"{flag} shows the twin: add --twin")
        return
    if args.port:
        raise InputError("--twin plays on a simulated robot: leave out --port")
    if args.view:
        from keyrobot.twin.video import display_missing

        if missing := display_missing():
            raise InputError(missing)
    if args.video is not None:
        check_video_path(args.video)


def check_video_path(path: Path) -> None:
    """An .mp4 path whose folder exists (or can be made) and an MP4 writer installed."""
    from keyrobot.safety.video import video_available

    if path.suffix.lower() != ".mp4":
        raise InputError(f"--video {path}: the file must end in .mp4")
    if missing := video_available():
        raise InputError(f"--video {path}: {missing}")


class TwinSession:
    """A running twin bus for one motion; :meth:`finish` reads it back after ``play``."""

    def __init__(self, emu: Any, robot_config: Any, motion_path: Path, start: str) -> None:
        self.emu, self.robot_config, self.motion_path, self.start = emu, robot_config, motion_path, start
        self.port = emu.port

    def finish(
        self, log_path: Path | None, video: Path | None, rate_hz: float, dry_run: Any = None
    ) -> list[str]:
        """The twin's figures, the sim-to-sim gap (also written into the playlog) and the video; the lines to print.

        ``dry_run``: the dry-run of the same motion at ``rate_hz`` (a ``DryRun``), when the caller has one already.
        """
        from keyrobot.playback.telemetry import load_playlog
        from keyrobot.safety.api import run_once
        from keyrobot.safety.options import DryRunOptions
        from keyrobot.twin.gap import add_to_playlog, format_gap, sim_gap

        pose = settled_pose(self.emu.plant)
        stats = self.emu.plant("stats")
        times, qpos = self.emu.plant("recording", timeout_s=30.0)
        fallen = pose["max_tilt_rad"] > TILT_FALLEN_RAD
        lines = [
            f"twin: {'FELL' if fallen else 'upright'} (torso tilt at worst {pose['max_tilt_rad']:.2f} rad, at the end "
            f"{pose['tilt_rad']:.2f} rad, base "
            f"{pose['drop_m'] * 1e3:+.0f} mm below its start); physics {stats['steps']} steps of "
            f"{stats['timestep_s'] * 1e3:g} ms, {stats['late_steps']} late, worst {stats['max_behind_s'] * 1e3:.0f} ms "
            f"behind the wall clock, {stats['physics_cpu_s'] / max(stats['wall_time_s'], 1e-9) * 100:.0f} % of a core"
        ]
        gap: dict[str, Any] = {}
        if log_path is not None and Path(log_path).is_file():
            run = dry_run or run_once(self.motion_path, self.robot_config, DryRunOptions(rate_hz=rate_hz))
            positions = run.trace.qpos[:, run.scene.qpos_adr]
            gap = sim_gap(load_playlog(log_path), run.trace.t, positions)
            add_to_playlog(
                log_path, "twin", {"start": self.start, "pose": pose, "realtime": stats, "fell": fallen}
            )
            add_to_playlog(log_path, "sim_gap", gap)
            lines.append(format_gap(gap))
        if video is not None:
            from keyrobot.motion import load_motion
            from keyrobot.twin.start import twin_scene
            from keyrobot.twin.video import write_twin_video

            scene = twin_scene(self.robot_config, load_motion(self.motion_path))
            write_twin_video(scene.model, self.robot_config.base_body, times, qpos, video)
            lines.append(f"twin video: {video}")
        self.gap, self.pose, self.stats, self.fell = gap, pose, stats, fallen
        return lines


@contextmanager
def twin_session(
    robot_config: Any, motion_path: Path, start: str | None, view: bool = False, baud: int | None = None
) -> Iterator[TwinSession]:
    """The twin of ``robot_config`` in the scene of ``motion_path``, started at ``start`` (default: its first frame)."""
    from keyrobot.twin import twin_bus

    start = start or "first_frame"
    print(f"keyrobot: playing on the MuJoCo twin (start: {start})", file=sys.stderr)
    with twin_bus(robot_config, motion_path, start, view=view, baud=baud) as emu:
        yield TwinSession(emu, robot_config, motion_path, start)
