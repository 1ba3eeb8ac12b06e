"""The multi-contact support region of a fixed contact set (Bretl and Lall, IEEE T-RO 24(4), 2008).

The CoM positions at which the contacts can hold the robot still form a vertical prism; its
horizontal cross-section is a convex polygon. With the total force fixed to ``F = (0, 0, W)`` the
moment balance ``sum p x f = c x F`` is linear in ``c``, so the region is the projection of
``{(lambda, c): lambda >= 0, sum f = F, sum p x f = c x F}`` onto ``c``. Iterative projection: the
support points in three directions make an inner triangle; each edge is pushed out by one LP in its
outward normal until no edge moves by more than ``tolerance``. Each LP is daqp with proximal
iterations, on one workspace per contact set: only the cost changes from one LP to the next, and the next
starts from the last one's active set (op3/bicycle_mount's six regions: 26 -> 11 ms, the same vertices to
2e-9 m). With all contacts on flat ground the region is the support polygon (the convex hull of
the contact points). With an ``Actuation`` the joint-torque rows are added (Orsolino et al.'s
feasible region, at a fixed configuration).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import daqp
import numpy as np

from keyrobot.statics.contacts import Contact
from keyrobot.statics.equilibrium import Actuation, assemble, torque_rows, wrench_rows

_INF = 1e30
_EQUALITY, _OPTIMAL = 5, 1
_BOX = 3.0  # m around the contacts: an unbounded region is cut here
_MIN_AREA = 1e-8  # m^2: a region thinner than this is degenerate (None)
_PROXIMAL = 1e-5  # daqp's eps_prox for the LPs


class SupportRegion(NamedTuple):
    """Half-plane form A (k, 2) unit outward normals, b (k,) [m]: ``A c <= b``; vertices (k, 2) CCW [m];
    lps: how many LPs the projection took."""

    A: np.ndarray
    b: np.ndarray
    vertices: np.ndarray
    lps: int


def halfplanes(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A, b) of the convex polygon with CCW ``vertices`` (k, 2): unit outward normals and offsets."""
    edges = np.roll(vertices, -1, axis=0) - vertices
    normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return normals, np.einsum("ij,ij->i", normals, vertices)


def signed_distance(region: SupportRegion, point_xy: np.ndarray) -> float:
    """Distance [m] of a horizontal point inside the region to its boundary (negative outside)."""
    return float(np.min(region.b - region.A @ np.asarray(point_xy, float)[:2]))


class _Projector:
    """The LP ``max d . c`` over the equilibrium set, assembled once for a contact set."""

    def __init__(self, contacts: Sequence[Contact], actuation: Actuation | None, weight: float) -> None:
        asm = assemble(contacts)
        self.origin = asm.points.mean(axis=0)
        G = asm.edges.shape[0]
        wrench = wrench_rows(asm, self.origin)  # moments about the origin
        # sum p x f - c x F = 0 with F = (0, 0, 1) (units of W): c x F = (c_y, -c_x, 0)
        c_columns = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, -1.0], [1.0, 0.0], [0.0, 0.0]])
        A = np.hstack([wrench, c_columns])
        rhs = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
        upper = [np.full(G, _INF), np.full(2, _BOX), rhs]
        lower = [np.zeros(G), np.full(2, -_BOX), rhs]
        sense = [np.zeros(G + 2, np.int32), np.full(6, _EQUALITY, np.int32)]
        if actuation is not None:
            B = torque_rows(asm, actuation, weight)
            A = np.vstack([A, np.hstack([B, np.zeros((B.shape[0], 2))])])
            upper.append(actuation.limit - actuation.gravity)
            lower.append(-actuation.limit - actuation.gravity)
            sense.append(np.zeros(B.shape[0], np.int32))
        self.n = G + 2
        self.A = np.ascontiguousarray(A)
        self.upper, self.lower = np.concatenate(upper), np.concatenate(lower)
        self.sense = np.concatenate(sense)
        self.H = np.zeros((self.n, self.n))
        self.count = 0
        self.workspace: daqp.Model | None = None

    def extreme(self, direction: np.ndarray) -> np.ndarray | None:
        """The region's point (2,) world [m] farthest along ``direction`` (2,); None when infeasible."""
        f = np.zeros(self.n)
        f[-2:] = -direction
        self.count += 1
        if self.workspace is None:
            self.workspace = daqp.Model()
            self.workspace.setup(self.H, f, self.A, self.upper, self.lower, self.sense)
            settings = self.workspace.settings
            settings["eps_prox"] = _PROXIMAL  # an LP: H = 0, proximal iterations
            self.workspace.settings = settings
        else:
            self.workspace.update(f=f)
        x, _, flag, _ = self.workspace.solve()
        if flag != _OPTIMAL:
            return None
        return np.asarray(x)[-2:] + self.origin[:2]


def support_region(
    contacts: Sequence[Contact],
    mass: float = 1.0,
    actuation: Actuation | None = None,
    tolerance: float = 5e-4,
    max_lps: int = 80,
) -> SupportRegion | None:
    """The CoM support region of ``contacts`` (gravity along -z), or None when it is empty or degenerate.

    ``tolerance`` [m]: no edge of the returned polygon lies more than this inside the true region.
    ``mass`` [kg] matters only with ``actuation`` (torques scale with the weight)."""
    if not contacts:
        return None
    projector = _Projector(contacts, actuation, float(mass * 9.81))
    angles = np.array([0.5, 0.5 + 2 / 3, 0.5 + 4 / 3]) * np.pi
    vertices: list[np.ndarray] = []
    for a in angles:
        point = projector.extreme(np.array([np.cos(a), np.sin(a)]))
        if point is None:
            return None
        vertices.append(point)
    done: list[bool] = [False] * len(vertices)  # done[i]: the edge from vertex i to i + 1 is final
    while not all(done) and projector.count < max_lps:
        i = done.index(False)
        a, b = vertices[i], vertices[(i + 1) % len(vertices)]
        edge = b - a
        length = float(np.linalg.norm(edge))
        if length < 1e-9:
            done[i] = True
            continue
        normal = np.array([edge[1], -edge[0]]) / length
        point = projector.extreme(normal)
        if point is None or float(normal @ (point - a)) <= tolerance:
            done[i] = True
            continue
        vertices.insert(i + 1, point)
        done.insert(i + 1, False)
    polygon = _clean(np.array(vertices))
    if polygon is None:
        return None
    A, b = halfplanes(polygon)
    return SupportRegion(A, b, polygon, projector.count)


def _clean(vertices: np.ndarray) -> np.ndarray | None:
    """CCW vertices without duplicates and collinear points; None when the area is below ``_MIN_AREA``."""
    keep = [v for k, v in enumerate(vertices) if k == 0 or np.linalg.norm(v - vertices[k - 1]) > 1e-7]
    if len(keep) > 1 and np.linalg.norm(keep[-1] - keep[0]) <= 1e-7:
        keep.pop()
    pts = np.array(keep)
    if len(pts) < 3:
        return None
    x, y = pts[:, 0], pts[:, 1]
    area = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    if area < _MIN_AREA:
        return None
    prev, nxt = np.roll(pts, 1, axis=0), np.roll(pts, -1, axis=0)
    turn = (pts[:, 0] - prev[:, 0]) * (nxt[:, 1] - pts[:, 1]) - (pts[:, 1] - prev[:, 1]) * (
        nxt[:, 0] - pts[:, 0]
    )
    pts = pts[turn > 1e-12]
    return pts if len(pts) >= 3 else None
