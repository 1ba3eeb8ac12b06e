"""The sign of each ``[retarget.joints]`` mapping follows from the MJCF: a mirrored axis flips it.

A mapping ``q_robot = sign * q_character + offset`` is written for one axis direction. Where a robot joint's
axis (in the base frame at the zero pose) lies along the axis of the character DOF it drives (legs, neck,
shoulder pitch and roll: the character's neutral pose and the robot's zero pose share those frames), the
direction is a fact of the model, not a choice. A config ported from another build of the robot (MuJoCo
Menagerie's OP3 negates eleven of the OP3's axes) then still maps flexion to flexion: when the config's sign
disagrees with the axis, the mapping is mirrored, sign and offset both negated. Joints whose axis is not along
the DOF's (an elbow bending in another plane at the zero pose) keep the config's values.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from keyrobot.character.anthropometry import dimensions
from keyrobot.character.segments import build_segments
from keyrobot.errors import ConfigError
from keyrobot.robot_config import RobotConfig

ALIGNED = 0.9
"""|cos| between the joint axis and the DOF axis above which the direction is read from the model."""

_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}
DOF_AXES: dict[str, int] = {
    dof: _AXIS_INDEX[axis]
    for seg in build_segments(dimensions(1.75))
    for dof, axis in zip(seg.dofs, seg.order, strict=True)
}
"""Character DOF -> the index of its rotation axis in its segment frame (the skeleton's convention)."""


def axis_sign(axis_base: Sequence[float], dof: str) -> float | None:
    """+1 or -1: the direction of a joint axis (base frame, zero pose) along character DOF ``dof``'s; None when
    they are not aligned or the DOF is unknown."""
    if dof not in DOF_AXES:
        return None
    cosine = float(np.asarray(axis_base, float)[DOF_AXES[dof]])
    return float(np.sign(cosine)) if abs(cosine) >= ALIGNED else None


def mapping_for_axis(axis_base: Sequence[float], dof: str, sign: float, offset: float) -> tuple[float, float]:
    """(sign, offset) of a joint's mapping from ``dof`` on this model: the config's, mirrored when its sign
    points against the joint's aligned axis (module docstring)."""
    direction = axis_sign(axis_base, dof)
    if direction is None or np.sign(sign) == direction:
        return sign, offset
    return -sign, -offset


def configured_mappings(config: RobotConfig) -> dict[str, tuple[str, float, float]]:
    """Robot joint -> (character DOF, sign, offset) of every ``[retarget.joints]`` entry with a source, as written
    (before :func:`mapping_for_axis`); ConfigError naming the file and key of an entry that is not a table, a
    source that is not a name, or a sign or offset that is not a number (the ranges are checked by
    ``keyrobot.retarget.config``). The planning character and the robot's neutral posture read the table here."""
    table = config.section("retarget").get("joints", {})
    if not isinstance(table, dict):
        raise ConfigError(f"{config.path}: key 'retarget.joints': must be a table")
    out: dict[str, tuple[str, float, float]] = {}
    for joint, entry in table.items():
        key = f"retarget.joints.{joint}"
        if not isinstance(entry, dict):
            raise ConfigError(f"{config.path}: key '{key}': must be a table")
        dof = entry.get("source")
        if dof is None:
            continue
        if not isinstance(dof, str) or not dof:
            raise ConfigError(f"{config.path}: key '{key}.source': is {dof!r}, must be a non-empty string")
        values = []
        for name, default in (("sign", 1.0), ("offset", 0.0)):
            value = entry.get(name, default)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ConfigError(f"{config.path}: key '{key}.{name}': is {value!r}, allowed: a number")
            values.append(float(value))
        out[str(joint)] = (dof, values[0], values[1])
    return out
