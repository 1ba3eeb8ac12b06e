"""The safety gate: play only what a passing dry-run report says was simulated, exactly.

A report binds itself to one motion file and one robot configuration file by the SHA-256
of their bytes (``docs/interfaces.md``). The gate refuses (:class:`~keyrobot.errors.GateRefusedError`,
exit 3), with one line naming what differs, unless

* the verdict is ``pass`` and both hashes match (the motion's hash is taken of the very bytes
  playback then loads: pass ``motion_bytes``);
* every threshold the report was made at is at least as strict as the robot config's ``[safety]``
  value, each in its safe direction (``keyrobot.safety.thresholds.SPECS``), in the report's
  ``thresholds`` block and in each check's own ``threshold``;
* the report streamed at the rate playback streams, at the validated physics step, with a start
  procedure that states the pose its soft start began from (``start.pose``); playback holds the
  measured pose to it (:meth:`GateDecision.check_start_pose`);
* it holds a robust sweep of at least the config's ``robust_variants`` with a pass rate of at least
  ``min_robust_pass_rate`` (or a stricter one asked for), unless the caller waived it with an explicit 0.

Only JSON and TOML are read here: no simulator is imported.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from keyrobot.errors import GateRefusedError, InputError
from keyrobot.motion import sha256_file
from keyrobot.robot_config import RobotConfig, load_robot_config
from keyrobot.safety.options import DEFAULT_TIMESTEP, STARTS
from keyrobot.safety.thresholds import CHECK_THRESHOLD_KEYS, SPECS, config_thresholds, looser_than

REPORT_KIND = "keyrobot.dryrun_report"
REPORT_SCHEMA_VERSION = 1


@dataclass(frozen=True)
class GateDecision:
    """The outcome of a passing gate (a refusal raises instead).

    ``skipped`` is true only when the expert override was used; then ``report`` may be None.
    ``start_pose`` (joint -> rad) is the pose the report's soft start began from and
    ``start_tolerance`` [rad] how far a measured joint may be from it; ``robust_waived`` records an
    explicit ``--min-robust-pass-rate 0``; ``required_pass_rate`` the pass rate that was enforced.
    """

    motion_path: Path
    motion_sha256: str
    robot_config_sha256: str
    report_path: Path | None
    report: dict[str, Any] | None
    skipped: bool = False
    start_pose: dict[str, float] = field(default_factory=dict)
    start_tolerance: float = SPECS["start_pose_tolerance"].default
    robust_waived: bool = False
    required_pass_rate: float | None = None
    rate_hz: float | None = None

    @property
    def robust_pass_rate(self) -> float | None:
        """The robust pass rate recorded in the report, or None when no robust run was made."""
        robust = (self.report or {}).get("robust")
        if not isinstance(robust, dict):
            return None
        try:
            return float(robust.get("pass_rate", 0.0))
        except (TypeError, ValueError):
            return 0.0

    def check_start_pose(self, present: np.ndarray, joint_names: tuple[str, ...] | list[str]) -> None:
        """Refuse (exit 3) when a measured joint [rad] is further than ``start_tolerance`` from the report's
        start pose: the soft start from there was never simulated. No-op for a skipped gate."""
        if self.skipped or not self.start_pose:
            return
        present = np.asarray(present, float)
        off = []
        for name, q in zip(joint_names, present, strict=True):
            planned = self.start_pose.get(name)
            if planned is None or not math.isfinite(q) or abs(q - planned) > self.start_tolerance:
                off.append(
                    f"{name} {q:+.3f} (start pose {planned if planned is None else f'{planned:+.3f}'})"
                )
        if off:
            raise GateRefusedError(
                f"the present pose differs from the dry-run's start pose by more than {self.start_tolerance:g} rad "
                f"at {len(off)} joint(s): {', '.join(off)} [rad]; put the robot in its start pose "
                f"(report {self.report_path}, start '{(self.report or {}).get('start', {}).get('procedure')}')"
            )

    def record(self) -> dict[str, Any]:
        """What the playlog keeps of the gate: report, hashes, the enforced robust rate, a waiver."""
        return {
            "skipped": self.skipped,
            "report": str(self.report_path) if self.report_path else None,
            "motion_sha256": self.motion_sha256,
            "robot_config_sha256": self.robot_config_sha256,
            "robust_waived": self.robust_waived,
            "required_robust_pass_rate": self.required_pass_rate,
            "robust_pass_rate": self.robust_pass_rate,
            "rate_hz": self.rate_hz,
            "start_tolerance_rad": self.start_tolerance,
        }


def default_report_path(motion_path: str | Path) -> Path:
    """Where the report of a motion is looked for when none is given.

    ``<motion stem>.report.json`` beside the motion, else ``report.json`` in the same folder;
    when neither exists the first is returned (so messages name the expected file).
    """
    motion_path = Path(motion_path)
    beside = motion_path.with_name(f"{motion_path.stem}.report.json")
    if beside.is_file():
        return beside
    shared = motion_path.with_name("report.json")
    return shared if shared.is_file() else beside


def check_pass_rate_option(value: float | None, option: str = "--min-robust-pass-rate") -> None:
    """``InputError`` (exit 2) unless ``value`` is None or a finite number in [0, 1]."""
    if value is None:
        return
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not (math.isfinite(value) and 0.0 <= value <= 1.0)
    ):
        raise InputError(f"{option} is {value!r}, allowed range [0, 1]")


def _load_report(path: Path) -> dict[str, Any]:
    try:
        report = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise GateRefusedError(
            f"dry-run report {path} is unreadable ({error}); re-run `keyrobot simulate`"
        ) from error
    if not isinstance(report, dict) or report.get("kind") != REPORT_KIND:
        raise GateRefusedError(f"{path} is not a keyrobot dry-run report (kind must be '{REPORT_KIND}')")
    if report.get("schema_version") != REPORT_SCHEMA_VERSION:
        raise GateRefusedError(
            f"dry-run report {path} has schema_version {report.get('schema_version')!r}, "
            f"this keyrobot reads {REPORT_SCHEMA_VERSION}; re-run `keyrobot simulate`"
        )
    return report


def _entry(report: dict[str, Any], key: str) -> dict[str, Any]:
    value = report.get(key)
    return value if isinstance(value, dict) else {}


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return None
    return float(value)


def _failed_checks(report: dict[str, Any]) -> str:
    failed = [c for c in report.get("checks") or [] if isinstance(c, dict) and not c.get("passed", False)]
    if not failed:
        robust = "robust" in (report.get("failed") or [])
        return "; failed: robust sweep below its required pass rate" if robust else ""
    parts = []
    for check in failed[:5]:
        where = f" at {check['where']}" if check.get("where") else ""
        when = f" t={check['time']:.3f} s" if isinstance(check.get("time"), int | float) else ""
        parts.append(
            f"{check.get('name', '?')} (worst {check.get('worst')} {check.get('unit', '')}{where}{when})"
        )
    more = f" and {len(failed) - 5} more" if len(failed) > 5 else ""
    return "; failed checks: " + ", ".join(parts) + more


def _looser_thresholds(report: dict[str, Any], config: RobotConfig) -> list[str]:
    """One phrase per threshold of the report less strict than (or missing against) the config's."""
    reference = config_thresholds(config.section("safety"), str(config.path)).as_dict()
    recorded = report.get("thresholds")
    if not isinstance(recorded, dict):
        return ["the report records no thresholds (made by an older keyrobot?)"]
    out = []
    for key, spec in SPECS.items():
        value = _number(recorded.get(key))
        if value is None:
            out.append(f"threshold {key} is missing")
        elif looser_than(key, value, reference[key]):
            sense = {"max": "above", "min": "below", "exact": "not equal to"}[spec.direction]
            out.append(f"{key} {value:g} {spec.unit} is {sense} the config's {reference[key]:g}".rstrip())
    for check in report.get("checks") or []:
        key = CHECK_THRESHOLD_KEYS.get(check.get("name")) if isinstance(check, dict) else None
        if key is None:
            continue
        value = _number(check.get("threshold"))
        if value is None or looser_than(key, value, reference[key]):
            out.append(f"check {check['name']} was judged at threshold {check.get('threshold')!r}, "
                       f"the config's {key} is {reference[key]:g}")  # fmt: skip
    return out


def _settings_mismatch(report: dict[str, Any], config: RobotConfig, rate_hz: float | None) -> list[str]:
    """Phrases naming each way the report's run differs from what playback will stream."""
    settings, start = _entry(report, "settings"), _entry(report, "start")
    out = []
    rate = _number(settings.get("rate_hz"))
    if rate_hz is not None and (rate is None or abs(rate - rate_hz) > 1e-9):
        out.append(f"the report streamed at {settings.get('rate_hz')!r} Hz, play streams at {rate_hz:g} Hz")
    step = _number(settings.get("timestep"))
    if step is None or abs(step - DEFAULT_TIMESTEP) > 1e-12:
        out.append(f"the report's physics step is {settings.get('timestep')!r} s, the validated one is "
                   f"{DEFAULT_TIMESTEP:g} s")  # fmt: skip
    procedure = start.get("procedure")
    if procedure not in STARTS or procedure != settings.get("start"):
        out.append(f"the report's start procedure {procedure!r} is not one play streams ({', '.join(STARTS)}, "
                   "a soft start from a stated pose)")  # fmt: skip
    pose = start.get("pose")
    if not isinstance(pose, dict) or any(_number(pose.get(n)) is None for n in config.joint_names):
        out.append("the report states no start pose for every joint of the robot config")
    return out


def _robust_problem(
    report: dict[str, Any], config: RobotConfig, asked: float | None
) -> tuple[str | None, float | None, bool]:
    """(refusal or None, enforced pass rate or None, waived) of the robust requirement."""
    if asked == 0:
        return None, None, True
    reference = config_thresholds(config.section("safety"), str(config.path))
    variants = int(reference.robust_variants)
    required = max(float(reference.min_robust_pass_rate), float(asked or 0.0))
    if variants == 0 and asked is None:
        return None, None, False
    robust = report.get("robust")
    if not isinstance(robust, dict):
        return (
            f"the report holds no robust sweep; the robot config asks for {variants} variants with a pass rate "
            f">= {required:g}: re-run `keyrobot simulate` without --robust 0, or pass --min-robust-pass-rate 0 "
            "to play without one (recorded in the playlog)",
            required,
            False,
        )
    count, rate = _number(robust.get("variants")), _number(robust.get("pass_rate"))
    if count is None or count < variants:
        return (
            f"the report's robust sweep has {robust.get('variants')!r} variants, the config asks for >= {variants}",
            required,
            False,
        )
    if rate is None or rate < required - 1e-9:
        return (
            f"robust pass rate {robust.get('pass_rate')!r} is below the required {required:g}",
            required,
            False,
        )
    return None, required, False


def check_gate(
    motion_path: str | Path,
    robot_config: str | Path | RobotConfig,
    report_path: str | Path | None = None,
    min_robust_pass_rate: float | None = None,
    *,
    rate_hz: float | None = None,
    motion_bytes: bytes | None = None,
) -> GateDecision:
    """Check that a passing dry-run report is bound to this motion and robot config and to how play streams.

    Args:
        motion_path: the robot motion ``.npz`` to be played (names it; hashed when ``motion_bytes`` is None).
        robot_config: the robot configuration playback will use (a loaded config or its path).
        report_path: the report; default :func:`default_report_path`.
        min_robust_pass_rate: None = the config's ``min_robust_pass_rate``; a larger value is enforced
            instead; 0 waives the robust requirement (the decision records it).
        rate_hz: the rate playback will stream at; None skips that comparison (library callers that
            stream elsewhere).
        motion_bytes: the motion file's bytes as playback will load them: these are hashed.

    Raises:
        GateRefusedError: with one line naming what differs (exit 3).
        InputError: ``min_robust_pass_rate`` outside [0, 1] (exit 2).
    """
    check_pass_rate_option(min_robust_pass_rate)
    config = robot_config if isinstance(robot_config, RobotConfig) else load_robot_config(robot_config)
    motion_path = Path(motion_path)
    report_path = Path(report_path) if report_path is not None else default_report_path(motion_path)
    if motion_bytes is None and not motion_path.is_file():
        raise GateRefusedError(f"motion file {motion_path} does not exist")
    if not report_path.is_file():
        raise GateRefusedError(
            f"no dry-run report for {motion_path.name}: expected {report_path}; "
            f"run `keyrobot simulate {motion_path}` first (or pass --report, or --simulate-first)"
        )
    report = _load_report(report_path)
    verdict = report.get("verdict")
    if verdict != "pass":
        raise GateRefusedError(
            f"dry-run report {report_path} has verdict {verdict!r}, not 'pass'{_failed_checks(report)}"
        )
    motion_sha = (
        hashlib.sha256(motion_bytes).hexdigest() if motion_bytes is not None else sha256_file(motion_path)
    )
    config_sha = config.sha256
    motion_entry, config_entry = _entry(report, "motion"), _entry(report, "robot_config")
    reported_motion = motion_entry.get("sha256")
    if reported_motion != motion_sha:
        raise GateRefusedError(
            f"dry-run report {report_path} is for another motion file "
            f"({motion_entry.get('path')!r}, sha256 {str(reported_motion)[:12]}...), "
            f"not {motion_path.name} (sha256 {motion_sha[:12]}...): the motion changed since its dry-run; "
            "re-run `keyrobot simulate`"
        )
    reported_config = config_entry.get("sha256")
    if reported_config != config_sha:
        raise GateRefusedError(
            f"dry-run report {report_path} is for another robot config "
            f"({config_entry.get('path')!r}, sha256 {str(reported_config)[:12]}...), "
            f"not {config.path} (sha256 {config_sha[:12]}...); re-run `keyrobot simulate` with this config"
        )
    looser = _looser_thresholds(report, config)
    if looser:
        raise GateRefusedError(
            f"dry-run report {report_path} is less strict than robot config {config.path.name} [safety]: "
            + "; ".join(looser)
        )
    mismatch = _settings_mismatch(report, config, rate_hz)
    if mismatch:
        raise GateRefusedError(
            f"dry-run report {report_path} is not what play will stream: " + "; ".join(mismatch)
        )
    problem, required, waived = _robust_problem(report, config, min_robust_pass_rate)
    if problem:
        raise GateRefusedError(f"dry-run report {report_path}: {problem}")
    pose = {name: float(report["start"]["pose"][name]) for name in config.joint_names}
    tolerance = float(config_thresholds(config.section("safety"), str(config.path)).start_pose_tolerance)
    return GateDecision(
        motion_path, motion_sha, config_sha, report_path, report,
        start_pose=pose, start_tolerance=tolerance, robust_waived=waived, required_pass_rate=required,
        rate_hz=rate_hz,
    )  # fmt: skip


def skipped_gate(
    motion_path: str | Path, robot_config_path: str | Path, motion_bytes: bytes | None = None
) -> GateDecision:
    """A decision for the expert override: records the hashes, marks the gate as skipped."""
    motion_path = Path(motion_path)
    sha = hashlib.sha256(motion_bytes).hexdigest() if motion_bytes is not None else sha256_file(motion_path)
    return GateDecision(motion_path, sha, sha256_file(robot_config_path), None, None, skipped=True)
