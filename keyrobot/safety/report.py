"""The dry-run report (``docs/interfaces.md``): build, write atomically, print as a table."""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import mujoco

from keyrobot import __version__
from keyrobot.motion import sha256_file
from keyrobot.robot_config import RobotConfig
from keyrobot.safety.checks.base import CheckResult

SCHEMA_VERSION = 1
KIND = "keyrobot.dryrun_report"


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def check_dict(result: CheckResult) -> dict[str, Any]:
    """One entry of the report's ``checks`` list."""
    entry = result._asdict()
    entry["worst"] = _finite(float(entry["worst"]))
    entry["threshold"] = _finite(float(entry["threshold"]))
    return entry


def build_report(
    motion_path: str | Path, config: RobotConfig, results: Sequence[CheckResult], settings: dict[str, Any]
) -> dict[str, Any]:
    """The report dict: verdict, every check, hashes of the motion and robot config files, simulator version."""
    return {
        "schema_version": SCHEMA_VERSION,
        "kind": KIND,
        "verdict": "pass" if all(r.passed for r in results) else "fail",
        "motion": {"path": str(motion_path), "sha256": sha256_file(motion_path)},
        "robot_config": {"path": str(config.path), "sha256": sha256_file(config.path), "name": config.name},
        "simulator": {"name": "mujoco", "version": mujoco.__version__},
        "keyrobot_version": __version__,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "settings": settings,
        "checks": [check_dict(r) for r in results],
        "failed": [r.name for r in sorted(results, key=lambda r: -r.utilisation()) if not r.passed],
        "robust": None,
    }


def failed_checks(report: dict[str, Any]) -> list[str]:
    """Names of the checks that failed."""
    return [c["name"] for c in report["checks"] if not c["passed"]]


def write_report(report: dict[str, Any], path: str | Path) -> Path:
    """Write ``report`` as JSON to ``path`` atomically (temporary file + rename); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(report, indent=2, allow_nan=False) + "\n"
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(handle, "w", encoding="utf-8") as stream:
            stream.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return path


def _number(value: float | None) -> str:
    if value is None:
        return "-"
    return f"{value:.4g}"


def format_table(report: dict[str, Any]) -> str:
    """A readable summary: one line per check, then the verdict (and the robust pass rate when run)."""
    rows = [("check", "ok", "worst", "threshold", "unit", "time s", "frame", "where")]
    for c in report["checks"]:
        rows.append(
            (
                c["name"],
                "ok" if c["passed"] else "FAIL",
                _number(c["worst"]),
                _number(c["threshold"]),
                c["unit"],
                f"{c['time']:.3f}",
                str(c["frame"]),
                c["where"],
            )
        )
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip() for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    robust = report.get("robust")
    failed = failed_checks(report) + (["robust"] if robust and robust.get("passed") is False else [])
    verdict = report["verdict"].upper() + (f" ({', '.join(failed)})" if failed else "")
    lines.append(f"verdict: {verdict}   motion: {report['motion']['path']}")
    for warning in report.get("warnings", []):
        lines.append(f"warning: {warning}")
    if robust:
        required = robust.get("min_pass_rate")
        need = (
            f" (required >= {required:g}: {'pass' if robust.get('passed') else 'FAIL'})"
            if required is not None
            else ""
        )
        lines.append(
            f"robust: {robust['variants']} variants, seed {robust['seed']}, pass rate {robust['pass_rate']:.3f}{need}"
        )
    return "\n".join(lines)
