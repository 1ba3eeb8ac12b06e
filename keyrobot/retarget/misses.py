"""Contacts the robot could not put on their targets: the reason the pipeline stops after retargeting.

A contact the robot misses by more than :data:`MISS_TOLERANCE` [m] would be played as a hand or a
foot landing in the air (or a seat never reached); the dry-run would find it later as a fall or an
unplanned contact. ``keyrobot retarget`` stops there instead (exit 1, no motion written) unless
``--allow-misses`` is given.
"""

from __future__ import annotations

from typing import Any

MISS_TOLERANCE = 0.010
"""[m] a contact further than this from its target at any frame of its interval is a miss."""


def contact_misses(report: dict[str, Any], tolerance: float = MISS_TOLERANCE) -> list[str]:
    """One line per contact interval of a retarget report whose worst error exceeds ``tolerance`` [m]:
    the effector, its target, the shortfall in mm, the interval and the reason the report gives."""
    out = []
    for c in report.get("contacts", []):
        error_mm = float(c["position_error_mm"])
        if error_mm <= 1e3 * tolerance:
            continue
        reason = c.get("reason") or ""
        why = reason.split(": ", 1)[1] if ": " in reason else reason
        out.append(
            f"{c['effector']}: {c['target']} missed by {error_mm:.0f} mm "
            f"(t = {c['t_start']:.2f}-{c['t_end']:.2f} s)" + (f": {why}" if why else "")
        )
    return out
