"""The sim-to-sim gap: the twin's measured joint positions against the dry-run's simulated ones.

Both ran the same motion in the same scene and physics; what differs is what the driver, the
timing, the bus and the servos' firmware (profile, gains, ticks) add. Rows of the playlog are
compared at their slot's motion time (slot / rate) with the dry-run's state interpolated there.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from keyrobot.playback.telemetry import write_npz_atomic
from keyrobot.streaming import sample_positions


def sim_gap(playlog: dict[str, Any], times: np.ndarray, positions: np.ndarray) -> dict[str, Any]:
    """RMS and worst joint of measured minus simulated positions [rad].

    Args:
        playlog: a loaded ``.playlog.npz`` (``load_playlog``): ``slot``, ``rate_hz``, ``measured`` (R, J),
            ``joint_names``.
        times: (N,) dry-run state times on the motion clock [s]; positions: (N, J) joints in the same order.
    """
    names = [str(n) for n in playlog["joint_names"]]
    t = np.asarray(playlog["slot"], float) / float(playlog["rate_hz"])
    measured = np.asarray(playlog["measured"], float)
    rows = np.isfinite(measured).all(axis=1) & (t >= times[0]) & (t <= times[-1])
    if not rows.any():
        return {"compared_cycles": 0}
    error = measured[rows] - sample_positions(times, positions, t[rows])
    per_joint = np.sqrt(np.mean(error**2, axis=0))
    worst_abs = np.abs(error).max(axis=0)
    j = int(np.argmax(worst_abs))
    at = int(np.argmax(np.abs(error[:, j])))
    return {
        "compared_cycles": int(rows.sum()),
        "rms_rad": float(np.sqrt(np.mean(error**2))),
        "worst_joint": names[j],
        "worst_joint_rms_rad": float(per_joint[j]),
        "worst_error_rad": float(worst_abs[j]),
        "worst_time_s": float(t[rows][at]),
        "per_joint_rms_rad": {n: float(v) for n, v in zip(names, per_joint, strict=True)},
    }


def format_gap(gap: dict[str, Any]) -> str:
    """One line for the terminal."""
    if not gap.get("compared_cycles"):
        return "sim-to-sim gap: no measured cycles to compare"
    return (
        f"sim-to-sim gap (twin vs dry-run, {gap['compared_cycles']} cycles): RMS {gap['rms_rad']:.4f} rad, "
        f"worst joint {gap['worst_joint']} (RMS {gap['worst_joint_rms_rad']:.4f} rad, "
        f"max {gap['worst_error_rad']:.4f} rad at {gap['worst_time_s']:.2f} s)"
    )


def add_to_playlog(path: str | Path, key: str, value: Any) -> Path:
    """Add ``key: value`` to a playlog's metadata (rewritten atomically)."""
    path = Path(path)
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays["meta_json"]))
    meta[key] = value
    arrays["meta_json"] = np.array(json.dumps(meta, default=str))
    return write_npz_atomic(path, arrays)
