"""Fixtures for the twin's tests: the OP3 config, a copy without the bus watchdog, small robot motions.

The watchdog-free copy exists for the play tests only: on a loaded CI machine the host can stall for
longer than the 100 ms watchdog, which stops the servos (on the twin as on hardware) and would turn a
physics test into a scheduling test. Everything else in it is op3.toml.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

pytest.importorskip("mujoco")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "safety"))

from keyrobot.resources import robot_config_path
from keyrobot.robot_config import RobotConfig, load_robot_config


@pytest.fixture(scope="session")
def op3() -> RobotConfig:
    return load_robot_config("op3")


@pytest.fixture(scope="session")
def op3_no_watchdog(tmp_path_factory: pytest.TempPathFactory, op3: RobotConfig) -> RobotConfig:
    """op3.toml with ``watchdog_ms = 0`` and its MJCF path made absolute."""
    text = robot_config_path("op3").read_text()
    text = text.replace('mjcf = "../../sim/robots/op3/op3.xml"', f'mjcf = "{op3.mjcf_path}"')
    text = text.replace("watchdog_ms = 100", "watchdog_ms = 0")
    assert str(op3.mjcf_path) in text and "watchdog_ms = 0" in text
    path = tmp_path_factory.mktemp("config") / "op3.toml"
    path.write_text(text)
    return load_robot_config(path)


@pytest.fixture(scope="session")
def twin_scene(once_per_run, op3_no_watchdog: RobotConfig):
    """``get(name)`` -> (robot motion path, dry-run report) of a robot-scale scene: synth, retarget onto
    ``op3_no_watchdog`` and the dry-run with its robust sweep (the report written beside the motion), once per
    test run (``once_per_run``). tests/twin/test_twin_scenes.py asks first, on a CPU-bound worker, so the twin's
    wall-clock plays (tests/twin/test_play_twin.py) only stream; every worker's copy of the config has the same
    bytes, so the report's hash binds each."""
    import json

    from keyrobot.motion import load_motion, save_motion
    from keyrobot.planning.scenario import load_scenario
    from keyrobot.planning.synthesize import synthesize
    from keyrobot.retarget import RetargetOptions, retarget
    from keyrobot.safety import dry_run, write_report

    def get(name: str) -> tuple[Path, dict]:
        def fill(folder: Path) -> None:
            character = save_motion(synthesize(load_scenario(name)).motion, folder / "motion.npz")
            robot_motion, _ = retarget(load_motion(character), op3_no_watchdog, RetargetOptions(input_path=character))
            path = save_motion(robot_motion, folder / "robot_motion.npz")
            report = dry_run(path, op3_no_watchdog)
            write_report(report, folder / "robot_motion.report.json")
            (folder / "verdict.json").write_text(json.dumps(report))

        folder = once_per_run("twin-scene-" + name.replace("/", "+"), fill)
        assert folder is not None
        return folder / "robot_motion.npz", json.loads((folder / "verdict.json").read_text())

    return get
