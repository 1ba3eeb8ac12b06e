"""Retargeted motions shared by the retarget tests (each is computed once per session)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from keyrobot.motion import load_motion, save_motion
from keyrobot.retarget import retarget
from keyrobot.robot_config import RobotConfig, load_robot_config
from tests.retarget.support import march_motion, squat_motion, with_hand_on_ground


@pytest.fixture(scope="session")
def op3() -> RobotConfig:
    return load_robot_config("op3")


@pytest.fixture(scope="session")
def retargeted(op3: RobotConfig, once_per_run) -> dict:
    """name -> (character motion, robot motion, report) for the built-in test motions.

    Retargeted once per run (``once_per_run``, tests/conftest.py) and loaded from its files: the tests that use
    it are not kept on one worker, and each worker retargeting them again cost 10-20 s of a suite run.
    """
    characters = {
        "squat": squat_motion(),
        "march": march_motion(),
        "hand_on_ground": with_hand_on_ground(squat_motion(), 1.0, 2.0),
    }

    def fill(folder: Path) -> None:
        for name, motion in characters.items():
            robot_motion, report = retarget(motion, op3)
            save_motion(robot_motion, folder / f"{name}.npz")
            (folder / f"{name}.report.json").write_text(json.dumps(report))

    folder = once_per_run("retargeted", fill)
    return {
        name: (motion, load_motion(folder / f"{name}.npz"), json.loads((folder / f"{name}.report.json").read_text()))
        for name, motion in characters.items()
    }


SHIPPED = ("chair_sit", "chair_stand", "box_step_up", "bicycle_mount", "ladder_climb")


@pytest.fixture(scope="session")
def shipped(shipped_pipeline) -> dict:
    """name -> (character motion, robot motion, report) for the shipped scenarios (synth, then retarget),
    from ``shipped_pipeline`` (tests/conftest.py: once per run, shared by the workers and tests/integration)."""
    for name in SHIPPED:  # first those no other worker is computing now, so two workers asking split the work
        shipped_pipeline(name, wait=False)
    out = {}
    for name in SHIPPED:
        character, robot_motion, report = shipped_pipeline(name)
        out[name] = (load_motion(character), load_motion(robot_motion), report)
    return out
