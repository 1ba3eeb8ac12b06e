"""Static equilibrium of a pose on unilateral frictional contacts, optionally actuation-aware.

Unknowns: the pyramid edge coefficients ``lambda >= 0`` of every contact point (``contacts.py``),
in units of the robot's weight W = m |g|. One QP (daqp) per test::

    min   sum_p (|f_p|^2 + w_t |f_p,t|^2) / W^2 + w_tau sum_j (tau_j / tau_hold_j)^2 + eps |lambda|^2
    s.t.  sum_p f_p = -m g,   sum_p (p - c) x f_p = 0                         (forces, moments about the CoM)
          lambda >= 0                                                        (push only, inside the cones)
          -tau_hold <= tau = g(q) - sum_p J_p^T f_p <= tau_hold               (when an Actuation is given)

Result (``Equilibrium``): ``feasible``; ``margin``, the smaller of the free friction capacity
``1 - max_c |F_t| / (mu F_n)`` (of each contact's resultant carrying at least 1 % of W) and the free holding torque ``1 - max_j |tau_j| / tau_hold_j`` of the
solution (1: nothing used, 0: at a limit, < 0: infeasible; -1 when no contact forces at all can
balance the pose), with ``limiting`` naming the contact or joint; the force per contact; the worst
joint and its torque as a fraction of stall. The margin is that of the load-spreading solution, so
it is a lower bound on what the best force distribution would leave.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import daqp
import numpy as np

from keyrobot.statics.contacts import EDGES, Contact, pyramids
from keyrobot.vectors import cross

GRAVITY = np.array([0.0, 0.0, -9.81])
TORQUE_WEIGHT = 0.1  # weight of the squared torque fractions against the squared force fractions
TANGENTIAL_WEIGHT = 10.0  # extra weight of the squared tangential forces: friction only where it is needed
_REGULARISATION = 1e-6
_INF = 1e30
_EQUALITY, _OPTIMAL = 5, 1
_LOADED = 0.01  # of W: a contact carrying less is not judged on its friction (its direction is noise)


class Actuation(NamedTuple):
    """Joint-space terms at one configuration (J joints, P contact points in ``assemble`` order).

    gravity (J,): g(q), the joint torques that hold the pose with no contact [N m]; jacobians
    (P, 3, J): translational Jacobians of the contact points, joint columns; limit (J,): allowed
    holding torque [N m]; stall (J,) [N m]; names: J joint names."""

    gravity: np.ndarray
    jacobians: np.ndarray
    limit: np.ndarray
    stall: np.ndarray
    names: tuple[str, ...]


class Assembled(NamedTuple):
    """The contact points and pyramid edges of a contact set, stacked (P points, G = P * EDGES edges).

    points (P, 3) [m]; contact_of_point (P,); normals (P, 3); friction (P,); edges (G, 3); point_of_edge (G,)."""

    points: np.ndarray
    contact_of_point: np.ndarray
    normals: np.ndarray
    friction: np.ndarray
    edges: np.ndarray
    point_of_edge: np.ndarray


class Equilibrium(NamedTuple):
    """The outcome of one test; forces (C, 3) [N] on the robot, per contact, world frame; torques (J,) [N m]."""

    feasible: bool
    margin: float
    limiting: str
    forces: np.ndarray
    friction_usage: float
    torque_fraction: float
    worst_joint: str
    torques: np.ndarray


class _Layout(NamedTuple):
    """What depends only on the contacts' point counts, normals and friction (cached between frames)."""

    contact_of_point: np.ndarray
    normals: np.ndarray  # (P, 3)
    friction: np.ndarray  # (P,)
    edges: np.ndarray  # (G, 3)
    point_of_edge: np.ndarray
    hessian: np.ndarray  # (G, G) force-spreading term plus regularisation
    summing: np.ndarray  # (C, P) point -> contact
    contact_normals: np.ndarray  # (C, 3)
    contact_friction: np.ndarray  # (C,)
    bounds: tuple[np.ndarray, np.ndarray, np.ndarray]  # lambda >= 0 and the 6 equalities: upper, lower, sense


_LAYOUTS: dict[tuple, _Layout] = {}


def _layout(contacts: Sequence[Contact]) -> _Layout:
    counts = tuple(len(c.points) for c in contacts)
    normals = np.array([c.normal for c in contacts], dtype=float).reshape(-1, 3)
    friction = np.array([c.friction for c in contacts], dtype=float)
    key = (counts, normals.tobytes(), friction.tobytes())
    layout = _LAYOUTS.get(key)
    if layout is not None:
        return layout
    contact_of_point = np.repeat(np.arange(len(contacts)), counts)
    P = len(contact_of_point)
    edges = np.repeat(pyramids(normals, friction), counts, axis=0).reshape(-1, 3)
    point_of_edge = np.repeat(np.arange(P), EDGES)
    G = P * EDGES
    edge_normals = normals[contact_of_point][point_of_edge]
    tangential = edges - np.einsum("gk,gk->g", edges, edge_normals)[:, None] * edge_normals
    same_point = point_of_edge[:, None] == point_of_edge[None, :]
    hessian = 2.0 * (edges @ edges.T + TANGENTIAL_WEIGHT * tangential @ tangential.T) * same_point
    hessian[np.diag_indices(G)] += _REGULARISATION
    summing = (contact_of_point[None, :] == np.arange(len(contacts))[:, None]).astype(float)
    bounds = (
        np.full(G + 6, _INF),
        np.concatenate([np.zeros(G), np.full(6, -_INF)]),
        np.concatenate([np.zeros(G, np.int32), np.full(6, _EQUALITY, np.int32)]),
    )
    layout = _Layout(contact_of_point, normals[contact_of_point], friction[contact_of_point], edges,
                     point_of_edge, hessian, summing, normals, friction, bounds)  # fmt: skip
    if len(_LAYOUTS) > 256:
        _LAYOUTS.clear()
    _LAYOUTS[key] = layout
    return layout


def assemble(contacts: Sequence[Contact]) -> Assembled:
    """Stack the points and pyramid edges of ``contacts`` (one pyramid per contact, repeated per point)."""
    layout = _layout(contacts)
    points = np.vstack([c.points for c in contacts]) if contacts else np.zeros((0, 3))
    return Assembled(points, layout.contact_of_point, layout.normals, layout.friction, layout.edges,
                     layout.point_of_edge)  # fmt: skip


def wrench_rows(asm: Assembled, about: np.ndarray) -> np.ndarray:
    """(6, G): the net force (3 rows) and the moment about ``about`` (3 rows) of unit edge coefficients."""
    arms = asm.points[asm.point_of_edge] - about
    return np.vstack([asm.edges.T, cross(arms, asm.edges).T])


def torque_rows(asm: Assembled, actuation: Actuation, weight: float) -> np.ndarray:
    """(J, G): d tau / d lambda = -W J_p^T u (lambda in units of the weight W)."""
    P = asm.points.shape[0]
    rows = np.einsum("pkj,pek->jpe", actuation.jacobians, asm.edges.reshape(P, EDGES, 3))
    return -weight * rows.reshape(rows.shape[0], P * EDGES)


class BatchResult(NamedTuple):
    """The tests of T frames of one contact layout: feasible (T,), margin (T,), limiting (T,) names,
    forces (T, C, 3) [N], friction_usage (T,), torque_fraction (T,) (nan without actuation),
    worst_joint (T,) names, torques (T, J) [N m]."""

    feasible: np.ndarray
    margin: np.ndarray
    limiting: list[str]
    forces: np.ndarray
    friction_usage: np.ndarray
    torque_fraction: np.ndarray
    worst_joint: list[str]
    torques: np.ndarray

    def frame(self, t: int) -> Equilibrium:
        """The result of frame ``t`` alone."""
        return Equilibrium(bool(self.feasible[t]), float(self.margin[t]), self.limiting[t], self.forces[t],
                           float(self.friction_usage[t]), float(self.torque_fraction[t]), self.worst_joint[t],
                           self.torques[t])  # fmt: skip


def solve_batch(
    contacts: Sequence[Contact],
    points: np.ndarray,
    mass: float,
    com: np.ndarray,
    gravity_torque: np.ndarray | None = None,
    jacobians: np.ndarray | None = None,
    limit: np.ndarray | None = None,
    stall: np.ndarray | None = None,
    joint_names: tuple[str, ...] = (),
    gravity: np.ndarray = GRAVITY,
    torque_weight: float = TORQUE_WEIGHT,
) -> BatchResult:
    """The equilibrium tests of T frames that share one contact layout (``contacts``: names, point
    counts, normals, friction), with the points moving: ``points`` (T, P, 3) [m], ``com`` (T, 3).

    Actuation-aware when ``gravity_torque`` (T, J), ``jacobians`` (T, P, 3, J), ``limit`` and ``stall``
    (J,) [N m] are given. The assembly is vectorised over the frames; only the QP runs per frame."""
    layout = _layout(contacts)
    T = points.shape[0]
    G = layout.edges.shape[0]
    weight = float(mass * np.linalg.norm(gravity))
    arms = points[:, layout.point_of_edge] - com[:, None, :]
    A_eq = np.empty((T, 6, G))
    A_eq[:, :3] = layout.edges.T
    A_eq[:, 3:] = np.transpose(cross(arms, layout.edges[None]), (0, 2, 1))
    target = np.concatenate([-mass * np.asarray(gravity, float) / weight, np.zeros(3)])
    upper0, lower0, sense0 = layout.bounds
    upper0, lower0 = upper0.copy(), lower0.copy()
    upper0[G:] = lower0[G:] = target
    torque = gravity_torque is not None and jacobians is not None and limit is not None and stall is not None
    J = len(limit) if torque and limit is not None else 0
    H = layout.hessian[None]  # (1, G, G) without torques: one Hessian for every frame
    f = np.zeros((T, G))
    B = np.zeros((T, 0, G))
    if torque:
        edges_p = layout.edges.reshape(-1, EDGES, 3).transpose(0, 2, 1)  # (P, 3, E)
        B = -weight * np.matmul(np.swapaxes(jacobians, 2, 3), edges_p)  # (T, P, J, E)
        B = np.ascontiguousarray(np.swapaxes(B, 1, 2)).reshape(T, J, G)
        scale = 1.0 / np.maximum(limit, 1e-9)
        Bs = B * scale[None, :, None]
        BsT = np.swapaxes(Bs, 1, 2)
        H = layout.hessian + (2.0 * torque_weight) * np.matmul(BsT, Bs)
        f = (2.0 * torque_weight) * np.matmul(BsT, (gravity_torque * scale)[:, :, None])[:, :, 0]
        A_full = np.ascontiguousarray(np.concatenate([A_eq, B], axis=1))
        upper = np.concatenate([np.broadcast_to(upper0, (T, G + 6)), limit - gravity_torque], axis=1)
        lower = np.concatenate([np.broadcast_to(lower0, (T, G + 6)), -limit - gravity_torque], axis=1)
        sense = np.concatenate([sense0, np.zeros(J, np.int32)])
    X = np.zeros((T, G))
    solved = np.zeros(T, bool)  # within every limit asked for
    held = np.zeros(T, bool)  # some contact forces balance the pose (torques aside)
    for t in range(T):
        if torque:
            x, _, flag, _ = daqp.solve(H[t], f[t], A_full[t], upper[t], lower[t], sense)
            if flag == _OPTIMAL:
                X[t], solved[t], held[t] = x, True, True
                continue
        x, _, flag, _ = daqp.solve(H[t if torque else 0], f[t], A_eq[t], upper0, lower0, sense0)
        if flag == _OPTIMAL:
            X[t], held[t] = x, True
    X = np.maximum(X, 0.0)
    forces_p = np.einsum("tpe,pek->tpk", X.reshape(T, -1, EDGES), layout.edges.reshape(-1, EDGES, 3))
    resultant = np.einsum("cp,tpk->tck", layout.summing, forces_p)  # (T, C, 3) in weights
    forces = weight * resultant
    # Coulomb on each contact's resultant (a rectangle's wrench cone bounds its resultant by mu f_n)
    normals_c, friction_c = layout.contact_normals, layout.contact_friction
    fn = np.einsum("tck,ck->tc", resultant, normals_c)
    ft = np.sqrt(np.maximum(np.einsum("tck,tck->tc", resultant, resultant) - fn * fn, 0.0))
    loaded = (fn > _LOADED) & (friction_c > 0)
    usage_c = np.where(loaded, ft / np.maximum(friction_c * fn, 1e-300), 0.0)
    worst_c = np.argmax(usage_c, axis=1)
    usage = usage_c[np.arange(T), worst_c]
    margin = 1.0 - usage
    names = [c.name for c in contacts]
    limiting = [names[i] for i in worst_c]
    torques = np.zeros((T, J))
    fraction = np.full(T, np.nan)
    worst_joint = [""] * T
    if torque and limit is not None and stall is not None and gravity_torque is not None:
        torques = gravity_torque + np.matmul(B, X[:, :, None])[:, :, 0]
        relative = np.abs(torques) / limit
        j = np.argmax(relative, axis=1)
        rows = np.arange(T)
        fraction = np.abs(torques[rows, j]) / stall[j]
        worst_joint = [joint_names[k] for k in j]
        torque_margin = 1.0 - relative[rows, j]
        by_torque = torque_margin < margin
        margin = np.where(by_torque, torque_margin, margin)
        limiting = [worst_joint[t] if by_torque[t] else limiting[t] for t in range(T)]
        g_only = np.argmax(np.abs(gravity_torque) / stall, axis=1)
    else:
        solved = held
    for t in np.flatnonzero(~held):  # no contact forces balance the pose: outside the support region
        margin[t], limiting[t], usage[t] = -1.0, "support", 0.0
        forces[t] = 0.0
        if torque and stall is not None and gravity_torque is not None:
            torques[t] = 0.0
            k = int(g_only[t])
            fraction[t], worst_joint[t] = abs(gravity_torque[t, k]) / stall[k], joint_names[k]
    return BatchResult(solved, margin, limiting, forces, usage, fraction, worst_joint, torques)


def solve_equilibrium(
    contacts: Sequence[Contact],
    mass: float,
    com: np.ndarray,
    actuation: Actuation | None = None,
    gravity: np.ndarray = GRAVITY,
    torque_weight: float = TORQUE_WEIGHT,
) -> Equilibrium:
    """Test whether the pose (CoM ``com`` (3,) [m], ``mass`` [kg]) can be held on ``contacts``.

    With ``actuation`` the joint torques must also stay within ``actuation.limit``.
    """
    J = 0 if actuation is None else len(actuation.limit)
    if not contacts:
        return _unsupported(0, actuation, np.zeros(J))
    points = np.vstack([c.points for c in contacts])[None]
    com = np.asarray(com, float)[None]
    if actuation is None:
        return solve_batch(contacts, points, mass, com, gravity=gravity).frame(0)
    return solve_batch(
        contacts, points, mass, com, actuation.gravity[None], actuation.jacobians[None], actuation.limit,
        actuation.stall, actuation.names, gravity, torque_weight,
    ).frame(0)  # fmt: skip


def _unsupported(C: int, actuation: Actuation | None, torques: np.ndarray) -> Equilibrium:
    """No contact forces balance the pose: the CoM is outside the contacts' support region."""
    fraction = float("nan")
    worst = ""
    if actuation is not None and len(actuation.limit):
        j = int(np.argmax(np.abs(actuation.gravity) / actuation.stall))
        fraction, worst = float(abs(actuation.gravity[j]) / actuation.stall[j]), actuation.names[j]
    return Equilibrium(False, -1.0, "support", np.zeros((C, 3)), 0.0, fraction, worst, torques)
