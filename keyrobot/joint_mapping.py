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

from collections.abc import Sequence

import numpy as np

from keyrobot.character.anthropometry import dimensions
from keyrobot.character.segments import build_segments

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
