"""The segment table of the human skeleton: offsets, DOFs, masses and joint limits from the dimensions.

See :mod:`keyrobot.character.skeleton` for the frame and DOF conventions and
:mod:`keyrobot.character.anthropometry` for the sources of the numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from keyrobot.character.anthropometry import COM_FRACTIONS, MASS_FRACTIONS, Dimensions


@dataclass(frozen=True)
class Segment:
    """One rigid body of the skeleton.

    offset: (3,) [m] position of this segment's joint in the parent frame.
    com: (3,) [m] centre of mass in this segment's frame.
    order: the axis of each DOF, in the order of ``dofs``; sequence: the axes in the order the rotations
    compose from the parent outward ("" = ``order``; a robot's hip: ``"zxy"``, yaw then roll then pitch).
    """

    name: str
    parent: int
    joint: str
    dofs: tuple[str, ...]
    order: str
    offset: np.ndarray
    mass_fraction: float
    com: np.ndarray
    sequence: str = ""

    @property
    def composition(self) -> str:
        """The axes in composition order (``sequence``, else ``order``)."""
        return self.sequence or self.order

    @property
    def permutation(self) -> tuple[int, ...]:
        """Indices into ``dofs`` in composition order."""
        return tuple(self.order.index(axis) for axis in self.composition)


def _limb_segments(side: str, d: Dimensions, first: int) -> list[Segment]:
    s = 1.0 if side == "l" else -1.0
    m, c = MASS_FRACTIONS, COM_FRACTIONS
    p = f"{side}_"
    arm_root = 2  # thorax
    seg = [
        Segment(p + "upperarm", arm_root, p + "shoulder", (p + "sho_flex", p + "sho_abd", p + "sho_rot"), "yxz",
                np.array([0.0, s * d.shoulder_half_width, d.shoulder_above_chest]), m["upperarm"],
                np.array([0, 0, -c["upperarm"] * d.upper_arm])),
        Segment(p + "forearm", first, p + "elbow", (p + "elbow",), "y",
                np.array([0, 0, -d.upper_arm]), m["forearm"], np.array([0, 0, -c["forearm"] * d.forearm])),
        Segment(p + "hand", first + 1, p + "wrist", (p + "wri_dev", p + "wri_flex"), "yx",
                np.array([0, 0, -d.forearm]), m["hand"], np.array([0, 0, -c["hand"] * d.hand])),
    ]  # fmt: skip
    return seg


def _leg_segments(side: str, d: Dimensions, first: int) -> list[Segment]:
    s = 1.0 if side == "l" else -1.0
    m, c = MASS_FRACTIONS, COM_FRACTIONS
    p = f"{side}_"
    return [
        Segment(p + "thigh", 0, p + "hip", (p + "hip_flex", p + "hip_abd", p + "hip_rot"), "yxz",
                np.array([0, s * d.hip_half_width, 0.0]), m["thigh"], np.array([0, 0, -c["thigh"] * d.thigh])),
        Segment(p + "shank", first, p + "knee", (p + "knee",), "y",
                np.array([0, 0, -d.thigh]), m["shank"], np.array([0, 0, -c["shank"] * d.shank])),
        Segment(p + "foot", first + 1, p + "ankle", (p + "ank_flex", p + "ank_inv"), "yx",
                np.array([0, 0, -d.shank]), m["foot"],
                np.array([-d.heel_back + c["foot"] * d.foot_length, 0, -0.5 * d.ankle_height])),
        Segment(p + "toes", first + 2, p + "toe", (p + "toe",), "y",
                np.array([d.ball_front, 0, -d.ankle_height]), m["toes"],
                np.array([c["toes"] * d.toe_length, 0, 0.0])),
    ]  # fmt: skip


def build_segments(d: Dimensions) -> tuple[Segment, ...]:
    """The 18 segments in topological order (parents before children)."""
    m, c = MASS_FRACTIONS, COM_FRACTIONS
    trunk = [
        Segment("pelvis", -1, "root", (), "", np.zeros(3), m["pelvis"],
                np.array([-0.5 * d.lumbar_back, 0, c["pelvis"] * d.lower_trunk])),
        Segment("abdomen", 0, "spine", ("spine_flex", "spine_lat", "spine_rot"), "yxz",
                np.array([-d.lumbar_back, 0, d.lower_trunk]), m["abdomen"],
                np.array([0, 0, c["abdomen"] * d.middle_trunk])),
        Segment("thorax", 1, "chest", ("chest_flex", "chest_lat", "chest_rot"), "yxz",
                np.array([d.lumbar_back, 0, d.middle_trunk]), m["thorax"], np.array([0.01 * d.height, 0, c["thorax"] * d.upper_trunk])),
        Segment("head", 2, "neck", ("neck_flex", "neck_lat", "neck_rot"), "yxz",
                np.array([0, 0, d.upper_trunk]), m["head"], np.array([0.01 * d.height, 0, c["head"] * d.head])),
    ]  # fmt: skip
    segs = trunk + _limb_segments("l", d, 4) + _limb_segments("r", d, 7)
    segs += _leg_segments("l", d, 10) + _leg_segments("r", d, 14)
    return tuple(segs)


# Joint limits [rad] in the axis sign convention of this module (module docstring).
_LIMITS: dict[str, tuple[float, float]] = {
    "spine_flex": (-0.5, 1.2), "spine_lat": (-0.5, 0.5), "spine_rot": (-0.6, 0.6),
    "chest_flex": (-0.5, 1.0), "chest_lat": (-0.5, 0.5), "chest_rot": (-0.6, 0.6),
    "neck_flex": (-1.0, 1.2), "neck_lat": (-0.7, 0.7), "neck_rot": (-1.2, 1.2),
    "sho_flex": (-3.1, 1.0), "sho_abd": (-0.6, 3.0), "sho_rot": (-1.6, 1.6), "elbow": (-2.6, 0.0),
    "wri_dev": (-0.6, 0.6), "wri_flex": (-1.3, 1.3),
    "hip_flex": (-2.2, 0.5), "hip_abd": (-0.6, 0.9), "hip_rot": (-0.9, 0.9), "knee": (0.0, 2.6),
    "ank_flex": (-0.6, 0.9), "ank_inv": (-0.6, 0.6), "toe": (-1.2, 0.6),
}  # fmt: skip


def joint_limit(dof: str) -> tuple[float, float]:
    """(lower, upper) limit [rad] of DOF ``dof`` in the skeleton's axis sign convention."""
    if dof[:2] in ("l_", "r_"):
        lo, hi = _LIMITS[dof[2:]]
        # Abduction is +x for the left limb and -x for the right one.
        if dof[0] == "r" and dof.endswith(("_abd", "_inv")):
            lo, hi = -hi, -lo
        return lo, hi
    return _LIMITS[dof]
