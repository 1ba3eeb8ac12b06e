"""Scene-object base: parameters, placement (position + yaw), geoms and named contact targets.

Every object is built in its *local* frame (origin on the floor, x forward, z up) and
placed in the world by a translation ``position`` [m] and a rotation ``yaw`` [rad] about
world z. Geoms follow MuJoCo's size conventions (box: half-sizes (3); capsule and
cylinder: (radius, half-length), axis = the geom's local z); quaternions are w-first.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, ClassVar

import numpy as np

from keyrobot.character.rotations import quat_multiply, quat_to_matrix
from keyrobot.errors import InputError


@dataclass(frozen=True)
class Param:
    """One object parameter: default, allowed closed range, unit, and whether it scales as a length."""

    default: float
    lo: float
    hi: float
    unit: str = "m"
    length: bool = True


@dataclass(frozen=True)
class Target:
    """A named contact target in world frame.

    pos (3,) [m] the contact point; normal (3,) unit outward surface normal;
    kind ``"surface"`` (stand or sit on it) or ``"bar"`` (grasp or stand on a cylinder of
    ``radius`` [m] whose axis is ``axis`` (3,)); ``yaw`` [rad] the owning object's heading;
    ``foot_point`` which foot point is placed on it: ``"sole"`` (sole centre) or ``"ball"``
    (ball of the foot, e.g. pedals and rungs).
    """

    name: str
    pos: np.ndarray
    normal: np.ndarray
    kind: str = "surface"
    radius: float = 0.0
    axis: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))
    yaw: float = 0.0
    foot_point: str = "sole"

    def to_dict(self) -> dict[str, Any]:
        """The ``targets`` entry of docs/interfaces.md."""
        return {"pos": [float(v) for v in self.pos], "normal": [float(v) for v in self.normal]}


@dataclass(frozen=True)
class Geom:
    """A collision primitive in world frame (MuJoCo conventions, see module docstring)."""

    name: str
    type: str
    size: tuple[float, ...]
    pos: np.ndarray
    quat: np.ndarray
    friction: float = 0.8

    @cached_property
    def rotation(self) -> np.ndarray:
        """(3, 3) rotation matrix of ``quat``, built when first needed (point queries), then kept."""
        return quat_to_matrix(np.asarray(self.quat, float))

    def to_dict(self) -> dict[str, Any]:
        """The ``geoms`` entry of docs/interfaces.md."""
        return {
            "name": self.name,
            "type": self.type,
            "size": [float(v) for v in self.size],
            "pos": [float(v) for v in self.pos],
            "quat": [float(v) for v in self.quat],
            "friction": float(self.friction),
        }


def quat_z_to(direction: np.ndarray) -> np.ndarray:
    """w-first quaternion rotating local +z onto ``direction`` (3,)."""
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    z = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(z, d))
    if c < -1 + 1e-12:
        return np.array([0.0, 1.0, 0.0, 0.0])
    axis = np.cross(z, d)
    q = np.array([1.0 + c, *axis])
    return q / np.linalg.norm(q)


def quat_yaw(yaw: float) -> np.ndarray:
    """w-first quaternion of a rotation ``yaw`` [rad] about z."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


SCALE_PARAM = Param(1.0, 0.01, 100.0, "", length=False)
"""The hidden ``scale`` parameter every object has (uniform scaling, ``Scene.scale``)."""


class SceneObject:
    """Base of every parametric scene object.

    Subclasses set ``kind`` and ``PARAMS`` and implement ``_local_geoms`` and
    ``_local_targets`` (both in the object frame). Construction validates every
    parameter against its range (``InputError`` naming the parameter and the range).
    """

    kind: ClassVar[str] = ""
    PARAMS: ClassVar[dict[str, Param]] = {}

    def __init__(self, name: str, position=(0.0, 0.0, 0.0), yaw: float = 0.0, **params: Any) -> None:
        if not name or not all(c.isalnum() or c == "_" for c in name):
            raise InputError(f"object name '{name}' must be a non-empty identifier (letters, digits, _)")
        self.name = name
        pos = np.asarray(position, float).reshape(-1)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise InputError(f"{name}.position must be three finite numbers [m], got {position!r}")
        self.position = pos
        self.yaw = float(yaw)
        specs = {**self.PARAMS, "scale": SCALE_PARAM}
        unknown = sorted(set(params) - set(specs))
        if unknown:
            raise InputError(
                f"{name}: unknown parameter(s) {', '.join(unknown)} for a {self.kind}; "
                f"allowed: {', '.join(specs)}"
            )
        self.params: dict[str, float] = {}
        # "scale" (set by Scene.scale) sizes the fixed details and the allowed length ranges.
        k = params.get("scale", 1.0)
        for key, spec in [("scale", SCALE_PARAM), *self.PARAMS.items()]:
            if spec.length:
                spec = Param(spec.default * k, spec.lo * k, spec.hi * k, spec.unit, True)
            value = params.get(key, spec.default)
            if isinstance(value, bool):
                value = float(value)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise InputError(f"{name}.{key} must be a number [{spec.unit}], got {value!r}") from None
            if not (spec.lo <= value <= spec.hi):
                raise InputError(
                    f"{name}.{key} = {value:g} {spec.unit} is outside the allowed range [{spec.lo:g}, {spec.hi:g}]"
                )
            self.params[key] = value
        self._validate()

    def _validate(self) -> None:
        """Cross-parameter checks of a subclass (raise InputError)."""

    # Subclass hooks, object frame ----------------------------------------------------
    def _local_geoms(self) -> list[Geom]:
        raise NotImplementedError

    def _local_targets(self) -> list[Target]:
        raise NotImplementedError

    # Placement ------------------------------------------------------------------------
    def _R(self) -> np.ndarray:
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def to_world(self, local: np.ndarray) -> np.ndarray:
        """Object-frame points (..., 3) [m] to world."""
        return np.asarray(local, float) @ self._R().T + self.position

    def geoms(self) -> list[Geom]:
        """Collision geoms in world frame."""
        R, qy = self._R(), quat_yaw(self.yaw)
        return [
            Geom(
                f"{self.name}/{g.name}",
                g.type,
                g.size,
                R @ g.pos + self.position,
                quat_multiply(qy, g.quat),
                g.friction,
            )
            for g in self._local_geoms()
        ]

    def targets(self) -> dict[str, Target]:
        """Contact targets in world frame, keyed by full name (``chair.seat``)."""
        R = self._R()
        out = {}
        for t in self._local_targets():
            full = f"{self.name}.{t.name}"
            out[full] = Target(
                full,
                R @ t.pos + self.position,
                R @ t.normal,
                t.kind,
                t.radius,
                R @ t.axis,
                self.yaw,
                t.foot_point,
            )
        return out

    def to_dict(self, geoms: list[Geom] | None = None, targets: dict[str, Target] | None = None) -> dict[str, Any]:
        """The object entry of ``metadata["scene"]`` (docs/interfaces.md); ``geoms`` and ``targets``: this
        object's own :meth:`geoms` and :meth:`targets` when the caller has them already (a Scene does)."""
        geoms = self.geoms() if geoms is None else geoms
        targets = self.targets() if targets is None else targets
        return {
            "name": self.name,
            "kind": self.kind,
            "params": dict(self.params),
            "position": [float(v) for v in self.position],
            "yaw": self.yaw,
            "geoms": [g.to_dict() for g in geoms],
            "targets": {k: t.to_dict() for k, t in targets.items()},
        }

    @property
    def k(self) -> float:
        """Size factor of the fixed details (1 unless the object was scaled)."""
        return self.params.get("scale", 1.0)

    def scaled(self, s: float) -> SceneObject:
        """Copy scaled uniformly by ``s`` about the world origin (lengths, details and position)."""
        params = {
            k: (v * s if (k == "scale" or self.PARAMS[k].length) else v) for k, v in self.params.items()
        }
        return type(self)(self.name, self.position * s, self.yaw, **params)


def capsule_between(name: str, a, b, radius: float, friction: float = 0.8) -> Geom:
    """Capsule geom (object frame) whose segment runs from point ``a`` to ``b`` (3,) [m]."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return Geom(name, "capsule", (radius, 0.5 * float(np.linalg.norm(b - a))), 0.5 * (a + b), quat_z_to(b - a),
                friction)  # fmt: skip


def box(name: str, center, half_sizes, friction: float = 0.8) -> Geom:
    """Axis-aligned box geom (object frame)."""
    return Geom(name, "box", tuple(float(v) for v in half_sizes), np.asarray(center, float),
                np.array([1.0, 0, 0, 0]), friction)  # fmt: skip


def cylinder(name: str, center, axis, radius: float, half_length: float, friction: float = 0.8) -> Geom:
    """Cylinder geom (object frame) with its axis along ``axis`` (3,)."""
    return Geom(name, "cylinder", (radius, half_length), np.asarray(center, float), quat_z_to(axis), friction)
