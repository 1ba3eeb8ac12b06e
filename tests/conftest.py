"""Shared fixtures: small motions and robot configs built in temporary folders."""

from __future__ import annotations

import contextlib
import fcntl
import io
import json
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from keyrobot.motion import Motion

# The robust sweep on one thread per worker (read when a sweep starts): pytest-xdist already runs a worker per
# core, and a sweep on both cores beside the twin's real-time physics starved it until a status packet timed out.
os.environ.setdefault("KEYROBOT_THREADS", "1")


def make_motion(frames: int = 5, joints: int = 3, kind: str = "character") -> Motion:
    """A small valid motion with two effectors and a ground target."""
    times = np.arange(frames) / 100.0
    targets = np.full((frames, 2), -1, np.int32)
    targets[:, 0] = 0
    return Motion(
        kind=kind,  # type: ignore[arg-type]
        fps=100.0,
        joint_names=tuple(f"j{i}" for i in range(joints)),
        times=times,
        joint_positions=np.linspace(0, 1, frames * joints).reshape(frames, joints),
        root_position=np.tile([0.0, 0.0, 0.9], (frames, 1)),
        root_orientation=np.tile([1.0, 0.0, 0.0, 0.0], (frames, 1)),
        contact_names=("l_foot", "r_foot"),
        target_names=("ground",),
        contact_targets=targets,
        provenance={"tool_version": "test"},
        metadata={"scene": {"objects": []}},
    )


@pytest.fixture
def motion() -> Motion:
    return make_motion()


@pytest.fixture(name="make_motion")
def make_motion_fixture():
    """The ``make_motion`` factory, for tests that need motions of other shapes."""
    return make_motion


@pytest.fixture(scope="session")
def once_per_run(tmp_path_factory: pytest.TempPathFactory) -> Callable[..., Path | None]:
    """``once_per_run(key, fill, wait=True)`` -> a folder every pytest-xdist worker of the run shares, filled by
    ``fill(folder)``: the first worker to ask fills it under a file lock (one asking meanwhile waits, or with
    ``wait=False`` gets None), the others only read it. An expensive result is computed once per run.
    """
    root = tmp_path_factory.getbasetemp()
    root = root.parent if os.environ.get("PYTEST_XDIST_WORKER") else root  # the parent of the workers' folders

    def get(key: str, fill: Callable[[Path], object], wait: bool = True) -> Path | None:
        """The folder, once filled; None without ``wait`` when another worker is filling it now."""
        folder, done = root / key, root / f"{key}.done"  # done is written once fill has returned
        with (root / f"{key}.lock").open("w") as lock:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX if wait else fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                return None
            if not done.is_file():
                folder.mkdir(exist_ok=True)
                fill(folder)
                done.touch()
        return folder

    return get


@pytest.fixture(scope="session")
def shipped_pipeline(once_per_run: Callable[..., Path | None]):
    """``get(name, wait=True)`` -> (character path, robot motion path, retarget report) of a shipped scenario
    (None without ``wait`` while another worker computes it).

    Synthesised, saved, loaded and retargeted onto the OP3 the way the CLI does it, once per test run
    (``once_per_run``: the first pytest-xdist worker to ask computes it, the others load its files).
    """
    from keyrobot.motion import load_motion, save_motion
    from keyrobot.planning.scenario import load_scenario
    from keyrobot.planning.synthesize import synthesize
    from keyrobot.retarget import RetargetOptions, retarget
    from keyrobot.robot_config import load_robot_config

    cache: dict[str, tuple[Path, Path, dict]] = {}

    def get(name: str, wait: bool = True) -> tuple[Path, Path, dict] | None:
        if name not in cache:

            def fill(folder: Path) -> None:
                character = save_motion(synthesize(load_scenario(name)).motion, folder / "motion.npz")
                robot_motion, report = retarget(
                    load_motion(character), load_robot_config("op3"), RetargetOptions(input_path=character)
                )
                save_motion(robot_motion, folder / "robot_motion.npz")
                (folder / "report.json").write_text(json.dumps(report))

            folder = once_per_run("shipped-" + name.replace("/", "+"), fill, wait)  # op3/chair_sit -> op3+chair_sit
            if folder is None:
                return None
            report = json.loads((folder / "report.json").read_text())
            cache[name] = (folder / "motion.npz", folder / "robot_motion.npz", report)
        return cache[name]

    return get


@dataclass
class DemoRun:
    """What ``keyrobot demo --scenario chair_stand`` left: its folder, exit code, stdout and the videos it asked for."""

    out: Path
    code: int
    stdout: str
    videos: list[tuple[object, Path]] = field(default_factory=list)  # (the dry-run, path) per write_video call
    twin_videos: list[tuple[int, Path]] = field(default_factory=list)  # (frames, path) per write_twin_video call


@pytest.fixture(scope="session")
def shipped_demo(tmp_path_factory: pytest.TempPathFactory) -> DemoRun:
    """The demo of chair_stand (synth, retarget, dry-run, play on the emulated bus, then on the twin), run once.

    Shared by tests/test_demo.py and tests/twin/test_play_twin.py (both in the wall-clock group, one worker), which
    checked one run each of the same pipeline and twin play. op3.toml under a 500 ms bus watchdog: in a fresh-clone
    CI run on 2 cores (2026-12-18) the twin's play beside CPU-bound tests went 100 ms without a write and the
    watchdog stopped it; the watchdog's trip has its own tests (tests/playback, tests/twin). The video writers are
    stubbed (they record the call and write an empty file): rendering costs more than the rest of the demo and is
    tested in tests/safety/test_cli.py, tests/twin/test_play_twin.py and by the README's commands.
    """
    from keyrobot.cli import main
    from keyrobot.resources import robot_config_path
    from keyrobot.robot_config import load_robot_config

    out = tmp_path_factory.mktemp("demo")
    text = robot_config_path("op3").read_text()
    mjcf = load_robot_config("op3").mjcf_path
    config = text.replace('mjcf = "../../sim/robots/op3/op3.xml"', f'mjcf = "{mjcf}"').replace(
        "watchdog_ms = 100", "watchdog_ms = 500"
    )
    assert str(mjcf) in config and "watchdog_ms = 500" in config
    path = tmp_path_factory.mktemp("config") / "op3.toml"
    path.write_text(config)
    run = DemoRun(out=out, code=-1, stdout="")

    def record_video(dry_run: object, video: str | Path) -> Path:
        run.videos.append((dry_run, Path(video)))
        Path(video).write_bytes(b"")
        return Path(video)

    def record_twin_video(model: object, base_body: str, times: np.ndarray, qpos: np.ndarray, video: str | Path) -> Path:
        run.twin_videos.append((len(times), Path(video)))
        Path(video).write_bytes(b"")
        return Path(video)

    stdout = io.StringIO()
    with pytest.MonkeyPatch.context() as patch, contextlib.redirect_stdout(stdout):
        patch.setattr("keyrobot.safety.video.write_video", record_video)
        patch.setattr("keyrobot.twin.video.write_twin_video", record_twin_video)
        run.code = main(["demo", "--scenario", "chair_stand", "--out", str(out), "--robot", str(path)])
    run.stdout = stdout.getvalue()
    print(run.stdout, end="")  # into pytest's capture of the setup too, shown when a test of it fails
    return run


# Modules whose tests stream at a fixed rate against a servo process that keeps wall-clock time (the emulated
# bus, the physics twin), or that render with llvmpipe on every core. They share one pytest-xdist worker, one
# after another: two of them side by side on a 2-core machine starved each other until slots were skipped or a
# bus watchdog tripped (5 of 7 fresh-clone runs of the fourth session failed so, each on a different test).
WALL_CLOCK_GROUP = "wall-clock"
WALL_CLOCK_MODULES = (
    "tests/twin/test_play_twin.py",
    "tests/twin/test_cli_twin.py",
    "tests/twin/test_faults_twin.py",
    "tests/twin/test_sdk_physics.py",
    "tests/playback/test_emulator.py",
    "tests/playback/test_port_faults.py",
    "tests/playback/test_realtime.py",
    "tests/playback/test_pipeline.py",
    "tests/test_demo.py",
    "tests/test_readme_play.py",
    "tests/safety/test_cli.py",
    "tests/hardware/test_hardware.py",
    "tests/playback/test_clock.py",
    "tests/dynamixel/test_bus.py",  # its scan pings each id once: beside CPU-bound tests a reply came late (2026-12-18)
)


# A wall-clock test that fails is run once more (pytest-rerunfailures; the summary counts it as "rerun"). They
# stream to an emulated bus in real time, and the CI VM stalls now and then: one CI run lost a test to 4
# unanswered torque writes (136 ms without a status packet), and on the same VM, idle, the playback docstring
# example tripped its host-side 100 ms watchdog check in 3 of 8 runs in one minute and 0 of 31 in the next ten
# (no goal written for longer than the servos' Bus Watchdog: the right stop on hardware). A failure that
# repeats is still a failure.
WALL_CLOCK_RERUNS = 1


# Wall-clock modules that use what a test on the other worker computes (``once_per_run``): they run last in
# the group, so that work is done by then, beside this group rather than in it.
WALL_CLOCK_LAST = ("tests/test_readme_play.py", "tests/twin/test_play_twin.py")


def _runs_against_the_wall_clock(item: pytest.Item) -> bool:
    return item.nodeid.split("::")[0] in WALL_CLOCK_MODULES


def _uses_module_fixture(item: pytest.Item) -> bool:
    info = getattr(item, "_fixtureinfo", None)
    defs = getattr(info, "name2fixturedefs", {}) if info is not None else {}
    return any(chain and chain[-1].scope == "module" for chain in defs.values())


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Scheduling for pytest-xdist (``--dist loadgroup``, pyproject.toml), the same in a serial run.

    - The wall-clock modules (``WALL_CLOCK_MODULES``) are one group, run first, on one worker; those in
      ``WALL_CLOCK_LAST`` at its end. Each of their tests gets ``WALL_CLOCK_RERUNS`` reruns on failure.
    - A module with a module-scoped fixture is one ``xdist_group`` (unless it names its own), so the
      fixture is built once and its tests see the state they would in a serial run.
    - Units (a group, else a test) holding a test marked ``slow`` run first, the longest first
      (``slow(seconds=N)``: about N s on a quiet machine), so they start at once instead of
      ending the run on one worker.
    """

    for item in items:
        if _runs_against_the_wall_clock(item):
            item.add_marker(pytest.mark.xdist_group(WALL_CLOCK_GROUP), append=False)
            if item.get_closest_marker("flaky") is None:
                item.add_marker(pytest.mark.flaky(reruns=WALL_CLOCK_RERUNS))
        elif item.get_closest_marker("xdist_group") is None and _uses_module_fixture(item):
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::")[0]))

    def unit(item: pytest.Item) -> str:  # what loadgroup hands a worker at once: a group, else one test
        group = item.get_closest_marker("xdist_group")
        if group is None:
            return item.nodeid
        return str(group.args[0] if group.args else group.kwargs.get("name", "default"))

    weight: dict[str, float] = {WALL_CLOCK_GROUP: float("inf")}  # the longest unit: it starts first
    for item in items:
        for mark in item.iter_markers("slow"):
            weight[unit(item)] = max(weight.get(unit(item), 0.0), float(mark.kwargs.get("seconds", 1.0)))
    items.sort(key=lambda item: (-weight.get(unit(item), 0.0), item.nodeid.split("::")[0] in WALL_CLOCK_LAST))
