"""Scene geoms as point sets: the corners of a convex hull that contains each box, cylinder and capsule
of a motion's ``metadata["scene"]`` (the retarget keeps stances and swings clear of them)."""

from __future__ import annotations

from collections.abc import Iterator
from functools import lru_cache
from typing import Any

import numpy as np

from keyrobot.character.rotations import quat_to_matrix


def geom_hull_points(geom: dict) -> np.ndarray | None:
    """(K, 3) world points whose convex hull contains a scene geom (box, cylinder, capsule), or None."""
    return _hull_of(*_geom_record(geom))


def _geom_record(geom: dict) -> tuple:
    """(type, pos, quat, size) of a scene geom as tuples of floats, MuJoCo's defaults filled in: hashable."""
    return (
        geom.get("type"),
        tuple(np.asarray(geom.get("pos", (0.0, 0.0, 0.0)), float).tolist()),
        tuple(np.asarray(geom.get("quat", (1.0, 0.0, 0.0, 0.0)), float).tolist()),
        tuple(np.asarray(geom.get("size", ()), float).ravel().tolist()),
    )


def _hull_of(kind: str | None, pos: tuple, quat: tuple, size: tuple) -> np.ndarray | None:
    """:func:`geom_hull_points` of one geom record (:func:`_geom_record`)."""
    pos, R, size = np.asarray(pos, float), quat_to_matrix(np.asarray(quat, float)), np.asarray(size, float)
    if kind == "box" and size.shape[0] >= 3:
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * size[:3]
        return pos + corners @ R.T
    if kind in ("cylinder", "capsule") and size.shape[0] >= 2:
        radius, half = size[0], size[1]
        angles = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
        # a 16-gon circumscribing the circle (radius / cos(pi / 16))
        ring = radius / np.cos(np.pi / 16) * np.stack([np.cos(angles), np.sin(angles), np.zeros(16)], axis=1)
        extra = radius if kind == "capsule" else 0.0
        points = []
        for end in (-1.0, 1.0):
            centre = np.array([0.0, 0.0, end * (half + extra)])
            points.append(centre + ring)
            points.append(centre + ring[:, [2, 0, 1]])
            points.append(centre + ring[:, [0, 2, 1]])
        return pos + np.concatenate(points) @ R.T
    return None


def scene_geom_points(scene: dict[str, Any]) -> Iterator[np.ndarray]:
    """Corner points (N, 3) [m, world], read-only, of every geom of ``metadata["scene"]`` that has a hull.

    Computed once per distinct set of geoms (``geoms_key``): a retarget asks for them per effector and per
    check (a bicycle's 48 geoms cost 6 ms a time)."""
    yield from hull_points(geoms_key(scene))


def geoms_key(scene: dict[str, Any]) -> tuple:
    """A hashable record of the scene's geoms (type, pos, quat, size each): equal keys, equal geoms."""
    return tuple(_geom_record(geom) for obj in scene.get("objects", []) for geom in obj.get("geoms", []))


@lru_cache(maxsize=16)
def hull_points(key: tuple) -> tuple[np.ndarray, ...]:
    """:func:`geom_hull_points` of every geom of a ``geoms_key`` that has a hull, read-only."""
    out = []
    for record in key:
        points = _hull_of(*record)
        if points is not None:
            points.setflags(write=False)
            out.append(points)
    return tuple(out)
