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
