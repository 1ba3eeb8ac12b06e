"""Joint curves of a robot motion against their limits, as a PNG strip chart (``keyrobot.plotting``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from keyrobot.motion import Motion
from keyrobot.plotting import Curve, Guide, strip_chart
from keyrobot.robot_config import RobotConfig


def plot_joints(motion: Motion, robot: RobotConfig, path: str | Path, margin: float | None = None) -> Path:
    """One band per joint: position [rad] over time [s] between its limits, and the retarget's margin dashed."""
    lower, upper = np.asarray(robot.lower, float), np.asarray(robot.upper, float)
    guides = [Guide(lower + margin, f"margin {margin:.3f} rad"), Guide(upper - margin, "")] if margin else []
    return strip_chart(path, motion.times, motion.joint_names, lower, upper,
                       [Curve(motion.joint_positions, "position")], f"{robot.name}: joint positions",
                       "rad", guides)  # fmt: skip
