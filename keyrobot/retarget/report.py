"""The retargeting report: measured on the finished robot motion, as a dict and as text.

Per joint: the worst margin to its limits [rad], peak velocity [rad/s] and acceleration
[rad/s^2] against the limits. Per stance (effector, target, interval): the position
error to the frozen target and the stance sliding [mm]; unreached contacts say why.
Also self-collision and scene penetration [mm], the worst balance margin [mm] over the
quasi-static frames and the time-scaling factor.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from keyrobot.motion import Motion
from keyrobot.retarget.balance import patch_corners, signed_margin, support_polygon
from keyrobot.retarget.checks import CollisionChecker
from keyrobot.retarget.config import RetargetConfig
from keyrobot.retarget.kinematics import RobotKinematics
from keyrobot.retarget.sequence import SequenceInputs
from keyrobot.retarget.targets import contact_intervals
from keyrobot.retarget.timescale import TimeScaled, finite_differences
from keyrobot.robot_config import RobotConfig

REACH_TOLERANCE = 0.005  # m: a contact target counts as hit within this distance
_AT_LIMIT = 1e-3  # rad


def robot_qpos(motion: Motion) -> np.ndarray:
    """(T, 7 + J) MuJoCo configurations of a robot motion (base pose, then joints in order)."""
    return np.hstack([motion.root_position, motion.root_orientation, motion.joint_positions])


def site_trajectories(kin: RobotKinematics, qpos: np.ndarray, sites: list[int]) -> tuple[np.ndarray, ...]:
    """(p_sites_world (T, S, 3), R_sites_world (T, S, 3, 3), p_com_world (T, 3)) over the frames."""
    T = qpos.shape[0]
    p = np.empty((T, len(sites), 3))
    R = np.empty((T, len(sites), 3, 3))
    com = np.empty((T, 3))
    data = kin.data
    for t in range(T):
        kin.set_qpos(qpos[t])
        p[t] = data.site_xpos[sites]
        R[t] = data.site_xmat[sites].reshape(-1, 3, 3)
        com[t] = data.subtree_com[kin.base_body]
    return p, R, com


def _why_unreached(
    kin: RobotKinematics,
    config: RetargetConfig,
    site: str,
    q: np.ndarray,
    target: np.ndarray,
    com_margin: float | None,
) -> str:
    """Name what stops a site short of its target at configuration q: reach, limits, collisions, balance."""
    import mujoco

    reasons = []
    chain = kin.chain_joints(site)
    kin.set_qpos(kin.model.qpos0)
    m = kin.model
    bodies = sorted(
        {int(m.jnt_bodyid[j]) for j in range(m.njnt) if m.jnt_dofadr[j] in set(kin.joint_dof[chain])}
    )
    points = [kin.data.xpos[b].copy() for b in bodies] + [kin.data.site_xpos[kin.site_id[site]].copy()]
    reach = float(sum(np.linalg.norm(b - a) for a, b in itertools.pairwise(points)))
    kin.set_qpos(q)
    root = kin.data.xpos[bodies[0]] if bodies else kin.data.xpos[kin.base_body]
    distance = float(np.linalg.norm(target - root))
    if bodies and distance > reach:
        reasons.append(f"out of reach: the target is {distance:.3f} m from {m.body(bodies[0]).name if bodies else 'the base'}, "
                       f"the limb reaches {reach:.3f} m")  # fmt: skip
    joints = q[kin.joint_qpos[chain]]
    low = kin.lower[chain] + config.joint_margin
    high = kin.upper[chain] - config.joint_margin
    at_limit = [kin.joint_names[j] for j, v, lo, hi in zip(chain, joints, low, high, strict=True)
                if v <= lo + _AT_LIMIT or v >= hi - _AT_LIMIT]  # fmt: skip
    if at_limit:
        reasons.append(
            f"joint limit: {', '.join(at_limit)} at the limit (minus the {config.joint_margin:.2f} rad margin)"
        )
    mujoco.mj_collision(m, kin.data)
    limb = set(bodies)
    close = [(float(kin.data.contact.dist[i]), kin.data.contact.geom[i]) for i in range(kin.data.ncon)
             if kin.data.contact.dist[i] < config.collision_distance + 1e-3
             and limb & {int(m.geom_bodyid[g]) for g in kin.data.contact.geom[i]}]  # fmt: skip
    if close:
        dist, (g1, g2) = min(close, key=lambda item: item[0])
        reasons.append(f"self-collision: {m.geom(g1).name} is {1e3 * dist:.1f} mm from {m.geom(g2).name}")
    if com_margin is not None and com_margin < config.com_margin + 0.004:
        reasons.append(f"balance: the CoM is {1e3 * com_margin:.1f} mm inside the support polygon")
    if not reasons:
        reasons.append("the supporting contacts and the balance constraint take precedence")
    return "; ".join(reasons)


def _frame_com_margin(
    inputs: SequenceInputs, motion: Motion, p_sites: np.ndarray, R_sites: np.ndarray, com: np.ndarray, t: int
) -> float | None:
    """CoM distance [m] inside the polygon of the supports in contact at output frame t (None: no polygon)."""
    corners = []
    for k, e in enumerate(inputs.effectors):
        name = e.mapping.effector
        supporting = e.mapping.support_patch and name in motion.contact_names
        if supporting and motion.contact_targets[t, motion.contact_names.index(name)] >= 0:
            corners.append(patch_corners(p_sites[t, k], R_sites[t, k], e.mapping.support_points))
    polygon = support_polygon(np.vstack(corners)) if corners else None
    return None if polygon is None else signed_margin(polygon, com[t, :2])


def joint_rows(kin: RobotKinematics, robot: RobotConfig, motion: Motion) -> list[dict[str, Any]]:
    """Per joint of ``motion``: worst margin to the limits [rad], peak velocity and acceleration."""
    q = motion.joint_positions
    velocity, acceleration = finite_differences(motion.times, q)
    joints = []
    for j, name in enumerate(kin.joint_names):
        margin = np.minimum(q[:, j] - kin.lower[j], kin.upper[j] - q[:, j])
        joints.append({
            "name": name,
            "worst_margin": float(margin.min()),
            "frame": int(margin.argmin()),
            "peak_velocity": float(np.abs(velocity[:, j]).max()) if len(velocity) else 0.0,
            "velocity_limit": float(robot.max_velocity[j]),
            "peak_acceleration": float(np.abs(acceleration[:, j]).max()) if len(acceleration) else 0.0,
            "acceleration_limit": float(robot.max_acceleration[j]),
        })  # fmt: skip
    return joints


def build_report(
    kin: RobotKinematics,
    config: RetargetConfig,
    robot: RobotConfig,
    motion: Motion,
    inputs: SequenceInputs,
    timed: TimeScaled,
    scale: float,
    scene: dict,
) -> dict[str, Any]:
    """Measure the robot motion (kind robot) and return the report dict (JSON-serialisable)."""
    qpos = robot_qpos(motion)
    joints = joint_rows(kin, robot, motion)

    sites = [e.site for e in inputs.effectors]
    p_sites, R_sites, com = site_trajectories(kin, qpos, sites)
    # frames where a hand (an effector without a support patch) holds on: not a ground-polygon balance
    grasp = np.zeros(motion.num_frames, dtype=bool)
    if config.grasp_disables_balance:
        for e in inputs.effectors:
            if not e.mapping.support_patch and e.mapping.effector in motion.contact_names:
                grasp |= motion.contact_targets[:, motion.contact_names.index(e.mapping.effector)] >= 0
    contacts = []
    for k, e in enumerate(inputs.effectors):
        name = e.mapping.effector
        if name not in motion.contact_names:
            continue
        column = motion.contact_targets[:, motion.contact_names.index(name)]
        for start, end, index in contact_intervals(column):
            target = e.p_target_world[timed.source_frame[start:end]]
            error = np.linalg.norm(p_sites[start:end, k] - target, axis=1)
            sliding = np.linalg.norm(p_sites[start:end, k] - p_sites[start, k], axis=1)
            worst = int(error.argmax())
            entry = {
                "effector": name,
                "site": e.mapping.site,
                "target": motion.target_names[index],
                "t_start": float(motion.times[start]),
                "t_end": float(motion.times[end - 1]),
                "position_error_mm": 1e3 * float(error.max()),
                "sliding_mm": 1e3 * float(sliding.max()),
                "reached": bool(error.max() <= REACH_TOLERANCE),
                "reason": None,
            }
            if not entry["reached"]:
                entry["reason"] = (
                    f"misses by {entry['position_error_mm']:.1f} mm at t = {motion.times[start + worst]:.2f} s: "
                    + _why_unreached(
                        kin,
                        config,
                        e.mapping.site,
                        qpos[start + worst],
                        target[worst],
                        None
                        if grasp[start + worst]
                        else _frame_com_margin(inputs, motion, p_sites, R_sites, com, start + worst),
                    )
                )
            contacts.append(entry)

    quasi = np.zeros(motion.num_frames, dtype=bool)
    for a, b in motion.metadata.get("quasi_static", []):
        quasi |= (motion.times >= a - 1e-9) & (motion.times <= b + 1e-9)
    worst_balance: dict[str, Any] = {"margin_mm": None, "frame": None, "time": None, "frames_checked": 0}
    worst_balance["grasp_frames_skipped"] = int((quasi & grasp).sum())
    for t in np.flatnonzero(quasi & ~grasp):
        margin = _frame_com_margin(inputs, motion, p_sites, R_sites, com, int(t))
        if margin is None:
            continue
        worst_balance["frames_checked"] += 1
        if worst_balance["margin_mm"] is None or 1e3 * margin < worst_balance["margin_mm"]:
            worst_balance.update(margin_mm=1e3 * margin, frame=int(t), time=float(motion.times[t]))
    worst_balance["required_mm"] = 1e3 * config.com_margin

    checker = CollisionChecker(robot.mjcf_path, scene)
    self_hit, scene_hit = checker.run(qpos)
    return {
        "robot": robot.name,
        "scale": scale,
        "joint_margin": config.joint_margin,
        "joints": joints,
        "contacts": contacts,
        "self_collision": {
            "depth_mm": 1e3 * self_hit.depth,
            "frame": self_hit.frame,
            "pair": list(self_hit.pair),
        },
        "scene_penetration": {
            "depth_mm": 1e3 * scene_hit.depth,
            "frame": scene_hit.frame,
            "pair": list(scene_hit.pair),
        },
        "balance": worst_balance,
        "time_scaling": {
            "factor": timed.factor,
            "original_duration": float(timed.warp[-1] / timed.factor),
            "duration": float(motion.duration),
            "within_limits": timed.within_limits,
        },
    }


def format_report(report: dict[str, Any]) -> str:
    """The report as a plain-text table for the terminal."""
    lines = [
        f"retarget onto {report['robot']}: scale {report['scale']:.4f}, joint margin {report['joint_margin']:.3f} rad"
    ]
    lines.append(f"{'joint':<14}{'margin rad':>11}{'peak vel':>10}{'limit':>8}{'peak acc':>10}{'limit':>8}")
    for j in report["joints"]:
        lines.append(
            f"{j['name']:<14}{j['worst_margin']:>11.3f}{j['peak_velocity']:>10.2f}{j['velocity_limit']:>8.2f}"
            f"{j['peak_acceleration']:>10.1f}{j['acceleration_limit']:>8.1f}"
        )
    lines.append(f"{'contact':<10}{'target':<24}{'interval s':>14}{'error mm':>10}{'slide mm':>10}")
    for c in report["contacts"]:
        interval = f"{c['t_start']:.2f}-{c['t_end']:.2f}"
        lines.append(
            f"{c['effector']:<10}{c['target']:<24}{interval:>14}{c['position_error_mm']:>10.1f}{c['sliding_mm']:>10.2f}"
        )
        if c["reason"]:
            lines.append(f"  not reached: {c['reason']}")
    sc, pen = report["self_collision"], report["scene_penetration"]
    lines.append(
        f"self-collision: {sc['depth_mm']:.1f} mm"
        + (f" ({' / '.join(sc['pair'])})" if sc["depth_mm"] > 0 else "")
    )
    lines.append(
        f"scene penetration: {pen['depth_mm']:.1f} mm"
        + (f" ({' / '.join(pen['pair'])})" if pen["depth_mm"] > 0 else "")
    )
    b = report["balance"]
    if b["margin_mm"] is None:
        lines.append("balance: no quasi-static frame with a support polygon")
    else:
        lines.append(
            f"balance: worst CoM margin {b['margin_mm']:.1f} mm (required {b['required_mm']:.1f} mm) "
            f"at t = {b['time']:.2f} s over {b['frames_checked']} quasi-static frames"
            + (
                f" ({b['grasp_frames_skipped']} with a hand holding on not checked)"
                if b.get("grasp_frames_skipped")
                else ""
            )
        )
    ts = report["time_scaling"]
    lines.append(f"time scaling: x{ts['factor']:.3f} (duration {ts['duration']:.2f} s)"
                 + ("" if ts["within_limits"] else " -- limits NOT met"))  # fmt: skip
    perf = report.get("performance")
    if perf:
        lines.append(f"IK: {perf['frames']} frames at {perf['frames_per_second']:.0f} frames/s")
    return "\n".join(lines)
