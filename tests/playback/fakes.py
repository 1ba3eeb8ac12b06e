"""Test doubles and builders for playback tests: a tiny robot config, motions, reports, a fake bus."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from keyrobot.errors import CommError, ServoMismatchError
from keyrobot.motion import Motion, save_motion
from keyrobot.playback import PlaybackOptions
from keyrobot.playback.clock import TimeSource
from keyrobot.robot_config import RobotConfig, load_robot_config

NAMES = ("r_sho_pitch", "l_sho_pitch", "r_el", "l_el", "r_hip_pitch", "l_hip_pitch")


def write_robot_config(
    folder: Path, joints: int = 4, watchdog_ms: int = 100, baud: int = 1000000, playback: str = ""
) -> Path:
    """A small valid robot config (and its MJCF) in ``folder``; returns the .toml path."""
    names = [NAMES[i] if i < len(NAMES) else f"j{i}" for i in range(joints)]
    bodies = "".join(
        f'<body name="{n}_link"><joint name="{n}" axis="0 1 0" range="-1.6 1.6"/>'
        f'<geom type="sphere" size="0.02"/></body>'
        for n in names
    )
    (folder / "tiny.xml").write_text(
        '<mujoco model="tiny"><compiler angle="radian"/><worldbody><body name="base"><freejoint/>'
        f'<geom type="sphere" size="0.1"/>{bodies}</body></worldbody></mujoco>'
    )
    text = (
        'schema_version = 1\n\n[robot]\nname = "tiny"\nmjcf = "tiny.xml"\nbase_body = "base"\n\n'
        f"[bus]\nbaud = {baud}\nprotocol = 2.0\nreturn_delay_us = 0\nwatchdog_ms = {watchdog_ms}\n"
    )
    for i, name in enumerate(names):
        text += (
            f'\n[joints.{name}]\nid = {i + 1}\nmodel = "XM430-W350"\nsign = 1\noffset_ticks = 0\n'
            "min_position = -1.5\nmax_position = 1.5\nmax_velocity = 3.0\nmax_acceleration = 20.0\n"
        )
    if playback:
        text += "\n[playback]\n" + playback
    path = folder / "tiny.toml"
    path.write_text(text)
    return path


def make_robot_motion(
    config: RobotConfig, duration: float = 3.0, fps: float = 100.0, amplitude: float = 0.4
) -> Motion:
    """A sine on every joint (0.5 Hz, inside the limits), starting away from zero."""
    times = np.arange(round(duration * fps) + 1) / fps
    phase = np.arange(len(config.joint_names))
    q = 0.2 + amplitude * np.sin(2 * np.pi * 0.5 * times[:, None] + phase[None, :])
    frames = times.size
    return Motion(
        kind="robot",
        fps=fps,
        joint_names=config.joint_names,
        times=times,
        joint_positions=q,
        root_position=np.tile([0.0, 0.0, 0.3], (frames, 1)),
        root_orientation=np.tile([1.0, 0.0, 0.0, 0.0], (frames, 1)),
        contact_names=("l_foot", "r_foot"),
        target_names=("ground",),
        contact_targets=np.zeros((frames, 2), np.int32),
        provenance={"tool_version": "test", "robot_config": str(config.path)},
        metadata={"robot": {"name": config.name, "config_sha256": config.sha256, "scale": 1.0}},
    )


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


PASSING_ROBUST = {
    "variants": 6,
    "seed": 0,
    "pass_rate": 1.0,
    "min_pass_rate": 0.8,
    "passed": True,
    "results": [],
}


def write_report(
    motion_path: Path,
    config_path: Path,
    verdict: str = "pass",
    robust: dict[str, Any] | str | None = "passing",
    path: Path | None = None,
    motion_sha: str | None = None,
    thresholds: dict[str, float] | None = None,
    settings: dict[str, Any] | None = None,
    start_pose: dict[str, float] | None = None,
) -> Path:
    """A dry-run report bound to these files (or to ``motion_sha`` when given), complete as ``simulate``
    writes it: the config's thresholds (``thresholds`` overrides some), 125 Hz / 2 ms / first_frame
    (``settings`` overrides some), a start pose (default: every joint at 0, where the fake bus starts)
    and a passing robust sweep (``robust=None``: none)."""
    from keyrobot.safety.thresholds import config_thresholds

    config = load_robot_config(config_path)
    path = path or motion_path.with_name(f"{motion_path.stem}.report.json")
    if robust == "passing":
        robust = dict(PASSING_ROBUST)
    values = config_thresholds(config.section("safety")).as_dict()
    values.update(thresholds or {})
    run_settings = {"rate_hz": 125.0, "timestep": 0.002, "start": "first_frame", "thresholds": {}}
    run_settings.update(settings or {})
    pose = {name: 0.0 for name in config.joint_names} if start_pose is None else start_pose
    report = {
        "schema_version": 1,
        "kind": "keyrobot.dryrun_report",
        "verdict": verdict,
        "motion": {"path": motion_path.name, "sha256": motion_sha or sha256(motion_path)},
        "robot_config": {"path": str(config_path), "sha256": sha256(config_path), "name": "tiny"},
        "simulator": {"name": "mujoco", "version": "4.0.1"},
        "keyrobot_version": "0.1.0",
        "created": "2026-12-14T00:00:00Z",
        "settings": run_settings,
        "thresholds": values,
        "start": {"procedure": run_settings["start"], "pose": pose, "settle_s": 0.496, "soft_start_s": 0.512},
        "checks": [
            {
                "name": "joint_limits",
                "passed": verdict == "pass",
                "threshold": 0.0,
                "unit": "rad",
                "worst": 0.03,
                "time": 1.2,
                "frame": 120,
                "where": "r_el",
                "detail": "",
            }
        ],
        "robust": robust,
    }
    path.write_text(json.dumps(report))
    return path


def make_played_files(
    folder: Path,
    duration: float = 3.0,
    joints: int = 4,
    playback: str = "",
    start_pose: str = "zero",
    watchdog_ms: int = 100,
) -> tuple[Path, Path]:
    """A robot config, a robot motion and a passing report for them; returns (motion path, config path).

    The report's start pose is every joint at 0 (``start_pose="zero"``: where a fresh emulated bus and
    the default fake bus start) or the motion's first frame (``"first"``)."""
    config_path = write_robot_config(folder, joints=joints, playback=playback, watchdog_ms=watchdog_ms)
    config = load_robot_config(config_path)
    motion = make_robot_motion(config, duration)
    motion_path = save_motion(motion, folder / "robot_motion.npz")
    pose = None
    if start_pose == "first":
        pose = {n: float(q) for n, q in zip(config.joint_names, motion.joint_positions[0], strict=True)}
    write_report(motion_path, config_path, start_pose=pose)
    return Path(motion_path), config_path


class Health(NamedTuple):
    hardware_error: np.ndarray
    temperature_c: np.ndarray
    voltage_v: np.ndarray


class InMemoryFakeBus:
    """A test double for ``DynamixelBus``: clamps like the real one, present moves toward goal.

    ``alpha`` is the fraction of the remaining distance covered per read (1 = instant).
    ``on_read(call_index)`` may raise to inject faults; ``hardware_error`` / ``temperature_c`` set health.
    """

    def __init__(self, config: RobotConfig, alpha: float = 1.0, start: np.ndarray | None = None) -> None:
        self.config = config
        self.alpha = alpha
        n = len(config.joint_names)
        self.present = np.zeros(n) if start is None else np.array(start, float)
        self.goal = self.present.copy()
        self.goals: list[np.ndarray] = []
        self.events: list[tuple[str, Any]] = []
        self.torque = False
        self.watchdog_ms = 0
        self.is_open = False
        self.reads = 0
        self.on_read: Callable[[int], None] | None = None
        self.on_write: Callable[[int], None] | None = None
        self.hardware_error = np.zeros(n, np.int64)
        self.temperature_c = np.full(n, 40.0)
        self.mismatch: str | None = None
        self.frozen = np.zeros(n, bool)

    def open(self) -> None:
        self.is_open = True
        self.events.append(("open", None))

    def close(self, torque_off: bool = True) -> None:
        if torque_off:
            self.torque = False
        self.is_open = False
        self.events.append(("close", torque_off))

    def verify(self) -> None:
        if self.mismatch:
            raise ServoMismatchError(self.mismatch)

    def configure(self) -> None:
        self.events.append(("configure", None))

    def set_torque(self, on: bool) -> None:
        self.torque = bool(on)
        self.events.append(("torque", bool(on)))

    def set_watchdog(self, ms: int) -> None:
        self.watchdog_ms = int(ms)
        self.events.append(("watchdog", int(ms)))

    def write_goal_positions(self, q: np.ndarray) -> np.ndarray:
        if self.on_write is not None:
            self.on_write(len(self.goals))
        q = np.asarray(q, float)
        clamped = np.clip(q, self.config.lower, self.config.upper)
        self.goal = clamped
        self.goals.append(clamped.copy())
        return clamped != q

    def read_present_positions(self) -> np.ndarray:
        self.reads += 1
        if self.on_read is not None:
            self.on_read(self.reads)
        if self.torque:
            move = ~self.frozen & (self.hardware_error == 0)
            self.present[move] += self.alpha * (self.goal[move] - self.present[move])
        return self.present.copy()

    def read_health(self) -> Health:
        return Health(self.hardware_error.copy(), self.temperature_c.copy(), np.full(len(self.present), 12.0))


def raise_comm(message: str = "no status packet from servo 3") -> None:
    raise CommError(message)


class SplitFakeBus(InMemoryFakeBus):
    """The fake with ``DynamixelBus``'s split streaming calls; ``calls`` records their order."""

    def __init__(self, config: RobotConfig, alpha: float = 1.0, start: np.ndarray | None = None) -> None:
        super().__init__(config, alpha, start)
        self.calls: list[str] = []
        self._read_requested = False

    def prepare_goals(self, q: np.ndarray) -> np.ndarray:
        self.calls.append("prepare")
        return np.array(q, float)

    def send_goals(self, goals: np.ndarray, read_positions: bool = False) -> np.ndarray:
        self.calls.append("send+read" if read_positions else "send")
        clamped = self.write_goal_positions(goals)
        self._read_requested = read_positions
        return clamped

    def collect_positions(self) -> np.ndarray:
        if not self._read_requested:
            raise AssertionError("collect_positions() without a read requested by send_goals()")
        self._read_requested = False
        self.calls.append("collect")
        return self.read_present_positions()


class VirtualTime:
    """A clock for plays on the in-memory fake bus: a sleep moves it on at once and every read by ``read_ns``
    (default a microsecond, about what a read of the real clock costs, so a spin ends), so a play takes a
    fraction of its duration. The fake bus answers at once, so what a play does in time is all it changes;
    the emulated bus's tests keep real time."""

    def __init__(self, read_ns: int = 1_000) -> None:
        self.ns = 0
        self.read_ns = read_ns

    def now_ns(self) -> int:
        self.ns += self.read_ns
        return self.ns

    def sleep(self, seconds: float) -> None:
        self.ns += max(0, round(seconds * 1e9))

    @property
    def source(self) -> TimeSource:
        return TimeSource(self.now_ns, self.sleep)


def quiet_options(**kw: Any) -> PlaybackOptions:
    """Playback options for tests: no output, no prompt, a 0.05 s hold at the end, on a virtual clock
    (``VirtualTime``; pass ``time_source=REAL_TIME`` for the wall clock)."""
    kw.setdefault("time_source", VirtualTime().source)
    kw.setdefault("quiet", True)
    kw.setdefault("hold_last_s", 0.05)
    kw.setdefault("out", lambda m: None)
    return PlaybackOptions(**kw)
