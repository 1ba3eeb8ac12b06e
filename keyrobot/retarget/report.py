"""The retargeting report: measured on the finished robot motion, as a dict and as text.

Per joint: the worst margin to its limits [rad], peak velocity [rad/s] and acceleration
[rad/s^2] against the limits. Per stance (effector, target, interval): the position
error to the frozen target and the stance sliding [mm]; unreached contacts say why.
Also self-collision and scene penetration [mm], the worst balance margin [mm] over the
quasi-static frames (CoM inside the region of every contact, hands included), the
actuation-aware equilibrium test of every frame (``holding.py``) and the time-scaling factor.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from keyrobot.motion import Motion
from keyrobot.retarget.balance import (
    VERTICAL,
    balance_region,
    effector_points,
    signed_margin,
    statics_contacts,
    support_polygon,
)
from keyrobot.retarget.checks import CollisionChecker
from keyrobot.retarget.config import RetargetConfig
from keyrobot.retarget.holding import Holding, holding_report, holding_test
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
        reasons.append(f"balance: the CoM is {1e3 * com_margin:.1f} mm inside the support region")
    if not reasons:
        reasons.append("the supporting contacts and the balance constraint take precedence")
    return "; ".join(reasons)


class _Regions:
    """The CoM region of the contacts labelled at an output frame, at the sites' poses: the hull, exactly,
    when every normal is vertical; an LP region cached by the contacts rounded to 1 mm (its LPs cost ms)."""

    def __init__(self, inputs: SequenceInputs, holding: Holding, p_sites: np.ndarray, R_sites: np.ndarray, mass: float):
        self.inputs, self.holding, self.p, self.R, self.mass = inputs, holding, p_sites, R_sites, mass
        self.cache: dict[tuple, Any] = {}
        self.patched = [bool(e.mapping.support_patch) for e in inputs.effectors]
        self.half = [np.asarray(e.mapping.support_patch[:2], float) if e.mapping.support_patch else None
                     for e in inputs.effectors]  # fmt: skip
        self._corners: list[np.ndarray | None] | None = None  # per effector (T, 4, 2), built at the first ask

    def margin(self, t: int, com_xy: np.ndarray) -> float | None:
        """CoM distance [m] inside the region at output frame t (None: no region)."""
        h = self.holding
        active = h.active[t]
        if bool(np.all(h.normals[t, active, 2] >= VERTICAL)):
            # every normal vertical: the hull of the points, computed exactly at every frame (the stances'
            # sites move by micrometres between frames, so a cache by position never hit)
            polygon = support_polygon(self._vertical_points(t, active)) if active.any() else None
            return None if polygon is None else signed_margin(polygon, com_xy)
        # the LP region (milliseconds) is cached by the contacts to 1 mm; a point contact (a hand, no patch)
        # does not turn with its site, so its x axis is not part of the key
        key = tuple((k, *np.round(self.p[t, k], 3), *(np.round(self.R[t, k, :, 0], 3) if self.patched[k] else ()),
                     *np.round(h.normals[t, k], 6)) for k in np.flatnonzero(active))  # fmt: skip
        if key not in self.cache:
            effectors = self.inputs.effectors
            contacts = statics_contacts(
                h.names, [tuple(e.mapping.support_patch) for e in effectors], [-1] * len(effectors),
                self.p[t], self.R[t], h.normals[t], h.friction[t], active,
            )  # fmt: skip
            self.cache[key] = balance_region(contacts, self.mass)
        region = self.cache[key]
        return None if region is None else signed_margin(region, com_xy)

    def _vertical_points(self, t: int, active: np.ndarray) -> np.ndarray:
        """(M, 2) the active contacts' points projected on the ground at frame t, all normals vertical: a patch
        effector's rectangle turned by its site's x axis in the horizontal plane, a point effector's point
        (what ``statics_contacts`` builds, without the statics objects)."""
        if self._corners is None:  # every frame's corners at once (patch_points is per frame; 1 ms a call)
            up = np.broadcast_to([0.0, 0.0, 1.0], (self.p.shape[0], 3))
            self._corners = [
                effector_points(self.holding.names[k], tuple(self.half[k]), self.p[:, k], self.R[:, k], up)[:, :, :2]
                if self.patched[k] else None
                for k in range(self.p.shape[1])
            ]  # fmt: skip
        corners = self._corners
        return np.concatenate([self.p[t, k, None, :2] if corners[k] is None else corners[k][t]
                               for k in np.flatnonzero(active)])  # fmt: skip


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
    targets_world = np.stack([e.p_target_world[timed.source_frame] for e in inputs.effectors], axis=1)
    holding = holding_test(kin, robot, motion, inputs.effectors, scene, targets_world)
    p_sites, R_sites, com = site_trajectories(kin, qpos, sites)
    regions = _Regions(inputs, holding, p_sites, R_sites, float(kin.model.body_subtreemass[kin.base_body]))
    weight = 9.81 * float(kin.model.body_subtreemass[kin.base_body])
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
                # the equilibrium test's force on this contact (load-spreading solution) [N] and in body weights
                "planned_force_n": float(np.linalg.norm(holding.forces[start:end, k], axis=1).mean()),
                "planned_force_bw": float(np.linalg.norm(holding.forces[start:end, k], axis=1).mean() / weight),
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
                        regions.margin(start + worst, com[start + worst, :2]),
                    )
                )
            contacts.append(entry)

    quasi = np.zeros(motion.num_frames, dtype=bool)
    for a, b in motion.metadata.get("quasi_static", []):
        quasi |= (motion.times >= a - 1e-9) & (motion.times <= b + 1e-9)
    worst_balance: dict[str, Any] = {"margin_mm": None, "frame": None, "time": None, "frames_checked": 0}
    worst_balance["frames_without_region"] = 0
    # the margin each frame was held to (smaller while a seat lands: sequence_inputs' com_margin)
    required = np.full(motion.num_frames, config.com_margin)
    if inputs.com_margin is not None:
        required = inputs.com_margin[timed.source_frame]
    worst_balance["required_mm"] = 1e3 * config.com_margin
    shortfall = None
    for t in np.flatnonzero(quasi):
        margin = regions.margin(int(t), com[t, :2])
        if margin is None:
            worst_balance["frames_without_region"] += 1
            continue
        worst_balance["frames_checked"] += 1
        if shortfall is None or margin - required[t] < shortfall:
            shortfall = margin - required[t]
            worst_balance.update(
                margin_mm=1e3 * margin, frame=int(t), time=float(motion.times[t]), required_mm=1e3 * required[t]
            )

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
        "equilibrium": holding_report(holding, motion, robot),
        "_planned_forces": np.round(np.linalg.norm(holding.forces, axis=2), 2),  # popped by retarget()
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
    for seat in report.get("seat_contact", []):  # plan time: the stances before time scaling
        moved = "kept" if seat["shift_mm"] == 0 else f"moved {seat['shift_mm']:+.1f} mm"
        measured = f", measured on {seat['measured_on']}" if "measured_on" in seat else ""
        lines.append(
            f"seat {seat['target']} (plan {seat['t_start']:.2f}-{seat['t_end']:.2f} s): lowest geoms "
            f"{seat['mean_depth_mm']:.1f} mm deep (held at {seat['press_mm']:.1f}{measured}), targets {moved}"
        )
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
        lines.append("balance: no quasi-static frame with a support region")
    else:
        lines.append(
            f"balance: worst CoM margin {b['margin_mm']:.1f} mm (required {b['required_mm']:.1f} mm) "
            f"at t = {b['time']:.2f} s over {b['frames_checked']} quasi-static frames"
            + (f"; {b['frames_without_region']} without a support region" if b.get("frames_without_region") else "")
        )
    q = report.get("equilibrium")
    if q:
        torque = "" if q["worst_torque_fraction"] is None else (
            f"; worst torque {q['worst_torque_fraction']:.2f} of stall ({q['torque_joint']}, frame {q['torque_frame']})")
        lines.append(
            f"equilibrium (torques <= {q['holding_torque_fraction']:.2f} of stall, friction x {1 - q['friction_margin']:.2f}): "
            f"{q['frames'] - q['failed_frames']}/{q['frames']} frames hold; worst margin {q['worst_margin']:.2f} "
            f"at t = {q['time']:.2f} s ({q['limiting']}; contacts {', '.join(q['contacts']) or 'none'}){torque}"
        )
        if q.get("unreached_support_frames"):
            lines.append(f"  {q['unreached_support_frames']} frames with a labelled contact more than "
                         f"{q['support_reach_mm']:.0f} mm from its target: not counted as a support")  # fmt: skip
        for f in q["failures"][:5]:
            missed = "".join(f"; {n} {mm:.0f} mm off its target" for n, mm in f.get("unreached", {}).items())
            lines.append(f"  cannot hold {f['t_start']:.2f}-{f['t_end']:.2f} s ({f['frames']} frames): {f['limiting']} "
                         f"(margin {f['worst_margin']:.2f}; contacts {', '.join(f['contacts']) or 'none'}{missed})")  # fmt: skip
    ts = report["time_scaling"]
    lines.append(f"time scaling: x{ts['factor']:.3f} (duration {ts['duration']:.2f} s)"
                 + ("" if ts["within_limits"] else " -- limits NOT met"))  # fmt: skip
    perf = report.get("performance")
    if perf:
        lines.append(f"IK: {perf['frames']} frames at {perf['frames_per_second']:.0f} frames/s")
    return "\n".join(lines)
