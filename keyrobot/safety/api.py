"""The library entry point of the dry-run: ``dry_run(motion_path, robot_config, options) -> report``.

``run_once`` (``keyrobot.safety.run``) makes the nominal run; ``keyrobot.safety.robust`` repeats it on
perturbed models; this module puts both into the report. Neither of those imports this one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from keyrobot.robot_config import RobotConfig
from keyrobot.safety.checks.balance import phase_table
from keyrobot.safety.options import DryRunOptions
from keyrobot.safety.report import build_report
from keyrobot.safety.robust import run_robust, variant_count
from keyrobot.safety.run import DryRun, evaluate, resolve_config, run_once

__all__ = ["DryRun", "dry_run", "dry_run_full", "evaluate", "resolve_config", "run_once", "warnings"]


def warnings(run: DryRun) -> list[str]:
    """Things worth knowing that do not fail the dry-run (the report's ``warnings``)."""
    out = []
    if run.trace.placement.lift > 0:
        out.append(f"the first frame was raised {1000 * run.trace.placement.lift:.1f} mm onto its supports")
    return out


def start_record(run: DryRun) -> dict[str, Any]:
    """The report's ``start`` block: the procedure and the pose the soft start begins from (what ``play``
    holds the measured pose to), the settle and the ramp as streamed."""
    trace, rate = run.trace, 1.0 / float(run.trace.command_t[1] - run.trace.command_t[0])
    pose = trace.start_pose if trace.start_pose is not None else trace.command_q[0]
    return {
        "procedure": trace.start,
        "pose": {name: round(float(q), 9) for name, q in zip(run.scene.joint_names, pose, strict=True)},
        "settle_s": round(trace.settle_rows / rate, 9),
        "soft_start_s": round(trace.ramp_rows / rate, 9),
        "soft_start": "keyrobot.streaming.soft_start from the start pose (clamped to the limits) to the first frame",
    }


def dry_run_full(
    motion_path: str | Path,
    robot_config: str | Path | RobotConfig | None = None,
    options: DryRunOptions | None = None,
) -> tuple[dict[str, Any], DryRun]:
    """The report and the run behind it (for plots, video and the viewer).

    The robust variants run unless ``options.robust`` is 0 (default: the config's ``robust_variants``);
    a sweep below the config's ``min_robust_pass_rate`` fails the verdict (``failed`` names ``robust``).
    """
    options = options or DryRunOptions()
    run = run_once(motion_path, robot_config, options)
    report = build_report(run.motion_path, run.config, run.results, options.settings())
    report["thresholds"] = run.thresholds.as_dict()
    report["start"] = start_record(run)
    report["balance_phases"] = phase_table(run.context)
    report["warnings"] = warnings(run)
    from keyrobot.safety.checks.support import support_rows

    # the plan's force per contact (the retarget's equilibrium test) beside what the simulation measured
    report["planned_support"] = [{k: v for k, v in row.items() if k != "row"} for row in support_rows(run.context)]
    if variant_count(run, options):
        report["robust"] = run_robust(run, options)
        if not report["robust"]["passed"]:
            report["verdict"] = "fail"
            report["failed"].append("robust")
    return report, run


def dry_run(
    motion_path: str | Path,
    robot_config: str | Path | RobotConfig | None = None,
    options: DryRunOptions | None = None,
) -> dict[str, Any]:
    """Dry-run a robot motion in MuJoCo and return the report dict (``docs/interfaces.md``).

    ``robot_config`` is a path, a shipped name or a loaded config; by default the one
    the motion was made for (its provenance). Raises ``InputError`` (or a subclass) for
    bad input; an unsafe motion is not an error here: the report's ``verdict`` is ``"fail"``.
    """
    return dry_run_full(motion_path, robot_config, options)[0]
