"""Whole-body differential IK per frame: a small QP on MuJoCo Jacobians, warm-started.

One Gauss-Newton step at configuration q solves for dq (nv: floating base + joints)::

    min  sum_k |W_k (J_k dq - e_k)|^2 + w_p^2 |dq_j - (q_posture - q_j)|^2 + lambda |dq|^2
    s.t. lower + margin <= q_j + dq_j <= upper - margin,  |dq| <= max_step     (joint limits, trust region)
         |q_j + dq_j - q_j,previous frame| <= k v_max dt                     (joint velocity limit)
         A_poly (c + J_com,xy dq) <= b_poly - com_margin                     (CoM over the supports)
         n_i' (J_2 - J_1) dq >= -0.5 (d_i - collision_distance)             (self-collision damper, per near pair)

with e_k the site position errors (and orientation errors as rotation vectors) of the
pelvis, feet, hands and seat tasks. Hinge-joint limits are linear in q, so they hold
exactly after integration (the QP's row bounds are the limits themselves); the CoM and
collision rows are re-linearised every iteration. Supporting contacts get large task
weights and frozen targets, so they do not slide.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from keyrobot.retarget.balance import SupportPolygon
from keyrobot.retarget.config import RetargetConfig
from keyrobot.retarget.kinematics import RobotKinematics
from keyrobot.retarget.qp import QPResult, solve_qp, solve_soft_qp

_COM_GUARD = 0.002  # m added to the CoM margin inside the IK, so re-linearisation error never crosses it
_CONVERGED_STEP = 1e-6
_COLLISION_GAIN = 0.5
_SLACK_WEIGHT = 1e4  # cost of violating a softened balance/collision row [1/m]
_ABSORBED_CONFLICT = 5e-4  # m of slack a step may take instead of dropping the velocity limit (< _COM_GUARD)


@dataclass
class FrameTask:
    """One site task in a frame: target position/rotation (world), weights [1/m], [1/rad].

    ``weight`` is a number or (3,) per world axis."""

    site: int
    p_target_world: np.ndarray
    R_target_world: np.ndarray
    weight: float | np.ndarray
    orientation_weight: float
    hard: bool = False  # a supporting contact: an equality row (kept while the QP stays feasible)


def rotation_error(R_target: np.ndarray, R_current: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) [rad], world frame, that turns R_current onto R_target."""
    E = R_target @ R_current.T
    v = 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    s = float(np.sqrt(v @ v))
    if s < 1e-9:
        return v
    c = 0.5 * (E[0, 0] + E[1, 1] + E[2, 2] - 1.0)
    return v * (np.arctan2(s, c) / s)


class FrameSolver:
    """Solves the per-frame IK; reuses the model's MjData and work arrays between frames."""

    def __init__(self, kin: RobotKinematics, config: RetargetConfig) -> None:
        self.kin = kin
        self.config = config
        nv = kin.nv
        self.lower_q = kin.lower + config.joint_margin
        self.upper_q = kin.upper - config.joint_margin
        narrow = self.lower_q > self.upper_q  # a range narrower than twice the margin: use its middle
        middle = 0.5 * (kin.lower + kin.upper)
        self.lower_q[narrow] = middle[narrow]
        self.upper_q[narrow] = middle[narrow]
        self.jq = kin.joint_qpos
        self.jd = kin.joint_dof
        self.eye = np.eye(nv)
        self.max_step = np.full(nv, config.max_step)
        self.collision_rows = 0
        self.iterations_used = 0
        self.qp_fallbacks = 0
        self.last_scene_rows = np.zeros(0, dtype=bool)

    def _staged_qp(
        self,
        H: np.ndarray,
        g: np.ndarray,
        groups: dict[str, tuple[np.ndarray, np.ndarray]],
        bounds: tuple[np.ndarray, np.ndarray],
        plain: tuple[np.ndarray, np.ndarray],
        equality: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[QPResult, np.ndarray, np.ndarray]:
        """Solve with every row group; on a conflict drop, in order, the CoM speed box and the
        joint velocity limit (time scaling restores it); if balance and self-collision still
        conflict, they become soft rows with heavily weighted slack (counted as a fallback).

        A conflict smaller than ``_ABSORBED_CONFLICT`` (inside the CoM guard) is absorbed as slack
        before the velocity limit is dropped: without the limit the step catches up on the tracking
        lag at once (chair_sit frame 190: 0.25 rad in one frame for a 0.3 mm conflict)."""
        stages = [
            (("balance", "box", "collision"), bounds),
            (("balance", "collision"), bounds),
            (("balance", "collision"), plain),
        ]
        result = None
        tried = set()
        upper, lower = plain
        for names, (upper, lower) in stages:
            present = tuple(n for n in names if n in groups)
            signature = (present, upper is plain[0])
            if signature in tried:
                continue
            tried.add(signature)
            if upper is plain[0] and present:
                absorbed = self._absorb_small_conflict(H, g, [groups[n] for n in present], equality, bounds)
                if absorbed is not None:
                    return absorbed, bounds[1], bounds[0]
            result = self._solve_with(H, g, equality, [groups[n] for n in present], lower, upper)
            if result.converged:
                break
        if result is None or not result.converged:
            # over-constrained: balance and collision rows become soft (slack, heavily weighted)
            self.qp_fallbacks += 1
            upper, lower = plain
            soft = [groups[n] for n in ("balance", "collision") if n in groups]
            A_soft = np.vstack([a for a, _ in soft]) if soft else np.zeros((0, H.shape[0]))
            b_soft = np.concatenate([v for _, v in soft]) if soft else np.zeros(0)
            if equality is not None:  # the supporting contacts stay exact if that is feasible
                result = solve_soft_qp(
                    H, g, equality[0], equality[1], A_soft, b_soft, _SLACK_WEIGHT, equality[0].shape[0],
                    lower, upper,
                )  # fmt: skip
                if result.converged:
                    return result, lower, upper
            no_rows = np.zeros((0, H.shape[0]))
            result = solve_soft_qp(H, g, no_rows, np.zeros(0), A_soft, b_soft, _SLACK_WEIGHT, 0, lower, upper)
        return result, lower, upper

    def _absorb_small_conflict(
        self,
        H: np.ndarray,
        g: np.ndarray,
        soft: list[tuple[np.ndarray, np.ndarray]],
        equality: tuple[np.ndarray, np.ndarray] | None,
        bounds: tuple[np.ndarray, np.ndarray],
    ) -> QPResult | None:
        """The step with the ``soft`` rows (balance, collision) as slack rows inside the velocity
        bounds, if no row needs more than ``_ABSORBED_CONFLICT`` [m] of slack; else None."""
        A_soft = np.vstack([a for a, _ in soft])
        b_soft = np.concatenate([v for _, v in soft])
        A_eq, b_eq = equality if equality is not None else (np.zeros((0, H.shape[0])), np.zeros(0))
        upper, lower = bounds
        result = solve_soft_qp(H, g, A_eq, b_eq, A_soft, b_soft, _SLACK_WEIGHT, A_eq.shape[0], lower, upper)
        if not result.converged or float(np.max(A_soft @ result.x - b_soft)) > _ABSORBED_CONFLICT:
            return None
        return result

    def _solve_with(
        self,
        H: np.ndarray,
        g: np.ndarray,
        equality: tuple[np.ndarray, np.ndarray] | None,
        groups: list[tuple[np.ndarray, np.ndarray]],
        lower: np.ndarray,
        upper: np.ndarray,
    ) -> QPResult:
        """The QP with the stance equalities (if any) first, then the inequality row groups, within the bounds."""
        blocks = ([equality] if equality is not None else []) + groups
        if not blocks:
            return solve_qp(H, g, np.zeros((0, H.shape[0])), np.zeros(0), 0, lower, upper)
        A = np.vstack([a for a, _ in blocks])
        b = np.concatenate([v for _, v in blocks])
        n_eq = 0 if equality is None else equality[0].shape[0]
        result = solve_qp(H, g, A, b, n_eq, lower, upper)
        return result._replace(active=[i - n_eq for i in result.active if i >= n_eq])

    def _collision_constraints(
        self, ignore: list[tuple[int, int]], protected: tuple[set[int], np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray]:
        m, d, kin = self.kin.model, self.kin.data, self.kin
        mujoco.mj_collision(m, d)
        n = d.ncon
        if n == 0:
            self.last_scene_rows = np.zeros(0, dtype=bool)
            return np.zeros((0, kin.nv)), np.zeros(0)
        contact = d.contact
        dist = contact.dist[:n]
        geoms = contact.geom[:n]
        # one row per geom pair: its closest contact point
        key = geoms[:, 0] * m.ngeom + geoms[:, 1]
        order = np.lexsort((dist, key))
        first = order[np.concatenate([[True], key[order][1:] != key[order][:-1]])]
        n = first.shape[0]
        frame = contact.frame[first]
        pos = contact.pos[first]
        pair_geoms = geoms[first]
        bodies = m.geom_bodyid[pair_geoms]
        scene_object = np.maximum(kin.geom_object[pair_geoms[:, 0]], kin.geom_object[pair_geoms[:, 1]])
        keep = np.ones(n, dtype=bool)
        for body, obj in ignore:
            keep &= ~((scene_object == obj) & ((bodies[:, 0] == body) | (bodies[:, 1] == body)))
        if not keep.all():
            first, frame, pos, bodies, scene_object = (
                first[keep],
                frame[keep],
                pos[keep],
                bodies[keep],
                scene_object[keep],
            )
            n = first.shape[0]
        rows = np.empty((n, kin.nv))
        both_stance = np.zeros(n, dtype=bool)
        jac1 = np.zeros((3, kin.nv))
        jac2 = np.zeros((3, kin.nv))
        for i in range(n):
            mujoco.mj_jac(m, d, jac1, None, pos[i], bodies[i, 0])
            mujoco.mj_jac(m, d, jac2, None, pos[i], bodies[i, 1])
            # distance grows when geom 2 moves along the normal (geom 1 -> geom 2) relative to geom 1
            rows[i] = -(frame[i, :3] @ (jac2 - jac1))
            # a supporting limb is not pushed aside by another limb: that limb must make room
            hits = (bodies[i, 0] in protected[0]) + (bodies[i, 1] in protected[0])
            if hits == 1 and kin.base_body not in (bodies[i, 0], bodies[i, 1]):
                rows[i, protected[1]] = 0.0
            elif hits == 2:  # two supporting limbs: their stances decide, the row could only conflict
                both_stance[i] = True
        # robot-robot pairs keep the collision distance; robot-scene pairs may touch, not penetrate.
        # Velocity damper: a step closes at most half of the remaining gap (and a pair already
        # too close recovers half of its shortfall), so the arms approach the body smoothly.
        d = dist[first]
        d_min = np.where(scene_object >= 0, 0.0, self.config.collision_distance)
        rhs = _COLLISION_GAIN * (d - d_min)
        if both_stance.any():
            rows, rhs, scene_object = rows[~both_stance], rhs[~both_stance], scene_object[~both_stance]
            n = rows.shape[0]
        self.last_scene_rows = scene_object >= 0
        self.collision_rows += n
        return rows, rhs

    def solve(
        self,
        qpos: np.ndarray,
        tasks: list[FrameTask],
        q_posture: np.ndarray,
        posture_weights: np.ndarray,
        polygons: list[tuple[SupportPolygon, np.ndarray | None]],
        com_box: tuple[np.ndarray, float] | None,
        iterations: int,
        ignore: list[tuple[int, int]] = (),  # type: ignore[assignment]
        q_step: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
        protected: tuple[set[int], np.ndarray] = (set(), np.zeros(0, dtype=int)),
    ) -> np.ndarray:
        """Iterate Gauss-Newton QP steps from ``qpos`` (nq,); returns the new qpos (a copy).

        ``polygons``: (polygon, floor) pairs the CoM must be inside (by the margin); ``floor`` (k,)
        per edge is the lowest right-hand side allowed (the rate limit of the CoM correction,
        from the frame's start), or None for the full margin now. ``com_box``: (p_com_xy (2,) of
        the previous frame, radius [m]): how far the CoM may move in this frame. ``ignore``:
        (robot body, scene object) pairs whose collisions are intended (a hand grasping a bar).
        ``q_step``: (lowest, highest) (J,) joint positions [rad] reachable from the previous frame
        at the IK velocity limit, and the base's largest displacement (6,) [m, rad] in this frame.
        ``protected``: (bodies, dofs) of the supporting limbs, which collision rows do not push.
        """
        kin, cfg = self.kin, self.config
        m, d = kin.model, kin.data
        q = qpos.copy()
        nv = kin.nv
        jd, jq = self.jd, self.jq
        w_post = cfg.posture_weight * posture_weights
        # a posture target beyond a limit (minus margin) would keep that bound active in every step
        q_posture = np.clip(q_posture, self.lower_q, self.upper_q)
        damping = cfg.damping * self.eye
        rows = sum(3 + (3 if t.orientation_weight > 0 else 0) for t in tasks) + 2
        J = np.zeros((rows, nv))
        e = np.zeros(rows)
        dq = np.zeros(nv)
        need_com = bool(polygons) or com_box is not None
        base_moved = np.zeros(6)  # base displacement in this frame so far (tangent space, approx.)
        for _ in range(iterations):
            kin.set_qpos(q)
            r = 0
            eq_A: list[np.ndarray] = []
            eq_b: list[np.ndarray] = []
            for task in tasks:
                jacp, jacr = kin.site_jacobian(task.site)
                p_site = d.site_xpos[task.site]
                w = np.asarray(task.weight)
                J[r : r + 3] = w * jacp if w.ndim == 0 else w[:, None] * jacp
                e[r : r + 3] = w * (task.p_target_world - p_site)
                r += 3
                if task.hard:
                    eq_A.append(jacp.copy())
                    eq_b.append(task.p_target_world - p_site)
                if task.orientation_weight > 0:
                    R_site = d.site_xmat[task.site].reshape(3, 3)
                    J[r : r + 3] = task.orientation_weight * jacr
                    e_rot = rotation_error(task.R_target_world, R_site)
                    e[r : r + 3] = task.orientation_weight * e_rot
                    r += 3
                    if task.hard:
                        eq_A.append(jacr.copy())
                        eq_b.append(e_rot)
            balance_A, balance_b = [], []
            if need_com:
                c = d.subtree_com[kin.base_body][:2]
                jac_com = kin.com_jacobian()[:2]
                J[r:] = 0.0
                e[r:] = 0.0
                for polygon, floor in polygons:
                    rhs = polygon.b - (cfg.com_margin + _COM_GUARD)
                    if floor is not None:
                        # anticipated polygon: never move further out; a soft pull brings the CoM in
                        violation = polygon.A @ c - rhs
                        worst = int(np.argmax(violation))
                        if violation[worst] > 0:
                            J[r:] = cfg.com_weight * jac_com
                            e[r:] = -cfg.com_weight * violation[worst] * polygon.A[worst]
                        rhs = np.maximum(rhs, floor)
                    balance_A.append(polygon.A @ jac_com)
                    balance_b.append(rhs - polygon.A @ c)
            H = J.T @ J + damping
            g = -(J.T @ e)
            H[jd, jd] += w_post**2
            g[jd] -= w_post**2 * (q_posture - q[jq])
            # joint limits and trust region, then the velocity limit where the limits allow it
            upper = self.max_step.copy()
            lower = -self.max_step.copy()
            upper[jd] = np.minimum(upper[jd], self.upper_q - q[jq])
            lower[jd] = np.maximum(lower[jd], self.lower_q - q[jq])
            lower = np.minimum(lower, upper)
            plain = (upper.copy(), lower.copy())
            if q_step is not None:
                q_lo, q_hi, base = q_step
                upper[jd] = np.maximum(np.minimum(upper[jd], q_hi - q[jq]), lower[jd])
                lower[jd] = np.minimum(np.maximum(lower[jd], q_lo - q[jq]), upper[jd])
                moved = base_moved + 0.0
                upper[:6] = np.minimum(upper[:6], base - moved)
                lower[:6] = np.maximum(lower[:6], -base - moved)
                lower[:6] = np.minimum(lower[:6], upper[:6])
            groups: dict[str, tuple[np.ndarray, np.ndarray]] = {}
            if balance_A:
                groups["balance"] = (np.vstack(balance_A), np.concatenate(balance_b))
            if com_box is not None:
                centre, radius = com_box
                groups["box"] = (
                    np.vstack([jac_com, -jac_com]),
                    np.concatenate([centre + radius - c, c - (centre - radius)]),
                )
            if cfg.collision_distance >= 0:
                rows_c, rhs_c = self._collision_constraints(ignore, protected)
                if rows_c.shape[0]:
                    groups["collision"] = (rows_c, rhs_c)
            equality = (np.vstack(eq_A), np.concatenate(eq_b)) if eq_A else None
            result, lower, upper = self._staged_qp(H, g, groups, (upper, lower), plain, equality)
            dq = result.x
            # Joint limits are linear in q: clip the round-off so they hold exactly.
            dq[jd] = np.clip(dq[jd], lower[jd], upper[jd])
            mujoco.mj_integratePos(m, q, dq, 1.0)
            base_moved += dq[:6]
            self.iterations_used += 1
            if float(dq @ dq) < _CONVERGED_STEP**2:
                break
        q[jq] = np.clip(q[jq], self.lower_q, self.upper_q)
        return q
