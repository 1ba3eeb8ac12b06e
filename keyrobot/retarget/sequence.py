"""Frame-by-frame IK over a whole motion, warm-started from the previous frame.

Per frame: the tasks (pelvis pose, effector targets with stance weights), the posture
prior, and two balance constraints on the CoM region of the supporting contacts (feet,
seat and hands pushing, ``balance.balance_region``: the support polygon when every contact
normal is vertical, else the multi-contact support region). The anticipated region
(contacts that support now and keep supporting over the look-ahead window) pulls the CoM
in softly (``com_weight``) and the CoM never moves further out of it, so the CoM shifts
over the remaining supports before a lift-off, spread over time. In quasi-static frames
(and one frame either side) the CoM must be at least the margin inside the current
region at once. No frame and no effector is exempt. The CoM never moves faster than ``com_speed`` [m/s]
(a weight shift that a released constraint or a new contact would otherwise snap).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import NamedTuple

import mujoco
import numpy as np

from keyrobot.retarget.balance import (
    ContactSurfaces,
    SupportPolygon,
    balance_region,
    bears_on_corners,
    effector_points,
    surface_frames,
)
from keyrobot.retarget.config import SEAT_EFFECTOR, RetargetConfig
from keyrobot.retarget.ik import FrameSolver, FrameTask
from keyrobot.retarget.kinematics import RobotKinematics
from keyrobot.retarget.targets import EffectorTargets


@dataclass
class SequenceInputs:
    """Everything the IK needs per frame (T frames, J joints, E mapped effectors).

    p_root_world (T, 3) [m], R_root_world (T, 3, 3): target pose of the root site;
    q_posture (T, J) [rad], posture_weights (J,); support_now (T, E) bool: effectors that
    support in the frame (feet, seat, hands); support (T, E): those that also keep supporting over
    the look-ahead (the anticipated region); quasi_static (T,) bool; surfaces: the normal and friction
    of each contact (None: horizontal surfaces, friction 0.64); com_margin (T,) [m]: the CoM margin the
    current supports must keep in each frame (None: the config's ``com_margin`` everywhere).
    """

    effectors: list[EffectorTargets]
    p_root_world: np.ndarray
    R_root_world: np.ndarray
    q_posture: np.ndarray
    posture_weights: np.ndarray
    support: np.ndarray
    support_now: np.ndarray
    quasi_static: np.ndarray
    surfaces: ContactSurfaces | None = None
    mass: float = 1.0
    com_margin: np.ndarray | None = None


class SolvedSequence(NamedTuple):
    """qpos (T, nq) per frame; fallback_frames: frames where the QP rows conflicted and a step kept only the
    limits; frame_iterations (T,): the Gauss-Newton steps per frame; ahead_iterations: those of the frames
    solved ahead (``SequenceSolver.ahead``)."""

    qpos: np.ndarray
    fallback_frames: list[int]
    frame_iterations: np.ndarray
    ahead_iterations: int = 0

    @property
    def iterations(self) -> int:
        """Gauss-Newton steps over all frames and look-aheads."""
        return int(self.frame_iterations.sum()) + self.ahead_iterations


class TargetContacts:
    """Every effector's statics contact at every frame's frozen target, its points computed for all frames at
    once (``patch_points`` per frame had cost 0.3 ms a region: op3/box_step_up's 206 regions, 60 ms); the
    contacts of one region are then picked out: ``balance.statics_contacts`` at those targets."""

    def __init__(self, inputs: SequenceInputs) -> None:
        from keyrobot.statics import Contact

        self.contact, effectors = Contact, inputs.effectors
        T, E = inputs.support.shape
        if inputs.surfaces is not None:
            self.normals, self.friction = inputs.surfaces.normals, inputs.surfaces.friction
        else:
            self.normals, self.friction = np.broadcast_to([0.0, 0.0, 1.0], (T, E, 3)), np.full((T, E), 0.64)
        self.names = [e.mapping.effector for e in effectors]
        self.points = [
            effector_points(e.mapping.effector, tuple(e.mapping.support_patch), e.p_target_world,
                            e.R_target_world, np.ascontiguousarray(self.normals[:, k]))
            for k, e in enumerate(effectors)
        ]  # fmt: skip

    def at(self, support: np.ndarray, t: int | np.ndarray) -> list:
        """The contacts of the effectors ``support`` (E,) bool at frame ``t`` (or one frame per effector)."""
        rows = np.broadcast_to(np.asarray(t), (len(self.names),))
        return [
            self.contact(self.names[k], self.points[k][rows[k]], self.normals[rows[k], k],
                         float(self.friction[rows[k], k]), -1)
            for k in np.flatnonzero(support)
        ]  # fmt: skip


def landing_frames(inputs: SequenceInputs) -> np.ndarray:
    """(T, E) per frame and effector the first frame from it on at which the effector is in contact (the
    frame itself when there is none): an anticipated support that has yet to land counts where it lands."""
    contact = np.stack([e.contact for e in inputs.effectors], axis=1)
    T = contact.shape[0]
    out = np.empty(contact.shape, dtype=np.int64)
    frames = np.arange(T)
    for k in range(contact.shape[1]):
        hits = np.append(np.flatnonzero(contact[:, k]), T)
        nxt = hits[np.searchsorted(hits, frames)]
        out[:, k] = np.where(nxt < T, nxt, frames)
    return out


def polygon_features(inputs: SequenceInputs) -> np.ndarray:
    """(T, E, 12) per frame and effector what its contact region depends on, rounded to 1e-9: target
    position, patch direction (the site's x axis in the surface plane, as ``statics_contacts`` turns
    the patch; zero for an effector without a patch, whose one point does not turn), surface normal,
    friction, and a foot's tilt off its surface (which corners bear, ``patch_points``). The key of the
    region cache, built once for all frames: a seat that tilts about its own y axis keeps its patch."""
    T, E = inputs.support.shape
    features = np.zeros((T, E, 12))
    if inputs.surfaces is not None:
        features[:, :, 6:9] = inputs.surfaces.normals
        features[:, :, 9] = inputs.surfaces.friction
    else:
        features[:, :, 8] = 1.0  # vertical, as TargetContacts assumes
    for k, e in enumerate(inputs.effectors):
        features[:, k, :3] = e.p_target_world
        if e.mapping.support_patch:
            features[:, k, 3:6] = surface_frames(e.R_target_world, features[:, k, 6:9])[:, :, 0]
            if bears_on_corners(e.mapping.effector):  # a foot's pitch and roll decide which corners bear
                features[:, k, 10:12] = np.einsum("tij,ti->tj", e.R_target_world[:, :, :2], features[:, k, 6:9])
    return np.round(features, 9) + 0.0  # + 0.0: -0.0 and 0.0 give one key


def frame_regions(
    inputs: SequenceInputs,
    single_extra: float = 0.0,
    landing: np.ndarray | None = None,
    cache: dict[bytes, SupportPolygon | None] | None = None,
) -> tuple[list[SupportPolygon | None], list[SupportPolygon | None]]:
    """Per frame (T,) the CoM region of the supports yet to land (``inputs.support``, each counted at its
    landing frame's target: :func:`landing_frames`) and of those in contact now (``inputs.support_now``).

    One region per distinct set of supports and their frozen targets and surfaces (:func:`polygon_features`),
    computed at its first frame, in the order anticipated then current per frame; frames that share a key share
    the very object. The keys of all frames are found at once (np.unique over their bytes): per frame, building
    them had cost the IK loop 30 us a frame (ladder_climb: 0.1 s of 1.3).
    On a single support (one foot) a region is shrunk by ``single_extra`` [m]: the servos' compliance
    (ankle and hip roll) lets the robot lean off a lone foot towards its swing side, and more
    so the further its CoM is from the foot's centre. ``landing``: :func:`landing_frames`, when the caller has it.
    ``cache``: regions by key from an earlier call with the same ``single_extra`` and mass (filled in here): inputs
    whose targets moved in a few frames (an own-body seat's shift) rebuild only the regions those change."""
    features = polygon_features(inputs)
    landing = landing_frames(inputs) if landing is None else landing
    T, E = inputs.support.shape
    effectors = np.arange(E)
    supports = np.stack([inputs.support, inputs.support_now], axis=1)  # (T, 2, E): anticipated, current
    at = np.stack([features[landing, effectors], features], axis=1)  # (T, 2, E, F)
    keyed = np.where(supports[..., None], at, 0.0).reshape(2 * T, -1)
    keys = np.ascontiguousarray(np.hstack([supports.reshape(2 * T, E).astype(float), keyed]))
    row_bytes = keys.view(np.dtype((np.void, keys.shape[1] * keys.itemsize)))[:, 0]
    _, first, inverse = np.unique(row_bytes, return_index=True, return_inverse=True)
    regions: list[SupportPolygon | None] = []
    contacts = None
    cache = {} if cache is None else cache
    for index in first:
        key = bytes(row_bytes[index])
        if key not in cache:
            contacts = contacts or TargetContacts(inputs)
            t, kind = divmod(int(index), 2)
            support = supports[t, kind]
            polygon = balance_region(contacts.at(support, landing[t] if kind == 0 else t), inputs.mass)
            if polygon is not None and single_extra > 0 and int(np.count_nonzero(support)) == 1:
                polygon = SupportPolygon(polygon.A, polygon.b - single_extra, polygon.vertices)
            cache[key] = polygon
        regions.append(cache[key])
    per_frame = [regions[i] for i in inverse.reshape(-1)]
    return per_frame[0::2], per_frame[1::2]


def held_exactly(effector: EffectorTargets, config: RetargetConfig) -> bool:
    """True when the effector's contacts are equality rows of the IK (a stance; the seat's position rows
    only, its orientation stays a weighted task): a foot's or the seat's (a support patch) always; on a
    motion planned on this robot's body (``own_body``) every contact, the hands pushing on bars too. A supporting hand that only had a task weight gave way to the CoM pull: with
    the legs and the base held by their stances, swinging an arm was the cheapest way to move the CoM
    (op3/bicycle_mount: the right forearm left the handlebar by 57 mm right after sitting down), and a
    support that moves invalidates the very region the CoM is held in."""
    return bool(effector.mapping.support_patch) or config.own_body


def held_tasks(
    tasks: list[FrameTask], inputs: SequenceInputs, exact: list[bool], t: int = 0
) -> list[FrameTask]:
    """Frame ``t``'s ``tasks`` (the root's, then one per effector) with every contact held exactly
    (``held_exactly``) marked as a stance."""
    held = [tasks[0]]
    for task, effector, is_exact in zip(tasks[1:], inputs.effectors, exact, strict=True):
        held.append(replace(task, hard=bool(effector.contact[t]) and is_exact))
    return held


def initial_qpos(kin: RobotKinematics, config: RetargetConfig, p_root: np.ndarray) -> np.ndarray:
    """The neutral configuration, moved so the root site is at ``p_root`` (3,) [m]."""
    q = kin.neutral_qpos.copy()
    q[3:7] = (1.0, 0.0, 0.0, 0.0)
    kin.set_qpos(q)
    q[0:3] += p_root - kin.data.site_xpos[kin.site_id[config.root_site]]
    return q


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
    the floor or the box top), with its site's body and every body whose contacts count for it (the
    thighs of a seated pelvis rest on the seat: kept at the collision distance, they held the seat
    point 6 mm above the seat they are planned to rest on)."""
    T = inputs.q_posture.shape[0]
    out: list[list[tuple[int, int]]] = [[] for _ in range(T)]
    for e in inputs.effectors:
        bodies = {int(kin.model.site_bodyid[e.site])}
        for name in e.mapping.bodies:
            body = mujoco.mj_name2id(kin.model, mujoco.mjtObj.mjOBJ_BODY, name)
            if body >= 0:
                bodies.add(body)
        for t in np.flatnonzero(e.target_index >= 0):
            owner = target_names[e.target_index[t]].split(".", 1)[0]
            if owner in kin.scene_objects:
                out[t] += [(body, kin.scene_objects.index(owner)) for body in sorted(bodies)]
    return out


class SequenceSolver:
    """The per-frame IK of one motion, its setup (CoM regions, exclusions, limbs) built once.

    :meth:`run` solves a stretch of frames in order, each from the frame before; :meth:`ahead` solves one
    frame afresh, as the first frame is solved, to see where a still pose settles before the frames that
    lead to it are solved; :meth:`set_inputs` replaces the inputs (targets moved) for the frames still to
    solve. ``velocity_limit`` (J,) [rad/s]: the joints move at most this fast between frames (at the
    character's timing); time scaling later handles the acceleration limits.
    """

    def __init__(
        self,
        kin: RobotKinematics,
        config: RetargetConfig,
        inputs: SequenceInputs,
        times: np.ndarray,
        target_names: tuple[str, ...] = (),
        velocity_limit: np.ndarray | None = None,
    ) -> None:
        self.kin, self.config, self.times, self.target_names = kin, config, times, target_names
        self.velocity_limit = velocity_limit
        self.frame_solver = FrameSolver(kin, config)
        T = times.shape[0]
        self.root_site = kin.site_id[config.root_site]
        horizontal = config.root_horizontal_weight
        self.w_root = np.array([horizontal, horizontal, config.root_weight])
        self.dt = np.diff(times, prepend=times[0] - (times[1] - times[0] if T > 1 else 0.01))
        self.limbs = [limb_of(kin, e.mapping.site) for e in inputs.effectors]
        # the floating base moves at most as fast as the CoM may, and turns at the joints' slowest rate
        self.base_step = (
            np.concatenate([np.full(3, config.com_speed), np.full(3, float(np.min(velocity_limit)))])
            if velocity_limit is not None
            else None
        )
        self.qpos = np.full((T, kin.nq), np.nan)
        self.frame_iterations = np.zeros(T, dtype=int)
        self.ahead_iterations = 0
        self.fallback_frames: list[int] = []
        self.region_cache: dict[bytes, SupportPolygon | None] = {}
        self._labelled: SequenceInputs | None = None  # the inputs the label-only tables were built from
        self.set_inputs(inputs)

    def set_inputs(self, inputs: SequenceInputs) -> None:
        """Solve the frames from now on with ``inputs`` (the same effectors and contact labels; targets may
        move): the CoM regions and the exclusions are rebuilt."""
        config, earlier = self.config, self._labelled
        self.inputs = inputs
        qs = inputs.quasi_static.copy()
        qs[1:] |= inputs.quasi_static[:-1]
        qs[:-1] |= inputs.quasi_static[1:]
        self.quasi_static = qs
        if earlier is None or not _same_contacts(earlier, inputs):  # what depends on the labels alone
            self.landing = landing_frames(inputs)
            self.grasped = grasp_exclusions(self.kin, inputs, self.target_names)
            self.exact = [held_exactly(e, config) for e in inputs.effectors]
            self._protected_frames(inputs)
            self._labelled = inputs
        T = inputs.support.shape[0]
        # per frame: every anticipated support has landed (its region may hold the CoM where it is)
        self.landed = ~np.any(inputs.support & (self.landing != np.arange(T)[:, None]), axis=1)
        self.anticipated_regions, self.current_regions = frame_regions(
            inputs, max(0.0, config.single_support_margin - config.com_margin), self.landing, self.region_cache
        )

    def result(self) -> SolvedSequence:
        """The frames solved so far (NaN rows for the rest)."""
        return SolvedSequence(
            self.qpos.copy(), list(self.fallback_frames), self.frame_iterations.copy(), self.ahead_iterations
        )

    def run(self, first: int, stop: int | None = None, q_from: np.ndarray | None = None) -> None:
        """Solve frames ``first`` .. ``stop`` - 1 (to the end with None) in order, frame ``first`` from the
        frame before it (solved earlier); frame 0 from ``q_from``, or the neutral pose with None."""
        T = self.times.shape[0]
        before = self.qpos[first - 1] if first > 0 else self._neutral() if q_from is None else q_from
        q = before.copy()
        self.fallback_frames = [f for f in self.fallback_frames if f < first]
        for t in range(first, T if stop is None else min(stop, T)):
            q, iterations, fell_back = self._solve_frame(t, q, fresh=t == 0)
            self.qpos[t] = q
            self.frame_iterations[t] = iterations
            if fell_back:
                self.fallback_frames.append(t)

    def ahead(self, t: int, q_from: np.ndarray | None = None) -> np.ndarray:
        """Frame ``t`` solved afresh from ``q_from`` (the neutral pose with None), as the first frame is: a
        long solve, its stances weighted then exact, no velocity or CoM-speed limit. The frames stay as
        they are."""
        q = self._neutral() if q_from is None else q_from.copy()
        q, iterations, _ = self._solve_frame(t, q, fresh=True)
        self.ahead_iterations += iterations
        return q

    def _neutral(self) -> np.ndarray:
        """The neutral configuration at the first frame's root target (where frame 0 is solved from)."""
        return initial_qpos(self.kin, self.config, self.inputs.p_root_world[0])

    def _protected_frames(self, inputs: SequenceInputs) -> None:
        """Per frame the (bodies, dofs) of the limbs whose contacts are held exactly, one object per distinct
        set of such limbs (collision rows do not push them)."""
        held = np.stack([e.contact for e in inputs.effectors], axis=1) & np.array(self.exact, dtype=bool)
        cache: dict[tuple[int, ...], tuple[set[int], np.ndarray]] = {}
        self.protected: list[tuple[set[int], np.ndarray]] = []
        for row in held.tolist():
            key = tuple(k for k, is_held in enumerate(row) if is_held)
            if key not in cache:
                limbs = self.limbs
                bodies = set().union(*[limbs[k][0] for k in key]) if key else set()
                dofs = np.unique(np.concatenate([limbs[k][1] for k in key])) if key else np.zeros(0, dtype=int)
                cache[key] = (bodies, dofs)
            self.protected.append(cache[key])

    def _solve_frame(self, t: int, q: np.ndarray, fresh: bool) -> tuple[np.ndarray, int, bool]:
        """(configuration, Gauss-Newton steps, whether a step fell back to the limits) of frame ``t`` from
        ``q``; ``fresh``: solved as a first frame (from afar: no step limits, a long solve)."""
        kin, config, inputs, solver = self.kin, self.config, self.inputs, self.frame_solver
        used, fallbacks = solver.iterations_used, solver.qp_fallbacks
        tasks = [
            FrameTask(
                self.root_site,
                inputs.p_root_world[t],
                inputs.R_root_world[t],
                self.w_root,
                config.root_orientation_weight,
            )
        ]
        for k, e in enumerate(inputs.effectors):
            stance = bool(e.contact[t]) and self.exact[k] and not fresh
            tasks.append(
                FrameTask(
                    e.site,
                    e.p_target_world[t],
                    e.R_target_world[t],
                    e.weight[t],
                    e.orientation_weight[t],
                    stance,
                    # a seat holds the pelvis in place, its lean is a weighted task: with both soles held in
                    # position and orientation, a seat held in both too left the legs and the base no freedom
                    # (18 rows, 18 DOF), and on op3/chair_sit with the toes turned out 25 degrees that one
                    # pose was past a joint range: every seated frame fell back to the soft QP and the seat
                    # drifted 3.3 mm off its target
                    e.mapping.effector != SEAT_EFFECTOR,
                )
            )
        anticipated, current = self.anticipated_regions[t], self.current_regions[t]
        held, margin = current, config.com_margin
        if inputs.com_margin is not None and current is not None and inputs.com_margin[t] < margin:
            # a seat about to land: the feet hold the CoM by a smaller margin (widened by the difference)
            held = SupportPolygon(current.A, current.b + (margin - inputs.com_margin[t]), current.vertices)
            margin = float(inputs.com_margin[t])
        qs = self.quasi_static
        polygons: list[tuple[SupportPolygon, np.ndarray | None]] = []
        box = None
        if not fresh:
            kin.set_qpos(q)
            c = kin.com()[:2]
            hard = current is not None and qs[t]
            # the speed box must not conflict with a hard polygon the CoM has yet to enter
            if current is None or not hard or float(np.minimum.reduce(current.b - current.A @ c)) >= margin:
                box = (c, config.com_speed * self.dt[t])
            if anticipated is not None and not (anticipated is current and qs[t]):
                # a support yet to land cannot hold the CoM yet: towards its region, but no hard rows
                polygons.append(
                    (anticipated, anticipated.A @ c if self.landed[t] else np.full(len(anticipated.b), np.inf))
                )
        if held is not None and (qs[t] or fresh):
            polygons.append((held, None))
        ignore = self.grasped[t] if self.grasped else []
        q_step = None
        if not fresh and self.velocity_limit is not None:
            step, q_joints = self.velocity_limit * self.dt[t], q[kin.joint_qpos]
            q_step = (q_joints - step, q_joints + step, self.base_step * self.dt[t])
        iterations = config.first_frame_iterations if fresh else config.iterations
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
            self.protected[t],
            kinematics_current=not fresh,  # set just above for the CoM
            adapt_step=fresh,
        )
        first_stances = held_tasks(tasks, inputs, self.exact, t) if fresh else []
        if any(task.hard for task in first_stances):
            # from afar a frame is solved with its stances weighted (equality rows that far off conflict with
            # the trust region), which left them a few mm off (op3/chair_stand's seat 2.3 mm, 5 mm with the
            # toes out, and the dry-run starts there); then once more with them exact
            q = solver.solve(q, first_stances, inputs.q_posture[t], inputs.posture_weights, polygons, box,
                             config.iterations, ignore, q_step, self.protected[t])  # fmt: skip
        return q, solver.iterations_used - used, solver.qp_fallbacks > fallbacks


def _same_contacts(a: SequenceInputs, b: SequenceInputs) -> bool:
    """True when two inputs of one motion label the same contacts (frames, targets) on the same effectors."""
    return len(a.effectors) == len(b.effectors) and all(
        x.site == y.site and np.array_equal(x.contact, y.contact) and np.array_equal(x.target_index, y.target_index)
        for x, y in zip(a.effectors, b.effectors, strict=True)
    )
