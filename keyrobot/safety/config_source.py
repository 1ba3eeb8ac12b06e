"""Which robot config a motion is dry-run (and played) with: the very one it was made for.

A robot motion records the robot config it was retargeted with: its path
(``provenance["robot_config"]``) and SHA-256 (``metadata["robot"]["config_sha256"]``, or
``provenance["inputs"][path]``). Without an explicit config that recorded file is used; a
missing file or one whose bytes changed is bad input (exit 2), never replaced by a shipped
config of the same name. An explicit config must have the recorded SHA-256 too. No MuJoCo here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from keyrobot.errors import ConfigError, InputError
from keyrobot.robot_config import RobotConfig, load_robot_config


def recorded_config(motion: Any) -> tuple[str | None, str | None]:
    """(path, SHA-256) of the robot config ``motion`` was made for, each None when not recorded."""
    provenance = motion.provenance if isinstance(motion.provenance, dict) else {}
    path = provenance.get("robot_config")
    path = str(path) if isinstance(path, str | Path) and str(path) else None
    robot = (motion.metadata or {}).get("robot") or {}
    sha = robot.get("config_sha256") if isinstance(robot, dict) else None
    inputs = provenance.get("inputs")
    if not sha and path and isinstance(inputs, dict):
        sha = inputs.get(path)
    return path, (str(sha) if sha else None)


def config_for_motion(motion: Any, spec: str | Path | RobotConfig | None, source: str) -> RobotConfig:
    """The robot config to dry-run or play ``motion`` with: ``spec`` when given, else the recorded one.

    Raises:
        InputError: no config recorded and none given, or the recorded file is gone.
        ConfigError: the config's SHA-256 differs from the one the motion was made with.
    """
    path, sha = recorded_config(motion)
    if isinstance(spec, RobotConfig):
        config = spec
    elif spec is not None:
        config = load_robot_config(spec)
    elif path is None:
        raise InputError(
            f"{source}: its provenance names no robot config (provenance.robot_config); pass --robot CONFIG"
        )
    elif not Path(path).is_file():
        raise InputError(
            f"{source}: the robot config it was made for, {path}, does not exist; pass --robot with that "
            f"config (SHA-256 {str(sha)[:12]}...), or retarget the motion again"
        )
    else:
        config = load_robot_config(Path(path))
    if sha and config.sha256 != sha:
        raise ConfigError(
            f"{source} was made with robot config {path or '?'} of SHA-256 {sha[:12]}..., but {config.path} has "
            f"SHA-256 {config.sha256[:12]}...: its limits may not be the ones the motion was made for; "
            "retarget the motion with this config, or pass --robot with the config it was made for"
        )
    return config
