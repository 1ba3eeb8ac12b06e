"""A scene: the ground plus named objects; target lookup, penetration queries, (de)serialisation."""

from __future__ import annotations

from typing import Any

import numpy as np

from keyrobot.errors import InputError
from keyrobot.scene.base import Geom, SceneObject, Target
from keyrobot.scene.objects import KINDS, Ground


class Scene:
    """The objects of one scenario. The ground (target ``ground``) is always present.

    ``targets`` maps every full target name to its :class:`Target` (world frame).
    """

    def __init__(self, objects: list[SceneObject] | tuple[SceneObject, ...] = ()) -> None:
        objs = [o for o in objects if not isinstance(o, Ground)]
        names = [o.name for o in objs]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise InputError(f"scene object name(s) used twice: {', '.join(dup)}")
        if "ground" in names:
            raise InputError("'ground' is reserved for the floor; give the object another name")
        self.objects: tuple[SceneObject, ...] = (Ground("ground"), *objs)
        self._parts = [(o, o.geoms(), o.targets()) for o in self.objects]  # built once: to_dict reuses them
        self.targets: dict[str, Target] = {}
        for _, _, targets in self._parts:
            self.targets.update(targets)
        self._geoms: list[Geom] = [g for _, geoms, _ in self._parts for g in geoms]
        self._groups: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]] | None = None

    @property
    def target_names(self) -> tuple[str, ...]:
        """Every target name, ``ground`` first."""
        return tuple(self.targets)

    def object(self, name: str) -> SceneObject:
        """The object called ``name`` (InputError listing the names otherwise)."""
        for o in self.objects:
            if o.name == name:
                return o
        raise InputError(f"unknown object '{name}'; objects: {', '.join(o.name for o in self.objects)}")

    def target(self, name: str) -> Target:
        """The target called ``name`` (InputError listing the valid names otherwise)."""
        try:
            return self.targets[name]
        except KeyError:
            obj = name.split(".", 1)[0]
            if obj != "ground" and obj not in {o.name for o in self.objects}:
                raise InputError(
                    f"unknown object '{obj}' in target '{name}'; objects: "
                    f"{', '.join(o.name for o in self.objects)}"
                ) from None
            raise InputError(f"unknown target '{name}'; targets: {', '.join(self.targets)}") from None

    def geoms(self) -> list[Geom]:
        """Every collision geom, world frame."""
        return list(self._geoms)

    def penetration(self, points: np.ndarray, include_ground: bool = True) -> np.ndarray:
        """Depth [m] of points (..., 3) inside the ground or any geom (0 when outside). The geoms of one type
        are measured together (the same arithmetic per geom and point; the planner's swing-curve checks ask
        about a ladder's rungs or a bicycle's parts many times)."""
        pts = np.asarray(points, float)
        flat = pts.reshape(-1, 3)
        depth = np.maximum(-flat[:, 2], 0.0) if include_ground else np.zeros(len(flat))
        for kind, pos, rotation, size in self._geom_groups():
            signed = _shape_signed(kind, (flat[None] - pos[:, None, :]) @ rotation, size)
            depth = np.maximum(depth, np.maximum.reduce(np.maximum(signed, 0.0), axis=0))
        return depth.reshape(pts.shape[:-1])

    def _geom_groups(self) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
        """Per geom type: (type, positions (G,3), rotations (G,3,3), sizes (G,k)) of its geoms (built once)."""
        if self._groups is None:
            self._groups = []
            for kind in sorted({g.type for g in self._geoms}):
                geoms = [g for g in self._geoms if g.type == kind]
                self._groups.append((kind, np.array([np.asarray(g.pos, float) for g in geoms]),
                                     np.array([g.rotation for g in geoms]),
                                     np.array([np.asarray(g.size, float) for g in geoms])))  # fmt: skip
        return self._groups

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance-like clearance [m] of points (N, 3) above geoms (negative = inside), ground excluded."""
        flat = np.asarray(points, float).reshape(-1, 3)
        out = np.full(len(flat), np.inf)
        for g in self._geoms:
            out = np.minimum(out, -_geom_signed(g, flat))
        return out

    def to_dict(self) -> dict[str, Any]:
        """``metadata["scene"]`` (docs/interfaces.md)."""
        return {"objects": [o.to_dict(geoms, targets) for o, geoms, targets in self._parts]}

    def scale(self, s: float) -> Scene:
        """A copy scaled uniformly by ``s`` about the world origin."""
        if not (s > 0 and np.isfinite(s)):
            raise InputError(f"scene scale must be a positive number, got {s}")
        return Scene([o.scaled(s) for o in self.objects])


def scene_from_dict(data: dict[str, Any]) -> Scene:
    """Rebuild a :class:`Scene` from ``metadata["scene"]`` (geoms and targets are recomputed)."""
    if not isinstance(data, dict) or not isinstance(data.get("objects"), list):
        raise InputError("scene must be a table with a list 'objects'")
    objs = []
    for i, od in enumerate(data["objects"]):
        kind = od.get("kind")
        if kind not in KINDS:
            raise InputError(f"scene.objects[{i}].kind '{kind}' unknown; kinds: {', '.join(KINDS)}")
        if kind == "ground":
            continue
        objs.append(
            KINDS[kind](od["name"], od.get("position", (0, 0, 0)), od.get("yaw", 0.0), **od.get("params", {}))
        )
    return Scene(objs)


def _local(g: Geom, pts: np.ndarray) -> np.ndarray:
    return (pts - g.pos) @ g.rotation


def _geom_signed(g: Geom, pts: np.ndarray) -> np.ndarray:
    """Penetration depth (> 0 inside) or minus the distance (< 0 outside), approximately for boxes."""
    return _shape_signed(g.type, _local(g, pts)[None], np.asarray(g.size, float)[None])[0]


def _shape_signed(kind: str, p: np.ndarray, size: np.ndarray) -> np.ndarray:
    """:func:`_geom_signed` of G geoms of one type: points p (G, M, 3) in each geom's frame, sizes (G, k) ->
    (G, M)."""
    if kind == "box":
        q = np.abs(p) - size[:, None, :]
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
        inside = np.minimum(np.max(q, axis=-1), 0.0)
        return -(outside + inside)
    r, h = size[:, 0:1], size[:, 1:2]
    if kind == "capsule":
        zc = np.clip(p[..., 2], -h, h)
        d = np.sqrt(p[..., 0] ** 2 + p[..., 1] ** 2 + (p[..., 2] - zc) ** 2)
        return r - d
    radial = np.hypot(p[..., 0], p[..., 1]) - r
    axial = np.abs(p[..., 2]) - h
    outside = np.hypot(np.maximum(radial, 0), np.maximum(axial, 0))
    inside = np.minimum(np.maximum(radial, axial), 0.0)
    return -(outside + inside)
