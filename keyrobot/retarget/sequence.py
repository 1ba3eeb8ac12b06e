"""Frame-by-frame IK over a whole motion, warm-started from the previous frame.

Per frame: the tasks (pelvis pose, effector targets with stance weights), the posture
prior, and two balance constraints. The anticipated polygon (effectors that support now
and keep supporting over the look-ahead window) pulls the CoM in softly (``com_weight``)
and the CoM never moves further out of it, so the CoM shifts over the remaining supports
before a lift-off, spread over time. In
quasi-static frames (and one frame either side) the CoM must be at least the margin
inside the current polygon at once. The CoM never moves faster than ``com_speed`` [m/s]
(a weight shift that a released constraint or a new contact would otherwise snap).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from keyrobot.retarget.balance import SupportPolygon, patch_corners, support_polygon
from keyrobot.retarget.config import RetargetConfig
from keyrobot.retarget.ik import FrameSolver, FrameTask
from keyrobot.retarget.kinematics import RobotKinematics
from keyrobot.retarget.targets import EffectorTargets


@dataclass
class SequenceInputs:
    """Everything the IK needs per frame (T frames, J joints, E mapped effectors).

    p_root_world (T, 3) [m], R_root_world (T, 3, 3): target pose of the root site;
    q_posture (T, J) [rad], posture_weights (J,); support_now (T, E) bool: effectors that
    support in the frame; support (T, E): those that also keep supporting over the look-ahead
    (the anticipated polygon); quasi_static (T,) bool.
    """

    effectors: list[EffectorTargets]
    p_root_world: np.ndarray
    R_root_world: np.ndarray
    q_posture: np.ndarray
    posture_weights: np.ndarray
    support: np.ndarray
    support_now: np.ndarray
    quasi_static: np.ndarray


class SolvedSequence(NamedTuple):
    """qpos (T, nq) per frame; iterations: total Gauss-Newton steps; fallback_frames: frames
    where the QP rows conflicted and a step kept only the limits."""

    qpos: np.ndarray
    iterations: int
    fallback_frames: list[int]


def frame_polygon(inputs: SequenceInputs, support: np.ndarray, t: int) -> SupportPolygon | None:
    """The support polygon at frame ``t`` of the effectors ``support`` (E,) bool, from their frozen targets."""
    corners = [
        patch_corners(e.p_target_world[t], e.R_target_world[t], e.mapping.support_patch)
        for k, e in enumerate(inputs.effectors)
        if support[k]
    ]
    if not corners:
        return None
    return support_polygon(np.concatenate(corners))


def target_versions(inputs: SequenceInputs) -> np.ndarray:
    """(T, E) int: per effector, a count that steps where its target (rounded to 1e-9) changes; a
    frozen stance keeps one value, so frames with equal versions share their support polygon."""
    columns = []
    for e in inputs.effectors:
        flat = np.round(np.concatenate((e.p_target_world, e.R_target_world[:, :, 0]), axis=1), 9)
        changed = np.any(flat[1:] != flat[:-1], axis=1)
        columns.append(np.concatenate(([0], np.cumsum(changed))))
    return np.stack(columns, axis=1)


def frame_polygons(
    inputs: SequenceInputs, support: np.ndarray, versions: np.ndarray, cache: dict, single_extra: float = 0.0
) -> list[SupportPolygon | None]:
    """Per frame, the polygon of the effectors ``support`` (T, E) bool, one hull per distinct set of
    supports and target versions (``cache`` is shared between calls).

    On a single support (one foot) it is shrunk by ``single_extra`` [m]: the servos' compliance
    (ankle and hip roll) lets the robot lean off a lone foot towards its swing side, and more
    so the further its CoM is from the foot's centre."""
    out: list[SupportPolygon | None] = []
    for t in range(support.shape[0]):
        key = (support[t].tobytes(), versions[t][support[t]].tobytes())
        if key not in cache:
            polygon = frame_polygon(inputs, support[t], t)
            if polygon is not None and single_extra > 0 and int(np.count_nonzero(support[t])) == 1:
                polygon = SupportPolygon(polygon.A, polygon.b - single_extra, polygon.vertices)
            cache[key] = polygon
        out.append(cache[key])
    return out


def initial_qpos(kin: RobotKinematics, config: RetargetConfig, p_root: np.ndarray) -> np.ndarray:
    """The neutral configuration, moved so the root site is at ``p_root`` (3,) [m]."""
    q = kin.neutral_qpos.copy()
    q[3:7] = (1.0, 0.0, 0.0, 0.0)
    kin.set_qpos(q)
    q[0:3] += p_root - kin.data.site_xpos[kin.site_id[config.root_site]]
    return q


def grasp_frames(inputs: SequenceInputs) -> np.ndarray:
    """(T,) bool: frames where an effector without a support patch (a hand) is in contact."""
    T = inputs.q_posture.shape[0]
    out = np.zeros(T, dtype=bool)
    for e in inputs.effectors:
        if not e.mapping.support_patch:
            out |= e.contact
    # the first and last frame of a grasp keep the balance constraint: frames resampled next to
    # them count the hand as not holding
    steady = out.copy()
    steady[1:] &= out[:-1]
    steady[:-1] &= out[1:]
    return steady


def limb_of(kin: RobotKinematics, site: str) -> tuple[set[int], np.ndarray]:
    """(bodies, dof indices) of the joint chain from the base to a site (the base excluded)."""
    dofs = kin.joint_dof[kin.chain_joints(site)]
    bodies = {int(kin.model.dof_bodyid[d]) for d in dofs}
    return bodies, dofs


def grasp_exclusions(
    kin: RobotKinematics, inputs: SequenceInputs, target_names: tuple[str, ...]
) -> list[list[tuple[int, int]]]:
    """Per frame, (robot body, scene object) pairs to ignore: an effector in contact with an object
    touches it on purpose (a hand grasps a bar; a stance foot, held by its equality rows, rests on
    the floor or the box top)."""
    T = inputs.q_posture.shape[0]
    out: list[list[tuple[int, int]]] = [[] for _ in range(T)]
    for e in inputs.effectors:
        body = int(kin.model.site_bodyid[e.site])
        for t in np.flatnonzero(e.target_index >= 0):
            owner = target_names[e.target_index[t]].split(".", 1)[0]
            if owner in kin.scene_objects:
                out[t].append((body, kin.scene_objects.index(owner)))
    return out


def solve_sequence(
    kin: RobotKinematics,
    config: RetargetConfig,
    inputs: SequenceInputs,
    times: np.ndarray,
    target_names: tuple[str, ...] = (),
    velocity_limit: np.ndarray | None = None,
) -> SolvedSequence:
    """Solve every frame; returns the configurations and the iteration count.

    ``velocity_limit`` (J,) [rad/s]: the joints move at most this fast between frames (at the
    character's timing); time scaling later handles the acceleration limits.
    """
    solver = FrameSolver(kin, config)
    T = times.shape[0]
    root_site = kin.site_id[config.root_site]
    w_root = np.array([config.root_horizontal_weight, config.root_horizontal_weight, config.root_weight])
    qs = inputs.quasi_static.copy()
    qs[1:] |= inputs.quasi_static[:-1]
    qs[:-1] |= inputs.quasi_static[1:]
    out = np.empty((T, kin.nq))
    q = initial_qpos(kin, config, inputs.p_root_world[0])
    cache: dict[tuple, SupportPolygon | None] = {}
    versions = target_versions(inputs)
    extra = max(0.0, config.single_support_margin - config.com_margin)
    anticipated_polygons = frame_polygons(inputs, inputs.support, versions, cache, extra)
    current_polygons = frame_polygons(inputs, inputs.support_now, versions, cache, extra)
    dt = np.diff(times, prepend=times[0] - (times[1] - times[0] if T > 1 else 0.01))
    grasped = grasp_exclusions(kin, inputs, target_names)
    grasping = grasp_frames(inputs) if config.grasp_disables_balance else np.zeros(T, dtype=bool)
    limbs = [limb_of(kin, e.mapping.site) for e in inputs.effectors]
    protected_cache: dict[tuple[int, ...], tuple[set[int], np.ndarray]] = {}

    def protected_of(t: int) -> tuple[set[int], np.ndarray]:
        key = tuple(k for k, e in enumerate(inputs.effectors) if e.contact[t] and e.mapping.support_patch)
        if key not in protected_cache:
            bodies = set().union(*[limbs[k][0] for k in key]) if key else set()
            dofs = np.unique(np.concatenate([limbs[k][1] for k in key])) if key else np.zeros(0, dtype=int)
            protected_cache[key] = (bodies, dofs)
        return protected_cache[key]

    # the floating base moves at most as fast as the CoM may, and turns at the joints' slowest rate
    base_step = (
        np.concatenate([np.full(3, config.com_speed), np.full(3, float(np.min(velocity_limit)))])
        if velocity_limit is not None
        else None
    )
    fallback_frames: list[int] = []
    fallbacks = 0
    for t in range(T):
        tasks = [
            FrameTask(
                root_site,
                inputs.p_root_world[t],
                inputs.R_root_world[t],
                w_root,
                config.root_orientation_weight,
            )
        ]
        for e in inputs.effectors:
            stance = bool(e.contact[t]) and bool(e.mapping.support_patch) and t > 0
            tasks.append(
                FrameTask(
                    e.site,
                    e.p_target_world[t],
                    e.R_target_world[t],
                    e.weight[t],
                    e.orientation_weight[t],
                    stance,
                )
            )
        anticipated, current = anticipated_polygons[t], current_polygons[t]
        if grasping[t]:  # hands hold the robot: a ground support polygon is not its balance criterion
            anticipated = current = None
        polygons: list[tuple[SupportPolygon, np.ndarray | None]] = []
        box = None
        if t > 0:
            kin.set_qpos(q)
            c = kin.com()[:2]
            hard = current is not None and qs[t]
            # the speed box must not conflict with a hard polygon the CoM has yet to enter
            if (
                current is None
                or not hard
                or float(np.minimum.reduce(current.b - current.A @ c)) >= config.com_margin
            ):
                box = (c, config.com_speed * dt[t])
            if anticipated is not None and not (anticipated is current and qs[t]):
                polygons.append((anticipated, anticipated.A @ c))
        if current is not None and (qs[t] or t == 0):
            polygons.append((current, None))
        ignore = grasped[t] if grasped else []
        q_step = None
        if t > 0 and velocity_limit is not None:
            step, q_joints = velocity_limit * dt[t], q[kin.joint_qpos]
            q_step = (q_joints - step, q_joints + step, base_step * dt[t])
        iterations = config.first_frame_iterations if t == 0 else config.iterations
        q = solver.solve(
            q,
            tasks,
            inputs.q_posture[t],
            inputs.posture_weights,
            polygons,
            box,
            iterations,
            ignore,
            q_step,
            protected_of(t),
            kinematics_current=t > 0,  # set just above for the CoM
        )
        out[t] = q
        if solver.qp_fallbacks > fallbacks:
            fallback_frames.append(t)
            fallbacks = solver.qp_fallbacks
    return SolvedSequence(out, solver.iterations_used, fallback_frames)
