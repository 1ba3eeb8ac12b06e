"""One nominal dry-run: load, build the scene, simulate, check (``run_once``), and the record of it."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from keyrobot.errors import ConfigError
from keyrobot.motion import Motion, load_motion
from keyrobot.robot_config import RobotConfig
from keyrobot.safety.checks import ALL_CHECKS, CheckResult
from keyrobot.safety.config_source import config_for_motion
from keyrobot.safety.context import Context
from keyrobot.safety.options import DryRunOptions
from keyrobot.safety.runner import Trace, simulate
from keyrobot.safety.scene import Scene, build_scene
from keyrobot.safety.thresholds import Thresholds, load_thresholds


@dataclass
class DryRun:
    """Everything one dry-run produced: inputs, scene, trace, context and check results."""

    motion_path: Path
    motion: Motion
    config: RobotConfig
    thresholds: Thresholds
    scene: Scene
    trace: Trace
    context: Context
    results: list[CheckResult]


def resolve_config(motion: Motion, robot_config: str | Path | RobotConfig | None, source: str) -> RobotConfig:
    """The robot config the motion was made for (``config_for_motion``); its joints must be the motion's."""
    config = config_for_motion(motion, robot_config, source)
    missing = [n for n in config.joint_names if n not in motion.joint_names]
    extra = [n for n in motion.joint_names if n not in config.joint_names]
    if missing or extra:
        raise ConfigError(
            f"robot config {config.path} does not match the joints of {source}: "
            f"missing in the motion: {', '.join(missing) or 'none'}; unknown to the config: {', '.join(extra) or 'none'}"
        )
    return config


def evaluate(ctx: Context) -> list[CheckResult]:
    """Run every check over a recorded run."""
    return [check().evaluate(ctx) for check in ALL_CHECKS]


def run_once(
    motion_path: str | Path,
    robot_config: str | Path | RobotConfig | None = None,
    options: DryRunOptions | None = None,
) -> DryRun:
    """Load, build the scene, simulate and check; returns the pieces (for plots, video and robust variants)."""
    options = options or DryRunOptions()
    motion_path = Path(motion_path)
    motion = load_motion(motion_path, kind="robot")
    config = resolve_config(motion, robot_config, str(motion_path))
    thresholds = load_thresholds(config.section("safety"), options.thresholds, str(config.path))
    scene = build_scene(config, motion.metadata.get("scene"), thresholds.floor_friction)
    trace = simulate(
        scene,
        motion,
        config,
        start=options.start,
        rate_hz=options.rate_hz,
        timestep=options.timestep,
        settle=thresholds.settle_time,
        tail=thresholds.tail_time,
    )
    ctx = Context(trace, scene, motion, config, thresholds)
    return DryRun(motion_path, motion, config, thresholds, scene, trace, ctx, evaluate(ctx))
