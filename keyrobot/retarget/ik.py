"""Whole-body differential IK per frame: one small QP on MuJoCo Jacobians per Gauss-Newton step, warm-started.

A step at configuration q solves for dq (nv: floating base 6 + joints; solver: daqp, ``qp.py``)::

    min  sum_k |W_k (J_k dq - e_k)|^2 + w_p^2 |dq_j - (q_posture - q_j)|^2 + lambda |dq|^2
    s.t. J_s dq = e_s                                          supporting contacts (stance feet, seat): exact
         lower + margin <= q_j + dq_j <= upper - margin,  |dq| <= max_step     joint limits, trust region
         |q_j + dq_j - q_j,previous frame| <= k v_max dt                      joint velocity limit
         A_poly (c + J_com,xy dq) <= b_poly - com_margin                      CoM inside the supports
         |c + J_com,xy dq - c_previous frame| <= com_speed dt                  CoM speed box
         n_i' (J_2 - J_1) dq >= -0.5 (d_i - d_min)        self-collision / floor damper, per near geom pair

e_k are the site position errors and world-frame rotation vectors of the pelvis, feet, hands
and seat tasks; J_s, e_s the rows of the supporting tasks. The limits and the trust region
are the QP's simple bounds (hinge limits are linear in q, so they hold exactly after
integration); the CoM and collision rows are re-linearised every step. When the rows conflict,
``FrameSolver._staged_qp`` relaxes them in stages (CoM speed box, then the velocity limit,
then balance and collision rows with slack, the stance equalities last) and counts the frame
as a fallback; a QP that daqp reports infeasible, including contradicting equalities, is
never used as a step.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from keyrobot.retarget.balance import SupportPolygon
from keyrobot.retarget.config import RetargetConfig
from keyrobot.retarget.kinematics import RobotKinematics
from keyrobot.retarget.qp import NO_BOUND, QPResult, solve_assembled, solve_qp, solve_soft_qp

_COM_GUARD = 0.002  # m added to the CoM margin inside the IK, so re-linearisation error never crosses it
_CONVERGED_STEP = 1e-6
_ADAPT_BELOW = 0.5  # of max_step: steps this small are the model's own, not the trust region's
_SCALE_RANGE = (0.3, 4.0)  # the step scales ``step_scale`` may choose
_STEADY_RATIO = 0.95  # |ratio| of consecutive steps above which the factor is not trusted
_COLLISION_GAIN = 0.5
_SLACK_WEIGHT = 1e4  # cost of violating a softened balance/collision row [1/m]
_FIRST = np.ones(1, dtype=bool)
# (3, 9): r @ _LEVI_CIVITA reshaped (3, 3) is the cross-product matrix of r, [r]x n = r x n
_LEVI_CIVITA = np.array(
    [[0, 0, 0, 0, 0, -1, 0, 1, 0], [0, 0, 1, 0, 0, 0, -1, 0, 0], [0, -1, 0, 1, 0, 0, 0, 0, 0]], float
)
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
    hard: bool = False  # a supporting contact: equality rows (kept unless even the softened QP is infeasible)
    hard_orientation: bool = True  # with ``hard``: its orientation rows are equalities too (else weighted)


def _quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (4,) w-first of a rotation matrix (3, 3)."""
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, R.reshape(9))
    return quat


def rotation_error(R_target: np.ndarray, R_current: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) [rad], world frame, that turns R_current onto R_target (as the IK's tasks)."""
    q_current, q_error, out = _quaternion(R_current), np.empty(4), np.empty(3)
    mujoco.mju_negQuat(q_current, q_current)
    mujoco.mju_mulQuat(q_error, _quaternion(R_target), q_current)
    mujoco.mju_quat2Vel(out, q_error, 1.0)
    return out


def step_scale(step: np.ndarray, previous: np.ndarray, scale: float) -> float:
    """The scale for ``step`` (nv,), the Gauss-Newton step after ``previous`` (nv,) was taken scaled by ``scale``.

    Near a solution Gauss-Newton with conflicting tasks converges linearly: each step is ``c`` times what
    would land on the fixed point, with ``c`` steady (op3/chair_sit's first frame: 1.82, every step
    overshooting, 60 iterations to converge; with an active collision or margin row 0.5, each step half of
    it). The ratio of consecutive steps r = step.previous / |previous|^2 is 1 - c * scale, so the next
    scale is 1 / c = scale / (1 - r), kept within ``_SCALE_RANGE``. The fixed point is the same."""
    ratio = float(step.dot(previous) / max(float(previous.dot(previous)), 1e-300))
    gain = (1.0 - ratio) / scale
    if abs(ratio) >= _STEADY_RATIO or gain <= 0:
        return 1.0
    return float(min(_SCALE_RANGE[1], max(_SCALE_RANGE[0], 1.0 / gain)))


def _contiguous(index: np.ndarray) -> np.ndarray | slice:
    """``index`` as a slice when it is a contiguous ascending range, else unchanged."""
    if index.size and np.array_equal(index, np.arange(index[0], index[0] + index.size)):
        return slice(int(index[0]), int(index[0]) + index.size)
    return index


def kinematic_chains(model: mujoco.MjModel) -> np.ndarray:
    """(nbody, nv) 1.0 where a dof moves the body (the dofs mj_jac walks from the body to the root)."""
    chains = np.zeros((model.nbody, model.nv))
    for body in range(model.nbody):
        moving = body
        while moving and not model.body_dofnum[moving]:  # a fixed body moves with its parent
            moving = model.body_parentid[moving]
        if not moving:
            continue
        dof = model.body_dofadr[moving] + model.body_dofnum[moving] - 1
        while dof >= 0:
            chains[body, dof] = 1.0
            dof = model.dof_parentid[dof]
    return chains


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
        # the same as slices where they are contiguous (the OP3's): views instead of fancy indexing
        self._jq_index, self._jd_index = _contiguous(self.jq), _contiguous(self.jd)
        self.max_step = np.full(nv, config.max_step)
        self._damping = config.damping * np.eye(nv)
        self._priors: dict[bytes, np.ndarray] = {}
        self._chain = kinematic_chains(kin.model)
        roots = np.unique(kin.model.body_rootid[kin.model.body_dofnum > 0])
        if roots.shape[0] != 1:
            raise ValueError(
                f"the retargeting model must be one kinematic tree under the base, it has {roots.shape[0]}"
            )
        self._root = int(roots[0])
        self._pair_key = np.array([kin.model.ngeom, 1])
        self._pair_tables: dict[tuple[frozenset[int], bytes], tuple[np.ndarray, np.ndarray]] = {}
        self._intended_tables: dict[tuple[tuple[int, int], ...], np.ndarray] = {}
        self._geom_tables: dict[tuple, tuple[object, tuple[np.ndarray, ...]]] = {}
        self.collision_rows = 0
        self.iterations_used = 0
        self.qp_fallbacks = 0
        self._stances_dropped = False  # the last step had to let its stances go (see _staged_qp)
        self.last_scene_rows = np.zeros(0, dtype=bool)
        self._jacobians: dict[int, tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]]] = {}
        self._last_posture: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._jac_com = np.zeros((3, nv))
        self._box_rows = np.empty((4, nv))  # the CoM speed box's rows, rewritten every step
        self._hard_masks: dict[tuple[tuple[bool, bool], ...], np.ndarray | None] = {}
        self._q_site, self._q_error = np.empty(4), np.empty(4)
        self._q_targets = np.empty((0, 4))
        self._no_lower = np.full(64, -NO_BOUND)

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
        if equality is not None and self._stances_dropped:
            # the step before could not hold its stances inside the joint ranges: if these cannot either,
            # every stage below and the soft step with exact stances would fail too (each adds rows or tighter
            # bounds to that QP), so go to the last resort at once; one QP instead of five or six
            held = self._solve_with(H, g, equality, [], plain[1], plain[0])
            if not held.converged:
                stages = []
                equality = None
        for names, (upper, lower) in stages:
            present = tuple(n for n in names if n in groups)
            signature = (present, upper is plain[0])
            if signature in tried:
                continue
            tried.add(signature)
            if upper is plain[0] and present:
                absorbed = self._absorb_small_conflict(H, g, [groups[n] for n in present], equality, bounds)
                if absorbed is not None:
                    self._stances_dropped = False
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
                    self._stances_dropped = False
                    return result, lower, upper
            no_rows = np.zeros((0, H.shape[0]))
            result = solve_soft_qp(H, g, no_rows, np.zeros(0), A_soft, b_soft, _SLACK_WEIGHT, 0, lower, upper)
            self._stances_dropped = True
            return result, lower, upper
        self._stances_dropped = False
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
        """The QP with the stance equalities (if any) first, then the inequality row groups, within the
        bounds (``active`` indexes the rows in that order)."""
        blocks = ([equality] if equality is not None else []) + groups
        if not blocks:
            return solve_qp(H, g, np.zeros((0, H.shape[0])), np.zeros(0), 0, lower, upper)
        A = np.concatenate([a for a, _ in blocks])
        b = np.concatenate([v for _, v in blocks])
        return solve_qp(H, g, A, b, 0 if equality is None else equality[0].shape[0], lower, upper)

    def _prior(self, w_post2: np.ndarray) -> np.ndarray:
        """damping * I + the posture weights^2 on the joints' diagonal (nv, nv), cached per weights."""
        key = w_post2.tobytes()
        prior = self._priors.get(key)
        if prior is None:
            prior = self._damping.copy()
            prior[self.jd, self.jd] += w_post2
            self._priors[key] = prior
        return prior

    def _pair_rows(self, protected: tuple[set[int], np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Per body pair (b1, b2): the dofs a collision row of the pair acts on, (nbody, nbody, nv)
        +1/-1/0 (the chain of b1 minus the chain of b2, the supporting limbs' dofs zeroed where
        exactly one of the pair is on a supporting limb), and (nbody, nbody) bool: both are
        (their stances decide; such a row could only conflict). Cached per stance set."""
        bodies, dofs = protected
        key = (frozenset(bodies), dofs.tobytes())
        cached = self._pair_tables.get(key)
        if cached is None:
            chain = self._chain
            table = chain[:, None, :] - chain[None, :, :]
            on_limb = np.zeros(chain.shape[0], dtype=bool)
            on_limb[list(bodies)] = True
            hits = on_limb[:, None].astype(int) + on_limb[None, :]
            not_base = np.ones(chain.shape[0], dtype=bool)
            not_base[self.kin.base_body] = False
            pushes = (hits == 1) & not_base[:, None] & not_base[None, :]
            free = np.ones(chain.shape[1])
            free[dofs] = 0.0
            table[pushes] *= free
            cached = self._pair_tables[key] = (table, hits == 2)
        return cached

    def _intended_contacts(self, ignore: list[tuple[int, int]]) -> np.ndarray:
        """(nbody, n_objects + 1) bool: (robot body, scene object) pairs that touch on purpose; the last
        column (object -1, a robot geom) is False. Cached per set of pairs."""
        key = tuple(ignore)
        table = self._intended_tables.get(key)
        if table is None:
            table = np.zeros((self.kin.model.nbody, len(self.kin.scene_objects) + 1), dtype=bool)
            for body, obj in ignore:
                table[body, obj] = True
            self._intended_tables[key] = table
        return table

    def _geom_pair_tables(
        self, ignore: list[tuple[int, int]], protected: tuple[set[int], np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per ordered geom pair, indexed g1 * ngeom + g2 (flat, ngeom^2): whether the pair gets a
        collision row (not an intended contact, not both on supporting limbs), the distance its
        row keeps (the collision distance between robot geoms, 0 to a scene object), whether it
        is a robot-scene pair, and the dofs its row acts on (ngeom^2, nv) (:meth:`_pair_rows`).
        Cached per set of intended contacts and per ``protected`` (held, so its id stays its own)."""
        key = (tuple(ignore), id(protected))
        cached = self._geom_tables.get(key)
        if cached is not None and cached[0] is protected:
            return cached[1]
        m, kin = self.kin.model, self.kin
        g1, g2 = np.divmod(np.arange(m.ngeom * m.ngeom), m.ngeom)
        b1, b2 = m.geom_bodyid[g1], m.geom_bodyid[g2]
        scene_object = np.maximum(kin.geom_object[g1], kin.geom_object[g2])
        table, both_supporting = self._pair_rows(protected)
        keep = ~both_supporting[b1, b2]
        if ignore:
            intended = self._intended_contacts(ignore)
            keep &= ~(intended[b1, scene_object] | intended[b2, scene_object])
        scene = scene_object >= 0
        distance = np.where(scene, 0.0, self.config.collision_distance)
        tables = (keep, distance, scene, table[b1, b2])
        self._geom_tables[key] = (protected, tables)
        return tables

    def _collision_constraints(
        self, ignore: list[tuple[int, int]], protected: tuple[set[int], np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Velocity-damper rows ``rows dq <= rhs`` (k, nv), (k,) of the geom pairs nearer than the
        activation distance (one per pair, its closest point), from one mj_collision."""
        m, d = self.kin.model, self.kin.data
        mujoco.mj_collision(m, d)
        if d.ncon == 0:
            self.last_scene_rows = np.zeros(0, dtype=bool)
            return np.zeros((0, self.kin.nv)), np.zeros(0)
        contact = d.contact
        pair = contact.geom @ self._pair_key
        keep, distance, scene, dof_table = self._geom_pair_tables(ignore, protected)
        index = keep[pair].nonzero()[0]
        dist = contact.dist[index]
        pair = pair[index]
        if index.shape[0] > 1:  # one row per geom pair: its closest contact point (ascending pairs)
            order = np.lexsort((dist, pair))
            sorted_pair = pair[order]
            order = order[np.concatenate((_FIRST, sorted_pair[1:] != sorted_pair[:-1]))]
            index, dist, pair = index[order], dist[order], pair[order]
        normal = contact.frame[index, :3]
        # distance grows when geom 2 moves along the normal (geom 1 -> geom 2) relative to geom 1:
        # row = -n' (J_2(p) - J_1(p)). As mj_jac builds J(p) from the com-based motion dofs (cdof:
        # angular a_i, linear l_i) of a body's chain, n' J(p)_i = ((p - c) x n)' a_i + n' l_i with
        # c the robot's subtree com: one 6-vector per pair, all pairs in one product
        line = np.empty((index.shape[0], 6))
        line[:, 3:] = normal
        line[:, :3] = (
            ((contact.pos[index] - d.subtree_com[self._root]) @ _LEVI_CIVITA).reshape(-1, 3, 3)
            @ normal[:, :, None]
        )[:, :, 0]
        rows = (line @ d.cdof.T) * dof_table[pair]
        # robot-robot pairs keep the collision distance; robot-scene pairs may touch, not penetrate.
        # Velocity damper: a step closes at most half of the remaining gap (and a pair already
        # too close recovers half of its shortfall), so the arms approach the body smoothly.
        rhs = _COLLISION_GAIN * (dist - distance[pair])
        self.last_scene_rows = scene[pair]
        self.collision_rows += rows.shape[0]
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
        kinematics_current: bool = False,
        adapt_step: bool = False,
    ) -> np.ndarray:
        """Iterate up to ``iterations`` Gauss-Newton QP steps from ``qpos`` (nq,) (stopping when a step
        is below 1e-6); returns the new qpos (a copy), joints clipped into the limits minus margin.

        ``tasks``: the frame's site tasks; those marked ``hard`` (supporting contacts) become equality
        rows. ``q_posture`` (J,) [rad] and ``posture_weights`` (J,): the posture prior.
        ``polygons``: (polygon, floor) pairs the CoM must be inside by the margin; ``floor`` (k,) per
        edge is the CoM's offset at the frame's start (an anticipated polygon: the CoM may not move
        further out, and a soft pull of weight ``com_weight`` brings it in; +inf: the pull alone, for
        a region that counts a support yet to land), or None for the full margin at once. ``com_box``: (p_com_xy (2,) of the previous frame, radius [m]): how far the
        CoM may move in this frame. ``ignore``: (robot body, scene object) pairs that touch on
        purpose (a stance foot on the floor, a hand grasping a bar): no collision row.
        ``q_step``: (lowest, highest) (J,) joint positions [rad] reachable from the previous frame
        at the IK velocity limit, and the base's largest displacement (6,) [m, rad] in this frame.
        ``protected``: (bodies, dofs) of the supporting limbs, which collision rows do not push.
        ``kinematics_current``: the caller has just run ``kin.set_qpos(qpos)`` (the first step skips it).
        ``adapt_step``: scale each step that the trust region does not shape by ``step_scale`` (a long solve
        from far away, the first frame's: its Gauss-Newton steps converge linearly, overshooting or falling
        short by a steady factor, so the same fixed point is reached in a third of the steps).
        """
        kin, cfg = self.kin, self.config
        m, d = kin.model, kin.data
        q = qpos.copy()
        jd, jq = self._jd_index, self._jq_index
        # posture prior on the joints: w_p^2 |dq_j - (q_posture - q_j)|^2; a posture target beyond
        # a limit (minus margin) would keep that bound active in every step
        w_post2, H_prior = self._posture_prior(posture_weights)
        q_posture = np.minimum(np.maximum(q_posture, self.lower_q), self.upper_q)
        # the tasks as arrays: S sites, 6 rows each (position, then orientation; weight 0 = unused)
        S = len(tasks)
        jac, jac_views = self._jacobian_buffers(S)
        jac_rows = jac.reshape(6 * S, -1)
        sites = np.array([t.site for t in tasks])
        p_target = np.array([t.p_target_world for t in tasks])
        w_rows = np.empty((S, 6))
        w_rows[:, 3] = [t.orientation_weight for t in tasks]
        w_rows[:, 4:] = w_rows[:, 3:4]
        error = np.zeros((S, 6))
        # oriented tasks: target quaternions, and per iteration the world-frame rotation vector of
        # q_target * q_site^-1 (MuJoCo's quaternion routines: a few C calls instead of numpy on 3x3s)
        site_xmat, q_targets = d.site_xmat, self._quaternion_buffer(S)
        oriented = []
        pattern = []  # per task: supporting, oriented (which rows are equalities)
        for k, t in enumerate(tasks):
            w_rows[k, :3] = t.weight  # a number or (3,) per world axis
            is_oriented = t.orientation_weight > 0
            if is_oriented:
                mujoco.mju_mat2Quat(q_targets[k], t.R_target_world.reshape(9))
                oriented.append((error[k, 3:], site_xmat[t.site], q_targets[k]))
            pattern.append((bool(t.hard), bool(is_oriented and t.hard_orientation)))
        hard_rows = self._hard_rows(tuple(pattern))
        any_hard = hard_rows is not None
        q_site, q_error = self._q_site, self._q_error
        error_rows = error.reshape(6 * S)
        w_flat = w_rows.reshape(6 * S, 1)
        w_error = w_rows.reshape(6 * S)
        need_com = bool(polygons) or com_box is not None
        jac_com, box_A = self._jac_com, self._box_rows
        if com_box is not None:
            box_high, box_low = com_box[0] + com_box[1], com_box[0] - com_box[1]
        base_moved = np.zeros(6)  # base displacement in this frame so far (tangent space, approx.)
        previous, scale = None, 1.0
        for iteration in range(iterations):
            if iteration or not kinematics_current:
                kin.set_qpos(q)
            for site, (jac_p, jac_r) in zip(sites.tolist(), jac_views, strict=False):
                mujoco.mj_jacSite(m, d, jac_p, jac_r, site)
            error[:, :3] = p_target - d.site_xpos[sites]
            for out, R_site, q_target in oriented:
                mujoco.mju_mat2Quat(q_site, R_site)
                mujoco.mju_negQuat(q_site, q_site)
                mujoco.mju_mulQuat(q_error, q_target, q_site)
                mujoco.mju_quat2Vel(out, q_error, 1.0)
            J = w_flat * jac_rows
            H = J.T.dot(J) + H_prior
            g = -J.T.dot(w_error * error_rows)
            q_joints = q[jq]
            g[jd] -= w_post2 * (q_posture - q_joints)
            blocks_A, blocks_b = [], []  # inequality rows: balance, CoM speed box, collision
            groups: dict[str, tuple[np.ndarray, np.ndarray]] = {}
            if need_com:
                c = d.subtree_com[kin.base_body][:2]
                mujoco.mj_jacSubtreeCom(m, d, jac_com, kin.base_body)
                jac_com_xy = jac_com[:2]
                for polygon, floor in polygons:
                    rhs = polygon.b - (cfg.com_margin + _COM_GUARD)
                    if floor is not None:
                        # anticipated polygon: never move further out; a soft pull brings the CoM in
                        violation = polygon.A @ c - rhs
                        worst = int(np.argmax(violation))
                        if violation[worst] > 0:
                            J_pull = cfg.com_weight * jac_com_xy
                            H += J_pull.T @ J_pull
                            g += J_pull.T @ (cfg.com_weight * violation[worst] * polygon.A[worst])
                        if not np.isfinite(floor[0]):
                            continue  # a region with a support yet to land: the pull alone
                        rhs = np.maximum(rhs, floor)
                    blocks_A.append(polygon.A @ jac_com_xy)
                    blocks_b.append(rhs - polygon.A @ c)
                if blocks_A:
                    groups["balance"] = (
                        (blocks_A[0], blocks_b[0])
                        if len(blocks_A) == 1
                        else (np.concatenate(blocks_A), np.concatenate(blocks_b))
                    )
                if com_box is not None:
                    box_A[:2] = jac_com_xy
                    np.negative(jac_com_xy, out=box_A[2:])
                    box = (box_A, np.concatenate((box_high - c, c - box_low)))
                    groups["box"] = box
                    blocks_A.append(box[0])
                    blocks_b.append(box[1])
            # joint limits and trust region, then the velocity limit where the limits allow it
            upper = self.max_step.copy()
            lower = -self.max_step
            np.minimum(self.max_step[jd], self.upper_q - q_joints, out=upper[jd])
            np.maximum(lower[jd], self.lower_q - q_joints, out=lower[jd])
            np.minimum(lower, upper, out=lower)
            plain = (upper.copy(), lower.copy())
            if q_step is not None:
                q_lo, q_hi, base = q_step
                upper[jd] = np.maximum(np.minimum(upper[jd], q_hi - q_joints), lower[jd])
                lower[jd] = np.minimum(np.maximum(lower[jd], q_lo - q_joints), upper[jd])
                upper[:6] = np.minimum(upper[:6], base - base_moved)
                lower[:6] = np.minimum(np.maximum(lower[:6], -base - base_moved), upper[:6])
            if cfg.collision_distance >= 0:
                rows_c, rhs_c = self._collision_constraints(ignore, protected)
                if rows_c.shape[0]:
                    groups["collision"] = (rows_c, rhs_c)
                    blocks_A.append(rows_c)
                    blocks_b.append(rhs_c)
            equality = (jac_rows[hard_rows], error_rows[hard_rows]) if any_hard else None
            # every row group at once first (most steps end here); on a conflict the staged relaxation
            dq = self._first_stage(H, g, equality, blocks_A, blocks_b, lower, upper)
            if dq is not None:
                self._stances_dropped = False
            else:
                result, lower, upper = self._staged_qp(H, g, groups, (upper, lower), plain, equality)
                dq = result.x
            # Joint limits are linear in q: clip the round-off so they hold exactly.
            dq[jd] = np.minimum(np.maximum(dq[jd], lower[jd]), upper[jd])
            step_squared = float(dq.dot(dq))
            if adapt_step:  # scale the step by what the last two steps say it lacks (see step_scale)
                small = float(np.abs(dq).max()) < _ADAPT_BELOW * cfg.max_step
                scale = step_scale(dq, previous, scale) if small and previous is not None else 1.0
                previous = dq.copy() if small else None
                dq *= scale
                dq[jd] = np.minimum(np.maximum(dq[jd], lower[jd]), upper[jd])
            mujoco.mj_integratePos(m, q, dq, 1.0)
            base_moved += dq[:6]
            self.iterations_used += 1
            if step_squared < _CONVERGED_STEP**2:
                break
        q[jq] = np.minimum(np.maximum(q[jq], self.lower_q), self.upper_q)
        return q

    def _first_stage(
        self,
        H: np.ndarray,
        g: np.ndarray,
        equality: tuple[np.ndarray, np.ndarray] | None,
        blocks_A: list[np.ndarray],
        blocks_b: list[np.ndarray],
        lower: np.ndarray,
        upper: np.ndarray,
    ) -> np.ndarray | None:
        """The step with the equalities, every inequality block and the bounds (the first stage of
        :meth:`_staged_qp`, assembled in one go for daqp), or None when daqp finds no solution."""
        n_eq = 0 if equality is None else equality[0].shape[0]
        if equality is not None:
            blocks_A = [equality[0], *blocks_A]
            blocks_b = [equality[1], *blocks_b]
        if not blocks_A:
            result = solve_qp(H, g, np.zeros((0, H.shape[0])), np.zeros(0), 0, lower, upper)
            return result.x if result.converged else None
        A = np.concatenate(blocks_A) if len(blocks_A) > 1 else blocks_A[0]
        n_ineq = A.shape[0] - n_eq
        if n_ineq > self._no_lower.shape[0]:
            self._no_lower = np.full(2 * n_ineq, -NO_BOUND)
        b_upper = np.concatenate((upper, *blocks_b))
        if n_eq:
            b_lower = np.concatenate((lower, equality[1], self._no_lower[:n_ineq]))  # type: ignore[index]
        else:
            b_lower = np.concatenate((lower, self._no_lower[:n_ineq]))
        return solve_assembled(H, g, A, b_upper, b_lower, n_eq)

    def _posture_prior(self, posture_weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(w_post2 (J,), the prior Hessian (nv, nv)) of the posture weights, cached for the last weights."""
        last = self._last_posture
        if last is not None and last[0] is posture_weights:
            return last[1], last[2]
        w_post2 = (self.config.posture_weight * posture_weights) ** 2
        prior = self._prior(w_post2)
        self._last_posture = (posture_weights, w_post2, prior)
        return w_post2, prior

    def _quaternion_buffer(self, S: int) -> np.ndarray:
        """(S, 4) work array for the tasks' target quaternions (one solve's)."""
        if self._q_targets.shape[0] < S:
            self._q_targets = np.empty((S, 4))
        return self._q_targets

    def _hard_rows(self, pattern: tuple[tuple[bool, bool], ...]) -> np.ndarray | None:
        """Indices into the 6 S task rows of those that are equalities (a supporting task's position
        rows, and its orientation rows if it is oriented and they are hard) for ``pattern`` (supporting,
        orientation held exactly) per task, or None without a supporting task; cached per pattern."""
        if pattern not in self._hard_masks:
            rows = None
            if any(hard for hard, _ in pattern):
                mask = np.zeros((len(pattern), 6), dtype=bool)
                for k, (hard, oriented) in enumerate(pattern):
                    mask[k, :3] = hard
                    mask[k, 3:] = hard and oriented
                rows = mask.ravel().nonzero()[0]
            self._hard_masks[pattern] = rows
        return self._hard_masks[pattern]

    def _jacobian_buffers(self, S: int) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
        """(S, 6, nv) Jacobian buffer for S site tasks, and its (position, rotation) row views per site."""
        buffers = self._jacobians.get(S)
        if buffers is None:
            jac = np.empty((S, 6, self.kin.nv))
            buffers = self._jacobians[S] = (jac, [(jac[k, :3], jac[k, 3:]) for k in range(S)])
        return buffers
