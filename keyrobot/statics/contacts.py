"""Unilateral frictional contacts: where a contact touches, its normal, its friction and its cone edges.

A contact is one or more points (a sole rectangle's 4 corners, a seat strip's corners, a bar's
two ends, a hand's one point) sharing one inward normal (the direction in which the environment
pushes the robot) and one friction coefficient. Each point force lies in an inscribed friction
pyramid of ``EDGES`` edges: ``f = sum_k lambda_k u_k``, ``lambda >= 0``, ``u_k = n + mu t_k``.
The span of the corner pyramids of a rectangle is the rectangle's contact wrench cone (Caron,
Pham, Nakamura, ICRA 2015): CoP inside the rectangle, Coulomb friction, bounded yaw moment.
Contacts only push: no generator has a component against the normal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from keyrobot.vectors import cross

EDGES = 4  # pyramid edges per point (inscribed: conservative by at most 1 - cos(45 deg) of the friction)


@dataclass(frozen=True)
class Contact:
    """One unilateral contact. points (P, 3) world [m]; normal (3,) unit, pointing into the robot;
    friction: Coulomb coefficient already reduced by any margin; body: MuJoCo body id the points
    belong to (-1 when unknown: no torque rows for it)."""

    name: str
    points: np.ndarray
    normal: np.ndarray
    friction: float
    body: int = -1


def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    norm = float(np.linalg.norm(v))
    if norm < 1e-12:
        raise ValueError("a contact normal must not be zero")
    return v / norm


_ANGLES = 2 * np.pi * np.arange(EDGES) / EDGES
_COS, _SIN = np.cos(_ANGLES), np.sin(_ANGLES)


def tangent_bases(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents (N, 3) orthogonal to unit ``normals`` (N, 3) and to each other."""
    helper = np.where((np.abs(normals[:, 0]) < 0.9)[:, None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    t1 = cross(normals, helper)
    t1 /= np.sqrt(np.einsum("ij,ij->i", t1, t1))[:, None]
    return t1, cross(normals, t1)


def pyramids(normals: np.ndarray, friction: np.ndarray) -> np.ndarray:
    """(N, EDGES, 3) edges n + mu t_k of the inscribed friction pyramids of unit ``normals`` (N, 3)."""
    t1, t2 = tangent_bases(normals)
    tangents = _COS[None, :, None] * t1[:, None, :] + _SIN[None, :, None] * t2[:, None, :]
    return normals[:, None, :] + np.asarray(friction, float)[:, None, None] * tangents


def pyramid_edges(normal: np.ndarray, friction: float) -> np.ndarray:
    """(EDGES, 3) edges n + mu t_k of the inscribed friction pyramid of one contact (each edge on the cone)."""
    return pyramids(_unit(normal)[None], np.array([friction]))[0]


def point_contact(
    name: str, point: np.ndarray, normal: np.ndarray, friction: float, body: int = -1
) -> Contact:
    """A single-point contact (a stump hand pressing on a bar or a rung)."""
    return Contact(name, np.asarray(point, float).reshape(1, 3), _unit(normal), float(friction), body)


def line_contact(
    name: str, p0: np.ndarray, p1: np.ndarray, normal: np.ndarray, friction: float, body: int = -1
) -> Contact:
    """A contact along a segment (a sole across a round rung): its two end points."""
    return Contact(
        name, np.stack([np.asarray(p0, float), np.asarray(p1, float)]), _unit(normal), float(friction), body
    )


def rectangle_contact(
    name: str,
    centre: np.ndarray,
    rotation: np.ndarray,
    half_size: tuple[float, float],
    normal: np.ndarray,
    friction: float,
    body: int = -1,
) -> Contact:
    """A flat rectangle (sole, seat strip) of half sizes (x, y) [m] in the x-y plane of ``rotation``
    (3, 3) around ``centre`` (3,): its four corners."""
    hx, hy = half_size
    local = np.array([[hx, hy, 0.0], [-hx, hy, 0.0], [-hx, -hy, 0.0], [hx, -hy, 0.0]])
    return Contact(
        name,
        np.asarray(centre, float) + local @ np.asarray(rotation, float).T,
        _unit(normal),
        float(friction),
        body,
    )


def effective_friction(mu_robot: float, mu_environment: float, margin: float) -> float:
    """The coefficient the test uses: MuJoCo's pair rule (the larger of the two geoms'), times
    ``1 - margin``, so a plan never relies on the last ``margin`` fraction of the friction."""
    return max(float(mu_robot), float(mu_environment)) * (1.0 - float(margin))
