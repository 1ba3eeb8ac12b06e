"""Retargeted motions shared by the retarget tests (each is computed once per session)."""

from __future__ import annotations

import pytest

from keyrobot.motion import load_motion
from keyrobot.retarget import retarget
from keyrobot.robot_config import RobotConfig, load_robot_config
from tests.retarget.support import march_motion, squat_motion, with_hand_on_ground


@pytest.fixture(scope="session")
def op3() -> RobotConfig:
    return load_robot_config("op3")


@pytest.fixture(scope="session")
def retargeted(op3: RobotConfig) -> dict:
    """name -> (character motion, robot motion, report) for the built-in test motions."""
    out = {}
    for name, motion in (
        ("squat", squat_motion()),
        ("march", march_motion()),
        ("hand_on_ground", with_hand_on_ground(squat_motion(), 1.0, 2.0)),
    ):
        robot_motion, report = retarget(motion, op3)
        out[name] = (motion, robot_motion, report)
    return out


SHIPPED = ("chair_sit", "chair_stand", "box_step_up", "bicycle_mount", "ladder_climb")


@pytest.fixture(scope="session")
def shipped(shipped_pipeline) -> dict:
    """name -> (character motion, robot motion, report) for the shipped scenarios (synth, then retarget),
    from ``shipped_pipeline`` (tests/conftest.py: once per run, shared by the workers and tests/integration)."""
    out = {}
    for name in SHIPPED:
        character, robot_motion, report = shipped_pipeline(name)
        out[name] = (load_motion(character), load_motion(robot_motion), report)
    return out
