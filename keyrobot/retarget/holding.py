"""The actuation-aware equilibrium test on every output frame of a retargeted motion.

Per frame, the contacts are the effectors the motion labels in contact (feet, seat, hands pushing,
none exempt), at the robot's own site poses, with their surfaces' normals and friction; the test
(``keyrobot.statics``) asks for contact forces that balance gravity about the robot's CoM, inside
the friction pyramids, with every joint torque ``g(q) - sum J^T f`` within the config's
``[statics] holding_torque_fraction`` of stall. Frames sharing a contact layout are tested in one
batch (vectorised assembly, one daqp QP per frame).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import mujoco
import numpy as np

from keyrobot.motion import Motion
from keyrobot.retarget.balance import (
    bears_on_corners,
    body_friction,
    contact_surfaces,
    patch_points,
    statics_contacts,
)
from keyrobot.retarget.kinematics import RobotKinematics
from keyrobot.robot_config import RobotConfig
from keyrobot.statics import gravity_torques, parse_statics_section, point_jacobians, solve_batch

_FAILURES_LISTED = 12
SUPPORT_REACH = 0.010  # m: a labelled contact whose site is farther from its target supports nothing


class Holding(NamedTuple):
    """Per output frame (T) and mapped effector (E): feasible (T,), margin (T,), limiting (T,) names,
    torque_fraction (T,), worst_joint (T,), forces (T, E, 3) [N] on the robot, active (T, E) contacts."""

    feasible: np.ndarray
    margin: np.ndarray
    limiting: list[str]
    torque_fraction: np.ndarray
    worst_joint: list[str]
    forces: np.ndarray
    active: np.ndarray
    names: list[str]
    normals: np.ndarray  # (T, E, 3) of each active contact's surface
    friction: np.ndarray  # (T, E) the statics' coefficient
    missed: np.ndarray  # (T, E) [m]: how far a labelled contact's site is from its target (0 when unlabelled)


def actuator_force_limits(model: mujoco.MjModel, joint_ids: list[int]) -> np.ndarray:
    """(J,) force range [N m] of the actuator driving each joint (inf when unlimited or absent)."""
    out = np.full(len(joint_ids), np.inf)
    for a in range(model.nu):
        if model.actuator_trnid[a, 0] in joint_ids and model.actuator_forcelimited[a]:
            out[joint_ids.index(int(model.actuator_trnid[a, 0]))] = float(np.abs(model.actuator_forcerange[a]).max())
    return out


def holding_test(
    kin: RobotKinematics,
    robot: RobotConfig,
    motion: Motion,
    effectors: list,
    scene: dict,
    targets_world: np.ndarray | None = None,
) -> Holding:
    """Test every frame of the robot ``motion`` (planned joint positions, IK contact labels).

    ``targets_world`` (T, E, 3): each effector's contact target per output frame; a labelled contact
    whose site is more than ``SUPPORT_REACH`` from it is not a support in that frame (it is in the air)."""
    statics = parse_statics_section(robot.section("statics"), str(robot.path))
    model, data = kin.model, kin.data
    names = [e.mapping.effector for e in effectors]
    columns = [motion.contact_names.index(n) if n in motion.contact_names else -1 for n in names]
    T, E = motion.num_frames, len(effectors)
    targets = np.full((T, E), -1, dtype=int)
    for k, c in enumerate(columns):
        if c >= 0:
            targets[:, k] = motion.contact_targets[:, c]
    labelled = targets >= 0
    active = labelled.copy()
    missed = np.zeros((T, E))
    bodies = [int(model.site_bodyid[e.site]) for e in effectors]
    floor = float(robot.section("safety").get("floor_friction", 1.0))
    surfaces = contact_surfaces(targets, motion.target_names, scene,
                                np.array([body_friction(model, b) for b in bodies]), statics.friction_margin, floor)  # fmt: skip
    joint_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in kin.joint_names]
    stall = statics.stall(actuator_force_limits(model, joint_ids))
    limit = statics.holding_torque_fraction * stall
    dofs = kin.joint_dof
    sites = [e.site for e in effectors]
    patches = [tuple(e.mapping.support_patch) for e in effectors]
    qpos = np.hstack([motion.root_position, motion.root_orientation, motion.joint_positions])
    mass = float(model.body_subtreemass[kin.base_body])
    J = len(dofs)
    com = np.empty((T, 3))
    gravity = np.empty((T, J))
    p_all = np.empty((T, E, 3))
    R_all = np.empty((T, E, 3, 3))
    for t in range(T):
        kin.set_qpos(qpos[t])
        com[t] = data.subtree_com[kin.base_body]
        gravity[t] = gravity_torques(model, data, dofs)
        p_all[t] = data.site_xpos[sites]
        R_all[t] = data.site_xmat[sites].reshape(-1, 3, 3)
    if targets_world is not None:
        missed = np.where(labelled, np.linalg.norm(p_all - targets_world, axis=2), 0.0)
        active &= missed <= SUPPORT_REACH
    # contact points of every effector in every frame, vectorised (patch corners in the surface plane)
    normals = np.where(active[..., None], surfaces.normals, [0.0, 0.0, 1.0])
    points_by_effector = []
    for k in range(E):
        if patches[k]:
            points_by_effector.append(patch_points(p_all[:, k], R_all[:, k], np.asarray(patches[k][:2]),
                                                   normals[:, k], bearing=bears_on_corners(names[k])))  # fmt: skip
        else:
            points_by_effector.append(p_all[:, k, None, :])
    # frames sharing a layout (active contacts, their normals and friction) are one batch
    signature = np.hstack([active, np.round(normals * active[..., None], 9).reshape(T, -1),
                           np.round(surfaces.friction * active, 9)])  # fmt: skip
    _, group_of = np.unique(signature, axis=0, return_inverse=True)
    feasible = np.zeros(T, bool)
    margin = np.full(T, -1.0)
    limiting = ["no contact"] * T
    fraction = np.full(T, np.nan)
    worst_joint = [""] * T
    forces = np.zeros((T, E, 3))
    for g in range(int(group_of.max()) + 1 if T else 0):
        rows = np.flatnonzero(group_of.ravel() == g)
        first = int(rows[0])
        keys = np.flatnonzero(active[first])
        if len(keys) == 0:
            for t in rows:
                j = int(np.argmax(np.abs(gravity[t]) / stall))
                fraction[t], worst_joint[t] = abs(gravity[t, j]) / stall[j], kin.joint_names[j]
            continue
        template = statics_contacts(names, patches, bodies, p_all[first], R_all[first], surfaces.normals[first],
                                    surfaces.friction[first], active[first])  # fmt: skip
        points = np.concatenate([points_by_effector[k][rows] for k in keys], axis=1)
        point_bodies = np.concatenate([np.full(points_by_effector[k].shape[1], bodies[k]) for k in keys])
        jac = np.empty((len(rows), points.shape[1], 3, J))
        for i, t in enumerate(rows):
            kin.set_qpos(qpos[t])
            jac[i] = point_jacobians(model, data, points[i], point_bodies, dofs)
        result = solve_batch(template, points, mass, com[rows], gravity[rows], jac, limit, stall, kin.joint_names)
        feasible[rows], margin[rows], fraction[rows] = result.feasible, result.margin, result.torque_fraction
        for i, t in enumerate(rows):
            limiting[t], worst_joint[t] = result.limiting[i], result.worst_joint[i]
        for c, k in enumerate(keys):
            forces[rows, k] = result.forces[:, c]
    return Holding(feasible, margin, limiting, fraction, worst_joint, forces, active, names, surfaces.normals,
                   surfaces.friction, missed)  # fmt: skip


def holding_report(holding: Holding, motion: Motion, robot: RobotConfig) -> dict[str, Any]:
    """The report's ``equilibrium`` entry: the worst frame, the worst torque, and the failing spans."""
    statics = parse_statics_section(robot.section("statics"), str(robot.path))
    T = len(holding.feasible)
    times = motion.times
    worst = int(np.argmin(holding.margin)) if T else 0
    torque = np.where(np.isnan(holding.torque_fraction), -np.inf, holding.torque_fraction)
    worst_t = int(np.argmax(torque)) if T else 0
    failures = []
    failed = ~holding.feasible
    t = 0
    while t < T:
        if not failed[t]:
            t += 1
            continue
        start = t
        while t < T and failed[t] and holding.limiting[t] == holding.limiting[start]:
            t += 1
        span = slice(start, t)
        k = start + int(np.argmin(holding.margin[span]))
        failures.append({
            "t_start": float(times[start]), "t_end": float(times[t - 1]), "frames": t - start,
            "limiting": holding.limiting[start], "worst_margin": float(holding.margin[k]),
            "contacts": [n for n, a in zip(holding.names, holding.active[k], strict=True) if a],
            "unreached": {n: round(1e3 * float(m), 1) for n, m in zip(holding.names, holding.missed[k], strict=True)
                          if m > SUPPORT_REACH},
        })  # fmt: skip
    return {
        "frames": T,
        "failed_frames": int(failed.sum()),
        "holding_torque_fraction": statics.holding_torque_fraction,
        "friction_margin": statics.friction_margin,
        "worst_margin": float(holding.margin[worst]) if T else None,
        "frame": worst,
        "time": float(times[worst]) if T else None,
        "limiting": holding.limiting[worst] if T else "",
        "contacts": [n for n, a in zip(holding.names, holding.active[worst], strict=True) if a] if T else [],
        "worst_torque_fraction": float(holding.torque_fraction[worst_t]) if T and np.isfinite(torque[worst_t]) else None,
        "torque_joint": holding.worst_joint[worst_t] if T else "",
        "torque_frame": worst_t,
        "unreached_support_frames": int((holding.missed > SUPPORT_REACH).any(axis=1).sum()),
        "support_reach_mm": 1e3 * SUPPORT_REACH,
        "failures": sorted(failures, key=lambda f: f["worst_margin"])[:_FAILURES_LISTED],
        "failure_spans": len(failures),
    }
