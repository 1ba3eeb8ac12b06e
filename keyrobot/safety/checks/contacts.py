"""Contact checks: self-collision, unplanned contacts, non-effector bodies on the floor, penetration,
impact forces and slip of planned contacts. All read the per-body contact sensors recorded at every step."""

from __future__ import annotations

import mujoco
import numpy as np

from keyrobot.safety.checks.base import Check, CheckResult, argmax2
from keyrobot.safety.context import Context

PLACEMENT_TRANSIENT_S = 0.25  # [s] of the settle, see Impact
LOADED_FRACTION = 0.05  # of the robot's weight: a contact carrying less cannot slip (see Slip)


def _owner(model: mujoco.MjModel, geom: int) -> str:
    """The body a geom belongs to; world geoms (the floor) by their own name."""
    body = int(model.geom_bodyid[geom])
    return model.body(body).name if body else (model.geom(geom).name or "world")


def contact_pairs_at(ctx: Context, row: int) -> list[tuple[str, str, float]]:
    """(body1, body2, distance [m]) of the force-producing contacts at step ``row``, rebuilt from the state."""
    model = ctx.scene.model
    data = mujoco.MjData(model)
    data.qpos[:] = ctx.trace.qpos[row]
    mujoco.mj_forward(model, data)
    pairs = []
    for i in range(data.ncon):
        if data.contact.efc_address[i] < 0:  # no constraint, no force
            continue
        g1, g2 = data.contact.geom[i]
        pairs.append((_owner(model, g1), _owner(model, g2), float(data.contact.dist[i])))
    return pairs


def _deepest_pair(ctx: Context, row: int, robot_only: bool) -> str:
    """``body/partner`` of the deepest force-producing contact of the robot at step ``row``."""
    pairs = [
        (dist, b1, b2)
        for b1, b2, dist in contact_pairs_at(ctx, row)
        if (b1 in ctx.scene.bodies or b2 in ctx.scene.bodies)
        and (not robot_only or (b1 in ctx.scene.bodies and b2 in ctx.scene.bodies))
    ]
    if not pairs:
        return "?"
    _, b1, b2 = min(pairs)
    return f"{b1}/{b2}" if b1 in ctx.scene.bodies else f"{b2}/{b1}"


class SelfCollision(Check):
    """Any force between two robot bodies (pairs MuJoCo filters or the MJCF excludes never collide)."""

    name, unit, threshold_key = "self_collision", "N", "self_collision_force"

    def evaluate(self, ctx: Context) -> CheckResult:
        data = ctx.sensor("self")
        force = np.where(data[:, 0] > 0, np.linalg.norm(data[:, 1:4], axis=1), 0.0)
        row = int(np.argmax(force)) if len(force) else -1
        worst = float(force[row]) if row >= 0 else 0.0
        where = _deepest_pair(ctx, row, robot_only=True) if worst > 0 else ""
        steps = int(np.count_nonzero(force > 0))
        return self.result(
            ctx,
            worst,
            row if worst > 0 else -1,
            where,
            f"{steps * ctx.trace.dt:.3f} s in self-contact; largest single contact force",
        )


class UnplannedContact(Check):
    """A robot body touching the scene where the motion plans no contact for it (floor contacts of bodies
    that belong to no effector are the ``ground_contact`` check)."""

    name, unit, threshold_key = "unplanned_contact", "N", "unplanned_contact_force"

    def evaluate(self, ctx: Context) -> CheckResult:
        force = np.where(ctx.planned, 0.0, ctx.contact_force)
        force[:, ~ctx.effector_body_mask, 0] = 0.0
        flat = force.reshape(len(force), -1)
        row, col, worst = argmax2(flat)
        b, k = divmod(col, len(ctx.scene.targets)) if col >= 0 else (0, 0)
        where = f"{ctx.scene.bodies[b]}/{ctx.scene.targets[k]}" if worst > 0 else ""
        return self.result(ctx, worst, row if worst > 0 else -1, where, "contact force where none is planned")


class GroundContact(Check):
    """A body other than the effector bodies (feet, hands, pelvis) on the floor: the robot has fallen."""

    name, unit, threshold_key = "ground_contact", "N", "ground_contact_force"

    def evaluate(self, ctx: Context) -> CheckResult:
        force = ctx.contact_force[:, :, 0] * ~ctx.effector_body_mask
        row, col, worst = argmax2(force)
        where = ctx.scene.bodies[col] if worst > 0 else ""
        return self.result(ctx, worst, row if worst > 0 else -1, where, "non-effector body on the floor")


class Penetration(Check):
    """Deepest penetration of any robot body into anything (floor, objects, itself)."""

    name, unit, threshold_key = "penetration", "m", "penetration"

    def evaluate(self, ctx: Context) -> CheckResult:
        data = ctx.sensor("pen")
        depth = np.where(data[:, 0] > 0, -data[:, 1], 0.0).clip(min=0.0)
        row = int(np.argmax(depth)) if len(depth) else -1
        worst = float(depth[row]) if row >= 0 else 0.0
        placement = ctx.trace.placement
        if placement.depth > worst:  # the planned first frame itself is inside a scene object
            return self.result(
                ctx,
                placement.depth,
                0,
                placement.where,
                f"the planned first frame penetrates the scene by {1000 * placement.depth:.1f} mm",
            )
        where = _deepest_pair(ctx, row, robot_only=False) if worst > 0 else ""
        detail = "deepest contact of the robot"
        if placement.depth > 0:
            detail += (
                f"; the planned first frame penetrates {placement.where} by {1000 * placement.depth:.1f} mm"
            )
        if placement.lift > 0:
            detail += f"; the first frame was raised {1000 * placement.lift:.1f} mm onto its supports"
        return self.result(ctx, worst, row if worst > 0 else -1, where, detail)


class Impact(Check):
    """Peak contact force of any robot body on the floor or an object (touchdowns, sitting down); the first
    ``PLACEMENT_TRANSIENT_S`` of the settle (the placed robot dropping onto its supports) is not counted."""

    name, unit, threshold_key = "impact", "N", "impact_force_bw"

    def evaluate(self, ctx: Context) -> CheckResult:
        force = ctx.contact_force.reshape(len(ctx.contact_force), -1).copy()
        t = ctx.trace.t
        force[(t < t[0] + PLACEMENT_TRANSIENT_S) & (t < 0)] = 0.0  # settling from the placed pose
        row, col, worst = argmax2(force)
        b, k = divmod(col, len(ctx.scene.targets)) if col >= 0 else (0, 0)
        limit = ctx.thresholds.impact_force_bw * ctx.weight
        return self.result(
            ctx,
            worst,
            row,
            f"{ctx.scene.bodies[b]}/{ctx.scene.targets[k]}",
            f"{worst / ctx.weight:.2f} robot weights ({ctx.weight:.1f} N)",
            threshold=limit,
        )


def loaded_runs(loaded: np.ndarray, max_gap: int) -> list[tuple[int, int]]:
    """(start, end) index pairs (end exclusive) of the runs of True in ``loaded``, runs separated by fewer
    than ``max_gap`` False entries merged (a contact that chatters is one contact)."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], loaded.astype(int), [0]])))
    runs: list[tuple[int, int]] = []
    for start, end in zip(edges[::2], edges[1::2], strict=True):
        if runs and start - runs[-1][1] < max_gap:
            runs[-1] = (runs[-1][0], int(end))
        else:
            runs.append((int(start), int(end)))
    return runs


def _drift_of_material_point(
    pos: np.ndarray, rot: np.ndarray, cop: np.ndarray, loaded: np.ndarray
) -> np.ndarray:
    """(n,) horizontal displacement [m] of a body's material point under its centre of pressure, summed step
    by step over consecutive steps: ``pos`` (n, 3) and ``rot`` (n, 3, 3) the body frame, ``cop`` (n, 3) the
    contact's centre of pressure (world). A body rolling on its contact (a sole about its toe, a thigh over
    a seat edge) does not move that point, a sliding one does. Unloaded steps keep the last loaded point."""
    local = np.einsum("nji,nj->ni", rot, cop - pos)  # R^T (p - x): the point in the body frame
    index = np.maximum.accumulate(np.where(loaded, np.arange(len(pos)), 0))
    local = local[index]
    world_now = pos[1:] + np.einsum("nij,nj->ni", rot[1:], local[:-1])
    world_before = pos[:-1] + np.einsum("nij,nj->ni", rot[:-1], local[:-1])
    steps = (world_now - world_before)[:, :2]
    return np.concatenate([[0.0], np.linalg.norm(np.cumsum(steps, axis=0), axis=1)])


def _material_drift(
    ctx: Context, effector: str, bodies: list[int], k: int, run: np.ndarray, loaded: np.ndarray
) -> np.ndarray:
    """(n,) drift [m] of the sole's material point under the foot's centre of pressure over the steps ``run``
    (``_drift_of_material_point`` on the sole body's frame sensors)."""
    from keyrobot.character.rotations import quat_to_matrix

    pos = ctx.sensor(f"foot_pos/{effector}")[run]
    rot = quat_to_matrix(ctx.sensor(f"foot_quat/{effector}")[run])
    fz = ctx.contact_fz[:, bodies, k][run]  # (n, b): the target's column first, then the steps (no big copy)
    cop = (
        np.einsum("nb,nbd->nd", fz, ctx.contact_point[:, bodies, k][run])
        / np.maximum(fz.sum(axis=1), 1e-12)[:, None]
    )
    return _drift_of_material_point(pos, rot, cop, loaded)


def _body_frames(ctx: Context, bodies: list[int], run: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n, b, 3) positions and (n, b, 3, 3) rotations of robot ``bodies`` (indices into ``ctx.scene.bodies``)
    at the steps ``run``, from the scene's ``body_pos``/``body_quat`` frame sensors."""
    from keyrobot.character.rotations import quat_to_matrix

    names = [ctx.scene.bodies[b] for b in bodies]
    pos = np.stack([ctx.sensor(f"body_pos/{n}")[run] for n in names], axis=1)
    quat = np.stack([ctx.sensor(f"body_quat/{n}")[run] for n in names], axis=1)
    return pos, quat_to_matrix(quat)


def _bodies_drift(
    ctx: Context, bodies: list[int], k: int, run: np.ndarray, min_load: float, max_gap: int
) -> tuple[float, int]:
    """(drift [m], step) of the worst of ``bodies`` over the steps ``run``: each body's material point under
    its own centre of pressure on target ``k``, within each stretch in which that body carries load (a seat
    holds two thighs and the hip blocks; the torso turning above them moves no contact)."""
    best = (0.0, -1)
    force = ctx.contact_force[:, :, k][run]
    loaded = [(j, force[:, body] > min_load) for j, body in enumerate(bodies)]
    loaded = [(j, mask) for j, mask in loaded if mask.any()]
    if not loaded:
        return best
    pos, rot = _body_frames(ctx, [bodies[j] for j, _ in loaded], run)
    for column, (j, body_loaded) in enumerate(loaded):
        for a, b in loaded_runs(body_loaded, max_gap):
            if b - a < 2:
                continue
            part = run[a:b]
            cop = ctx.contact_point[part, bodies[j], k]
            drift = _drift_of_material_point(pos[a:b, column], rot[a:b, column], cop, body_loaded[a:b])
            i = int(np.argmax(drift))
            if drift[i] > best[0]:
                best = (float(drift[i]), int(part[i]))
    return best


class Slip(Check):
    """Horizontal drift of a planned contact while it carries load (ends trimmed by the contact time tolerance
    so touchdown and lift-off are not counted), as sliding at the contact: for a foot, of the sole's material
    point under its centre of pressure (rolling about the toe is not slip); for other effectors (seat, hands),
    of each contact body's material point under its own centre of pressure, the worst body counting (a torso
    that straightens above thighs resting on a seat moves no contact). An effector above its target
    (planned on a seat, held by the feet) cannot slip: drift is measured within each loaded stretch, from
    its start; unloaded gaps shorter than the contact time tolerance do not split a stretch."""

    name, unit, threshold_key = "slip", "m", "slip"

    def evaluate(self, ctx: Context) -> CheckResult:
        motion, tol = ctx.motion, ctx.thresholds.contact_time_tolerance
        best = (0.0, -1, "")
        min_load = LOADED_FRACTION * ctx.weight
        max_gap = max(1, round(tol / ctx.trace.dt))
        for c, effector in enumerate(motion.contact_names):
            if effector not in ctx.scene.effector_sites:
                continue
            bodies = ctx.scene.effector_bodies.get(effector, [])
            column = np.asarray(motion.contact_targets)[:, c]
            active = column >= 0
            edges = np.flatnonzero(np.diff(np.concatenate([[0], active.astype(int), [0]])))
            for start, end in zip(edges[::2], edges[1::2], strict=True):
                target = motion.target_names[column[start]]
                k = ctx.target_index(target)
                t0 = max(ctx.motion_t[start], 0.0) + (tol if start > 0 else 0.0)
                if start == 0:
                    t0 = float(
                        ctx.trace.t[0]
                    )  # a contact held from the first frame: settle and soft start too
                t1 = ctx.motion_t[end - 1] + (ctx.thresholds.tail_time if end == len(active) else -tol)
                rows = np.flatnonzero((ctx.trace.t >= t0) & (ctx.trace.t <= t1))
                if len(rows) < 2 or k < 0 or not bodies:
                    continue
                load = ctx.contact_force[:, bodies, k][rows].sum(axis=1)
                for a, b in loaded_runs(load > min_load, max_gap):
                    run = rows[a:b]
                    if len(run) < 2:
                        continue
                    if effector in ctx.scene.foot_polygons:
                        drift = _material_drift(ctx, effector, bodies, k, run, load[a:b] > min_load)
                        i = int(np.argmax(drift))
                        value, row = float(drift[i]), int(run[i])
                    else:
                        value, row = _bodies_drift(ctx, bodies, k, run, min_load, max_gap)
                    if value > best[0]:
                        best = (value, row, f"{effector}/{target}")
        return self.result(
            ctx,
            best[0],
            best[1],
            best[2],
            "horizontal drift of the contact site while the contact carries load",
        )
