"""The library entry point of the dry-run: ``dry_run(motion_path, robot_config, options) -> report``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from keyrobot.errors import ConfigError, InputError
from keyrobot.motion import Motion, load_motion
from keyrobot.robot_config import RobotConfig, load_robot_config
from keyrobot.safety.checks import ALL_CHECKS, CheckResult
from keyrobot.safety.context import Context
from keyrobot.safety.options import STARTS, DryRunOptions
from keyrobot.safety.report import build_report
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
    """The robot config given, or the one the motion names; its joints must be the motion's."""
    if isinstance(robot_config, RobotConfig):
        config = robot_config
    elif robot_config is not None:
        config = load_robot_config(robot_config)
    else:
        name = (motion.metadata.get("robot") or {}).get("name")
        if not name:
            raise InputError(f"{source}: metadata has no robot name; pass --robot CONFIG")
        config = load_robot_config(str(name))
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
    if options.start not in STARTS:
        raise InputError(f"start '{options.start}' is unknown; allowed: {', '.join(STARTS)}")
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


def warnings(run: DryRun) -> list[str]:
    """Things worth knowing that do not fail the dry-run (the report's ``warnings``)."""
    out = []
    recorded = (run.motion.metadata.get("robot") or {}).get("config_sha256")
    if recorded and recorded != run.config.sha256:
        out.append(
            f"the motion was made with a robot config of SHA-256 {recorded[:12]}..., the dry-run used "
            f"{run.config.path} ({run.config.sha256[:12]}...): limits may differ from the ones it was made for"
        )
    if not run.motion.metadata.get("quasi_static"):
        out.append("the motion has no 'quasi_static' intervals: balance was checked over the whole run")
    return out


def dry_run_full(
    motion_path: str | Path,
    robot_config: str | Path | RobotConfig | None = None,
    options: DryRunOptions | None = None,
) -> tuple[dict[str, Any], DryRun]:
    """The report and the run behind it (for plots, video and the viewer)."""
    options = options or DryRunOptions()
    run = run_once(motion_path, robot_config, options)
    report = build_report(run.motion_path, run.config, run.results, options.settings())
    report["warnings"] = warnings(run)
    from keyrobot.safety.checks.support import support_rows

    # the plan's force per contact (the retarget's equilibrium test) beside what the simulation measured
    report["planned_support"] = [{k: v for k, v in row.items() if k != "row"} for row in support_rows(run.context)]
    if options.robust:
        from keyrobot.safety.robust import run_robust

        report["robust"] = run_robust(run, options)
    return report, run


def dry_run(
    motion_path: str | Path,
    robot_config: str | Path | RobotConfig | None = None,
    options: DryRunOptions | None = None,
) -> dict[str, Any]:
    """Dry-run a robot motion in MuJoCo and return the report dict (``docs/interfaces.md``).

    ``robot_config`` is a path, a shipped name or a loaded config; by default the
    one the motion names (``metadata["robot"]["name"]``). Raises ``InputError`` (or
    a subclass) for bad input; an unsafe motion is not an error here: the
    report's ``verdict`` is ``"fail"``.
    """
    return dry_run_full(motion_path, robot_config, options)[0]
