"""What a character is built from, when it is not a default human: dimensions, masses, limits, fixed DOFs.

A human character needs only its height (:func:`keyrobot.character.anthropometry.dimensions`).
A character planned on a robot's own body (``keyrobot synth --robot op3``) carries the robot's
segment lengths, segment masses and centres of mass, the joint ranges the robot's servos allow,
and the DOFs the robot lacks (spine, wrists, toes), which stay fixed at zero. The whole record
round-trips through a motion file's ``metadata["character"]``, so a motion rebuilds its skeleton
without the robot's files.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

from keyrobot.character.anthropometry import Dimensions
from keyrobot.errors import InputError

MODEL = "keyrobot.character/1"
BODY_MODEL = "keyrobot.character.body/1"


@dataclass(frozen=True)
class CharacterBody:
    """A character's body. ``segment_masses`` [kg] and ``segment_coms`` [m, segment frame] per segment
    name (every segment); ``limits`` [rad] per DOF overrides the human ranges; ``fixed`` DOFs are held
    at zero; ``robot`` names the robot whose body this is (None for a human)."""

    dims: Dimensions
    segment_masses: dict[str, float]
    segment_coms: dict[str, tuple[float, float, float]]
    limits: dict[str, tuple[float, float]]
    fixed: tuple[str, ...]
    robot: str | None = None
    robot_config: str | None = None
    robot_config_sha256: str | None = None
    leg_reach: float | None = None
    """Hip-to-ankle distance of the body's neutral stance over thigh + shank (a robot's stand crouch keeps
    its knees off the straight-leg singularity); None: the planner's ``leg_reach`` setting."""
    seat_half: tuple[float, float] | None = None
    """[m] half extents (along, across the heading) of the seat support patch; None: the human one."""
    palm_gap: float | None = None
    """[m] the hand point's distance from a surface it presses on (a robot forearm's radius); None: the
    human palm's."""
    planning_only: tuple[str, ...] = ()
    """DOFs the character keeps free although the body has no joint for them (a robot's shoulder axial
    rotation): a planning device; free limbs hold them at zero."""
    hip_sequence: str = "yxz"
    """The axes of the hip's rotations from the pelvis outward: ``"yxz"`` (flexion, abduction, rotation) for
    a human; a robot's chain order, e.g. the OP3's yaw, roll, pitch ``"zxy"``, so that the character's hip
    angles are the robot's joint angles."""

    @property
    def mass(self) -> float:
        """Total mass [kg]."""
        return float(sum(self.segment_masses.values()))

    def to_metadata(self) -> dict[str, Any]:
        """A JSON-able dict that :func:`body_from_metadata` turns back into this body."""
        return {
            "model": BODY_MODEL,
            "dims": asdict(self.dims),
            "segment_masses": dict(self.segment_masses),
            "segment_coms": {k: list(v) for k, v in self.segment_coms.items()},
            "limits": {k: list(v) for k, v in self.limits.items()},
            "fixed": list(self.fixed),
            "robot": self.robot,
            "robot_config": self.robot_config,
            "robot_config_sha256": self.robot_config_sha256,
            "leg_reach": self.leg_reach,
            "seat_half": None if self.seat_half is None else list(self.seat_half),
            "planning_only": list(self.planning_only),
            "palm_gap": self.palm_gap,
            "hip_sequence": self.hip_sequence,
        }


def _finite(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(f"metadata character.body.{where}: must be a finite number, got {value!r}")
    return float(value)


def body_from_metadata(data: Any) -> CharacterBody:
    """Rebuild a :class:`CharacterBody` from :meth:`CharacterBody.to_metadata`; InputError naming the field."""
    if not isinstance(data, dict) or data.get("model") != BODY_MODEL:
        raise InputError(f"metadata character.body: must be a table with model = '{BODY_MODEL}'")
    try:
        dims_raw = data["dims"]
        names = {f.name for f in fields(Dimensions)}
        if not isinstance(dims_raw, dict) or set(dims_raw) != names:
            raise InputError("metadata character.body.dims: must name every dimension of the character")
        dims = Dimensions(**{k: _finite(v, f"dims.{k}") for k, v in dims_raw.items()})
        masses = {str(k): _finite(v, f"segment_masses.{k}") for k, v in data["segment_masses"].items()}
        coms = {
            str(k): (_finite(v[0], f"segment_coms.{k}"), _finite(v[1], f"segment_coms.{k}"),
                     _finite(v[2], f"segment_coms.{k}"))
            for k, v in data["segment_coms"].items()
        }  # fmt: skip
        limits = {
            str(k): (_finite(v[0], f"limits.{k}"), _finite(v[1], f"limits.{k}")) for k, v in data["limits"].items()
        }
        fixed = tuple(str(d) for d in data["fixed"])
    except (KeyError, TypeError, IndexError, AttributeError) as error:
        raise InputError(f"metadata character.body: malformed ({error!r})") from None
    if any(m < 0 for m in masses.values()) or sum(masses.values()) <= 0:
        raise InputError("metadata character.body.segment_masses: must be >= 0 with a positive total")
    for k, (lo, hi) in limits.items():
        if lo > hi:
            raise InputError(f"metadata character.body.limits.{k}: lower {lo:g} exceeds upper {hi:g}")
    leg_reach = data.get("leg_reach")
    if leg_reach is not None and not 0.5 <= _finite(leg_reach, "leg_reach") <= 1.0:
        raise InputError(f"metadata character.body.leg_reach: {leg_reach!r} is outside [0.5, 1.0]")
    seat = data.get("seat_half")
    seat_half = None if seat is None else (_finite(seat[0], "seat_half"), _finite(seat[1], "seat_half"))
    hip_sequence = data.get("hip_sequence", "yxz")
    if not isinstance(hip_sequence, str) or sorted(hip_sequence) != ["x", "y", "z"]:
        raise InputError(f"metadata character.body.hip_sequence: {hip_sequence!r} must order the axes x, y and z")
    return CharacterBody(dims, masses, coms, limits, fixed, data.get("robot"), data.get("robot_config"),
                         data.get("robot_config_sha256"), leg_reach, seat_half,
                         data.get("palm_gap"), tuple(str(d) for d in data.get("planning_only", [])),
                         hip_sequence)  # fmt: skip
