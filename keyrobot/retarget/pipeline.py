"""``retarget(character_motion, robot_config, options) -> (robot_motion, report)``.

Steps: scale (leg length) -> character effector frames at robot scale -> per-frame targets
with frozen stance contacts -> warm-started whole-body IK with the balance, limit and
self-collision constraints -> time scaling for velocity/acceleration limits -> the robot
motion and its report.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from keyrobot.errors import RetargetError
from keyrobot.motion import Motion, new_provenance, sha256_file
from keyrobot.retarget.balance import (
    approach_frames,
    quasi_static_frames,
    steady_support,
    support_schedule,
    support_surfaces,
)
from keyrobot.retarget.com_timing import com_acceleration_limit, com_path
from keyrobot.retarget.config import SEAT_EFFECTOR, RetargetConfig, load_retarget_config
from keyrobot.retarget.kinematics import RobotKinematics, load_model
from keyrobot.retarget.report import build_report, joint_rows
from keyrobot.retarget.scaling import leg_length_scale, rebuild_scene, scale_positions, scale_scene
from keyrobot.retarget.seat_contact import solve_seated
from keyrobot.retarget.sequence import SequenceInputs, SequenceSolver
from keyrobot.retarget.targets import EffectorFrames, contact_intervals, effector_targets, posture_targets
from keyrobot.retarget.timescale import TimeScaled, time_scale
from keyrobot.robot_config import RobotConfig

if TYPE_CHECKING:
    from keyrobot.scene import Scene

QUASI_STATIC_ACCELERATION_FRACTION = 0.5  # of the joints' acceleration limits, in quasi-static frames
# [s] of character time over which a landed foot's sag compensation takes its share of the load (compliance.
# support_shares). op3/box_step_up, robust 6: 0.15 -> 3/6, 0.3 -> 4/6, 0.6 -> 5/6, 1.0 -> 3/6 (the slip is gone
# from 0.3 on; what still fails is the trailing toe touching the box face, which varies with the timing)
TOUCHDOWN_LOAD_S = 0.6


@dataclass(frozen=True)
class RetargetOptions:
    """Per-run options. ``joint_margin`` [rad] overrides the config's; ``fps`` [Hz] of the output
    (default: the input's); ``time_scaling`` False keeps the character's timing (limits then
    only reported); ``root_orientation_segment``: the character segment whose orientation the
    robot's torso follows; ``input_path``: the motion's file, hashed into the provenance."""

    joint_margin: float | None = None
    fps: float | None = None
    time_scaling: bool = True
    root_orientation_segment: str = "thorax"
    input_path: Path | None = None


def character_frames(
    motion: Motion, names: list[str], segment: str
) -> tuple[EffectorFrames, Any, float, dict[str, np.ndarray]]:
    """Effector frames (character scale) of ``motion``, the root frame, the character leg length [m]
    and the effectors' neutral-pose positions relative to the root (3,) [m]."""
    from keyrobot.character.skeleton import Skeleton
    from keyrobot.errors import InputError

    try:
        skeleton = Skeleton.from_metadata(motion.metadata.get("character", {}))
        missing = [n for n in skeleton.joint_names if n not in motion.joint_names]
        if missing:
            raise RetargetError(
                f"the character motion lacks skeleton joint(s) {', '.join(missing[:5])}: not a keyrobot character"
            )
        columns = [motion.joint_index(n) for n in skeleton.joint_names]
        q = motion.joint_positions[:, columns]
        transforms = skeleton.forward_kinematics(q, motion.root_position, motion.root_orientation)
        frames = skeleton.effector_frames(q, None, None, names=names, transforms=transforms)  # type: ignore[arg-type]
        root_R = transforms.rotations[:, skeleton.segment_index(segment)]
        neutral = skeleton.effector_frames(
            skeleton.neutral(1), np.zeros((1, 3)), np.array([[1.0, 0.0, 0.0, 0.0]]), names=names
        )
    except InputError as error:
        raise RetargetError(f"cannot rebuild the character of the motion: {error}") from None
    out = {name: (frame.position, frame.rotation) for name, frame in frames.items()}
    p_neutral = {name: frame.position[0] for name, frame in neutral.items()}
    return out, root_R, float(skeleton.dims.standing_root_height), p_neutral


def planned_on_this_robot(motion: Motion, robot: RobotConfig) -> bool:
    """True when the character motion was planned on this robot's own body: its ``metadata["character"]``
    names the robot (``"robot": "<name>"``), as ``synth --robot`` writes it."""
    character = motion.metadata.get("character", {})
    return isinstance(character, dict) and character.get("robot") == robot.name


def match_widths(
    kin: RobotKinematics,
    config: RetargetConfig,
    frames: EffectorFrames,
    p_neutral: dict[str, np.ndarray],
    R_root: np.ndarray,
    scale: float,
) -> EffectorFrames:
    """Shift ``match_width`` effectors sideways, in the root's heading frame, so the robot keeps its
    own stance width (the robot's zero-pose lateral site offset instead of the scaled character's);
    shift ``match_forward`` effectors forward by the same rule (the seat point: the robot's pelvis
    sits where the character's root is); add ``forward_offset``."""
    out = dict(frames)
    p_root_site = kin.zero_pose_site_position(config.root_site)
    heading = np.arctan2(R_root[:, 1, 0], R_root[:, 0, 0])
    left_world = np.stack([-np.sin(heading), np.cos(heading), np.zeros_like(heading)], axis=1)
    forward_world = np.stack([np.cos(heading), np.sin(heading), np.zeros_like(heading)], axis=1)
    for e in config.effectors:
        if e.effector not in frames:
            continue
        if e.forward_offset:
            p, R = out[e.effector]
            out[e.effector] = (p + e.forward_offset * forward_world, R)
        if e.match_forward:
            robot_x = kin.zero_pose_site_position(e.site)[0] - p_root_site[0]
            p, R = out[e.effector]
            out[e.effector] = (p + (robot_x - scale * p_neutral[e.effector][0]) * forward_world, R)
        if not e.match_width:
            continue
        robot_y = kin.zero_pose_site_position(e.site)[1] - p_root_site[1]
        shift = robot_y - scale * p_neutral[e.effector][1]
        p, R = out[e.effector]
        out[e.effector] = (p + shift[..., None] * left_world if np.ndim(shift) else p + shift * left_world, R)
    return out


COM_CHECK_PASSES = 3
"""Re-timings at most that bring the output frames' CoM acceleration within ``COM_CHECK_SLACK`` of its bound."""
COM_CHECK_SLACK = 1.2
"""The output frames' CoM (of the interpolated poses) may exceed the acceleration bound the retiming puts on the
CoM through the IK frames by this factor before those stretches are re-timed: the two differed by up to 21 % on
op3/box_step_up, and a swing lifted right after its lift-off (``OWN_BODY_SWING_REACH``) made it 58 %."""
COM_CHECK_UNDERSHOOT = 0.95
"""A re-timing tightens the CoM's limit to this share of what the excess asks: exactly that much converged
slowly (op3/box_step_up at 18.4 s: 1.29, 1.02, 1.00, 1.05 times the bound over three re-timings; with 0.95:
1.29, 1.02, 0.93, 0.03 s longer)."""


def _com_within_bound(
    kin: RobotKinematics,
    config: RetargetConfig,
    times: np.ndarray,
    path: np.ndarray,
    columns: np.ndarray,
    v_max: np.ndarray,
    a_max: np.ndarray,
    fps: float,
    timed: TimeScaled,
) -> TimeScaled:
    """``timed``, re-timed where the CoM of its output frames accelerates faster than ``COM_CHECK_SLACK`` times
    its bound (``com_acceleration_limit``): the CoM columns' limit is tightened by the excess at the IK frames
    around each such output frame (the path is unchanged; the motion only gets slower there). Each re-timing
    starts from the grid and aims the previous one ended with (limits only tighten): on ladder_climb that took
    the retarget from 19.7 to 15.2 s, with durations within 0.05 %."""
    for _ in range(COM_CHECK_PASSES):
        com = com_path(kin, timed.qpos[:, : kin.nq])
        dt = np.diff(timed.times)
        if len(dt) < 2:
            return timed
        velocity = np.diff(com[:, :2], axis=0) / dt[:, None]
        acceleration = np.abs(np.diff(velocity, axis=0) / dt[1:, None]).max(axis=1)
        ratio = acceleration / (COM_CHECK_SLACK * com_acceleration_limit(com[1:-1, 2], config.com_margin))
        over = np.flatnonzero(ratio > 1.0)
        if over.size == 0:
            return timed
        tighten = np.ones(len(times))
        for sources in (timed.source_before, timed.source_after):
            np.minimum.at(tighten, sources[over + 1], COM_CHECK_UNDERSHOOT / ratio[over])
        a_max = a_max.copy()
        a_max[:, -2:] *= tighten[:, None]
        timed = time_scale(times, path, columns, v_max, a_max, fps, start=timed.grid)
    return timed


def own_body_config(config: RetargetConfig) -> RetargetConfig:
    """The retarget settings for a motion planned on the robot's own body: scale 1, and none of the
    corrections a scaled human needs (the stand crouch is already in the plan, the feet, hips and seat
    point are the robot's own, so no width matching, no forward perch and no forward matching); the swing
    clearance is ``own_body_swing_clearance`` when set: the planner already lifted the robot's own foot."""
    measured = {e.effector: e for e in config.measured_effectors}
    effectors = tuple(
        replace(measured.get(e.effector, e), match_width=False, forward_offset=0.0, match_forward=False,
                orientation=e.orientation or e.effector == SEAT_EFFECTOR,
                orientation_weight=e.orientation_weight if e.orientation else 0.3)
        for e in config.effectors
    )  # fmt: skip
    swing = (
        config.swing_clearance if config.own_body_swing_clearance is None else config.own_body_swing_clearance
    )
    return replace(
        config, scale=1.0, root_height_offset=0.0, crouch_fade=0.0, effectors=effectors, own_body=True,
        swing_clearance=swing,
    )  # fmt: skip


def retarget(
    character_motion: Motion,
    robot_config: RobotConfig,
    options: RetargetOptions | None = None,
) -> tuple[Motion, dict[str, Any]]:
    """Map a character motion onto the robot; returns the robot motion and the report dict."""
    options = options or RetargetOptions()
    motion = character_motion
    if motion.kind != "character":
        raise RetargetError(f"expected a character motion (kind 'character'), got kind '{motion.kind}'")
    config = load_retarget_config(robot_config)
    if options.joint_margin is not None:
        if not 0 <= options.joint_margin <= 0.5:
            raise RetargetError(f"joint margin {options.joint_margin} rad is outside [0, 0.5]")
        config = replace(config, joint_margin=float(options.joint_margin))
    if planned_on_this_robot(motion, robot_config):
        config = own_body_config(config)
    started, started_cpu = time.perf_counter(), time.process_time()
    names = [e.effector for e in config.effectors]
    frames, R_root, character_leg, p_neutral = character_frames(
        motion, names, options.root_orientation_segment
    )
    character_scene = motion.metadata.get("scene", {"objects": []})
    rebuilt = rebuild_scene(character_scene)  # once: its geoms are computed from the objects' parameters

    kin: RobotKinematics | None = None
    if config.scale is not None:  # the scene is known before the robot is measured: one model
        scale = config.scale
    else:  # the scale is the robot's leg over the character's: measured on a model without the scene
        kin = RobotKinematics(robot_config, config, config.collision_activation)
        scale = leg_length_scale(kin.zero_pose_site_height(*config.leg_sites), character_leg)
    scene = scale_scene(character_scene, scale, rebuilt)
    if kin is None or config.scene_collisions or config.floor_collisions:
        kin = RobotKinematics(
            robot_config, config, config.collision_activation, scene if config.scene_collisions else None,
            floor=config.floor_collisions,
        )  # fmt: skip
    frames = {n: (scale_positions(p, scale), R) for n, (p, R) in frames.items()}
    frames = match_widths(kin, config, frames, p_neutral, R_root, scale)
    p_root = scale_positions(motion.root_position, scale)
    bars = bar_targets(rebuilt, float(scene.get("scale", 1.0)))
    inputs = _sequence_inputs(kin, config, motion, frames, scene, p_root, R_root, bars)
    surfaces = support_surfaces(kin.model, inputs.effectors, motion.target_names, scene, robot_config, bars)
    inputs = replace(inputs, surfaces=surfaces, mass=float(kin.model.body_subtreemass[kin.base_body]))

    velocity_limit = config.ik_velocity_factor * robot_config.max_velocity if options.time_scaling else None
    seat_stances: list[dict] = []
    solver = SequenceSolver(kin, config, inputs, motion.times, motion.target_names, velocity_limit)
    if config.own_body:  # the seat held at its depth on the robot's geoms (keyrobot.retarget.seat_contact)
        model = load_model(robot_config, config, scene)
        inputs, seat_stances = solve_seated(solver, model, inputs, motion.times, motion.target_names)
    else:
        solver.run(0)
    solved = solver.result()
    ik_seconds, ik_cpu_seconds = time.perf_counter() - started, time.process_time() - started_cpu
    fps = float(options.fps or motion.fps)
    path, joint_columns = solved.qpos, kin.joint_qpos
    a_max = robot_config.max_acceleration  # the velocity limits come with the time scaling (torque-speed)
    sag = None
    if config.sag_compensation:
        sag = _sag_compensation(kin, config, inputs, motion.times, solved.qpos)
        # the commanded joints ride along as extra columns: one warp keeps plan and command in step,
        # and the time scaling keeps both inside the velocity and acceleration limits
        J = len(kin.joint_qpos)
        path = np.hstack([solved.qpos, sag[0]])
        joint_columns = np.concatenate([kin.joint_qpos, kin.nq + np.arange(J)])
        a_max = np.tile(a_max, 2)
    if not options.time_scaling:
        v_max, a_max = np.full(len(joint_columns), np.inf), np.full(len(joint_columns), np.inf)
    else:
        T = len(motion.times)
        # what the servos' torque leaves for speed: the planned and the commanded joints alike
        torque_limited = _torque_speed_limits(kin, robot_config, T, None if sag is None else sag[1])
        v_max = np.tile(torque_limited, (1, len(joint_columns) // len(kin.joint_qpos)))
        a_max = np.broadcast_to(a_max, (T, len(joint_columns))).copy()
        # quasi-static stretches (weight shifts) move slower: at the full limits the dry-run's CoP
        # leaves the support polygon's 5 mm margin on box_step_up
        a_max[inputs.quasi_static] *= QUASI_STATIC_ACCELERATION_FRACTION
        # the CoM's horizontal position rides along as two columns whose acceleration keeps the ZMP near it
        com = com_path(kin, solved.qpos)
        a_com = com_acceleration_limit(com[:, 2], config.com_margin)
        joint_columns = np.concatenate([joint_columns, path.shape[1] + np.arange(2)])
        path = np.hstack([path, com[:, :2]])
        v_max = np.hstack([v_max, np.full((T, 2), np.inf)])
        a_max = np.hstack([a_max, np.column_stack([a_com, a_com])])
    timed = time_scale(motion.times, path, joint_columns, v_max, a_max, fps)
    if options.time_scaling:
        timed = _com_within_bound(kin, config, motion.times, path, joint_columns, v_max, a_max, fps, timed)
        timed = timed._replace(qpos=timed.qpos[:, :-2])
    commanded = None
    if sag is not None:
        commanded = timed.qpos[:, kin.nq :]
        timed = timed._replace(qpos=timed.qpos[:, : kin.nq])
    robot_motion = _robot_motion(
        motion, robot_config, kin, inputs, timed, scale, scene, fps, options.input_path
    )
    # the report measures the plan (the IK's stances, balance, collisions); the joint rows measure what
    # is sent; the contact labels the motion carries may be longer (contact_lead)
    ik_contacts = robot_motion.metadata.pop("ik_contact_targets")
    planned = replace(robot_motion, contact_targets=ik_contacts)
    if not np.array_equal(ik_contacts, robot_motion.contact_targets):
        # the IK's frozen stances, where the labels run longer: (effector, target, first frame, end frame)
        robot_motion.metadata["ik_stances"] = [
            [name, robot_motion.target_names[index], int(start), int(end)]
            for c, name in enumerate(robot_motion.contact_names)
            for start, end, index in contact_intervals(ik_contacts[:, c])
        ]
    report = build_report(kin, config, robot_config, planned, inputs, timed, scale, scene)
    if seat_stances:
        report["seat_contact"] = seat_stances
    # the equilibrium test's force per contact and frame [N], for the dry-run's "planned support is real"
    forces = report.pop("_planned_forces")
    robot_motion.metadata["planned_forces"] = {
        "effectors": [e.mapping.effector for e in inputs.effectors],
        "newtons": forces.tolist(),
    }
    if commanded is not None and sag is not None:
        robot_motion = replace(robot_motion, joint_positions=commanded)
        report["joints"] = joint_rows(kin, robot_config, robot_motion)
        correction = commanded - timed.qpos[:, kin.joint_qpos]
        worst = np.abs(correction).max(axis=0)
        j = int(worst.argmax())
        report["sag_compensation"] = {
            "max_correction": float(worst[j]),
            "joint": kin.joint_names[j],
            "max_torque": float(np.abs(sag[1]).max()),
            "smoothing": config.sag_smoothing,
        }
        # the pose the commands are expected to produce (joint_positions are the servo goals)
        robot_motion.metadata["sag_compensation"] = {
            **report["sag_compensation"],
            "planned_joint_positions": np.round(timed.qpos[:, kin.joint_qpos], 6).tolist(),
        }
    report["performance"] = {
        "frames": motion.num_frames,
        "ik_seconds": ik_seconds,
        "ik_cpu_seconds": ik_cpu_seconds,
        # CPU time of this process: on a shared machine the wall clock also counts other work
        "frames_per_second": motion.num_frames / max(ik_cpu_seconds, 1e-9),
        "wall_frames_per_second": motion.num_frames / max(ik_seconds, 1e-9),
        "ik_iterations": solved.iterations,
        "qp_fallback_frames": solved.fallback_frames,
    }
    robot_motion.metadata["retarget_report"] = report
    return robot_motion, report


def _torque_speed_limits(
    kin: RobotKinematics, robot_config: RobotConfig, frames: int, holding: np.ndarray | None
) -> np.ndarray:
    """(frames, J) joint velocity limits [rad/s] within the dry-run's torque threshold (``[safety] max_torque``)
    once the holding torques (frames, J) [N m] (None: not computed, taken as 0) and the MJCF's joint damping and
    armature have their share (``torque_speed``)."""
    from keyrobot.retarget.torque_speed import BUDGET_FRACTION, torque_speed_limits
    from keyrobot.safety.thresholds import config_thresholds

    max_torque = config_thresholds(robot_config.sections.get("safety", {}), str(robot_config.path)).max_torque
    model = kin.model
    return torque_speed_limits(
        robot_config.max_velocity,
        robot_config.max_acceleration,
        np.zeros((frames, len(kin.joint_dof))) if holding is None else holding,
        model.dof_damping[kin.joint_dof],
        model.dof_armature[kin.joint_dof],
        BUDGET_FRACTION * max_torque,
    )


def _sag_compensation(
    kin: RobotKinematics, config: RetargetConfig, inputs: SequenceInputs, times: np.ndarray, qpos: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Commanded joints (T, J) pre-compensating the servos' sag on the planned path, and the torques."""
    from keyrobot.retarget.balance import bears_on_corners
    from keyrobot.retarget.compliance import compensate_sag

    sites = [(t.site, tuple(t.mapping.support_patch)) for t in inputs.effectors]
    supporting = np.stack([t.contact for t in inputs.effectors], axis=1)
    # a seat or a hand shares the load with the feet in a proportion the statics leave open (the
    # posture decides it); those frames stay uncompensated, the feet-only frames are compensated
    feet = np.array([bool(t.mapping.orientation and t.mapping.support_patch) for t in inputs.effectors])
    supporting[np.any(supporting & ~feet, axis=1)] = False
    bearing = tuple(
        bool(foot) and bears_on_corners(t.mapping.effector) for foot, t in zip(feet, inputs.effectors, strict=True)
    )
    margin = config.joint_margin
    return compensate_sag(
        kin.model, kin.data, times, qpos, kin.joint_qpos, kin.joint_dof, sites, supporting,
        kin.lower + margin, kin.upper - margin, config.sag_smoothing, config.support_lookahead,
        TOUCHDOWN_LOAD_S, bearing,
    )  # fmt: skip


def bar_targets(scene: Scene, scale: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Bar-like targets (rungs, pedals, handlebars) of the character's ``scene``: name -> (contact point (3,)
    at robot scale [m], unit axis (3,))."""
    return {
        name: (scale * np.asarray(t.pos, float), np.asarray(t.axis, float) / np.linalg.norm(t.axis))
        for name, t in scene.targets.items()
        if t.kind == "bar"
    }


def _sequence_inputs(
    kin: RobotKinematics,
    config: RetargetConfig,
    motion: Motion,
    frames: EffectorFrames,
    scene: dict,
    p_root: np.ndarray,
    R_root: np.ndarray,
    bars: dict[str, tuple[np.ndarray, np.ndarray]],
) -> SequenceInputs:
    """What the IK tracks per frame: every mapped effector's targets (``bars``: :func:`bar_targets`), the
    posture, the supports and their look-ahead, the quasi-static frames, the root's target."""
    effectors = [
        effector_targets(
            e,
            kin.site_id[e.site],
            frames,
            kin.zero_pose_site_rotation(e.site),
            motion,
            scene,
            config.contact_ramp,
            bars,
            config.stance_clearance,
            config.swing_clearance,
            config.toe_clearance,
            exact=config.own_body,
        )
        for e in config.effectors
    ]
    neutral = kin.neutral_qpos[kin.joint_qpos]
    q_posture, posture_weights = posture_targets(config, kin.joint_names, neutral, motion)
    # every contact supports: feet, seat and hands (they push; the statics say how much they can)
    supporting = np.stack([t.contact for t in effectors], axis=1)
    schedule = support_schedule(supporting, motion.times, config.support_lookahead)
    quasi_static = quasi_static_frames(motion.times, motion.metadata)
    com_margin = seat_approach_margins(config, effectors, supporting, motion.times)
    R_root_site = R_root @ kin.zero_pose_site_rotation(config.root_site)
    offset = config.root_height_offset
    if offset is None:
        offset = kin.neutral_site_height(config.root_site) - kin.zero_pose_site_height(*config.leg_sites)
    if config.crouch_fade > 0:
        # the stand crouch (knees bent so they never reach the straight-leg singularity) matters only
        # near standing; as the character's hips drop (sitting down) it fades out, so the robot's hips
        # are not lower over a seat than the scaled character's
        standing = kin.zero_pose_site_height(*config.leg_sites)
        drop = np.clip(standing - p_root[:, 2], 0.0, None)
        fade = np.clip(1.0 - drop / config.crouch_fade, 0.0, 1.0)
        p_root = p_root.copy()
        p_root[:, 2] += offset * fade
    else:
        p_root = p_root + np.array([0.0, 0.0, offset])
    return SequenceInputs(
        effectors=effectors,
        p_root_world=p_root,
        R_root_world=R_root_site,
        q_posture=q_posture,
        posture_weights=posture_weights,
        support=schedule,
        support_now=steady_support(supporting),
        quasi_static=quasi_static,
        com_margin=com_margin,
    )


def seat_approach_margins(
    config: RetargetConfig, effectors: list, supporting: np.ndarray, times: np.ndarray
) -> np.ndarray | None:
    """(T,) CoM margin [m] over the current supports; None when the config does not relax it.

    ``seat_approach_margin`` in the ``support_lookahead`` before a seat takes the robot and while the
    robot sits on a seat it landed on, except in the ``support_lookahead`` before it stands up again
    (there the CoM must be well over the feet); ``com_margin`` elsewhere, a motion's opening seated
    stretch included (chair_stand fell back onto its seat at 10 mm).

    Why: on the way down the seat is a few millimetres under the thighs, so a CoM that strays back lands
    the robot on it a little early instead of tipping it over. Holding the full margin there pinned the
    OP3's hips at their flexion limit, and the IK found the CoM room by yawing both hips the same way:
    human chair_sit rolled the torso 0.23 rad, landed on one buttock and slid 10.7 mm on the seat.
    """
    relaxed = config.seat_approach_margin
    seats = [k for k, e in enumerate(effectors) if e.mapping.effector == SEAT_EFFECTOR]
    if relaxed is None or relaxed >= config.com_margin or not seats:
        return None
    approach = np.zeros(times.shape[0], dtype=bool)
    for k in seats:
        seated = supporting[:, k]
        # seated in a run that began after a frame off the seat (the robot landed in this motion)
        last_off = np.maximum.accumulate(np.where(seated, 0, np.arange(1, seated.shape[0] + 1)))
        landed = seated & (last_off > 0)
        leaving = approach_frames(~seated, times, config.support_lookahead)  # seated, about to stand up
        approach |= approach_frames(seated, times, config.support_lookahead) | (landed & ~leaving)
    return np.where(approach, relaxed, config.com_margin)


def _robot_motion(
    motion: Motion,
    robot: RobotConfig,
    kin: RobotKinematics,
    inputs: SequenceInputs,
    timed: Any,
    scale: float,
    scene: dict,
    fps: float,
    input_path: Path | None,
) -> Motion:
    contact_names = tuple(
        t.mapping.effector for t in inputs.effectors if t.mapping.effector in motion.contact_names
    )
    columns = [motion.contact_names.index(n) for n in contact_names]
    # between two original frames a contact holds only when it holds on both (conservative)
    before = motion.contact_targets[timed.source_before][:, columns]
    after = motion.contact_targets[timed.source_after][:, columns]
    contact_targets = np.where(before == after, before, -1)
    ik_contact_targets = contact_targets
    leads = [next(t for t in inputs.effectors if t.mapping.effector == n) for n in contact_names]
    if any(t.mapping.contact_lead > 0 for t in leads):
        from keyrobot.retarget.checks import lead_contacts

        extra = robot.section("safety").get("effector_bodies", {})
        bodies = [
            {
                kin.model.body(int(kin.model.site_bodyid[t.site])).name,
                *t.mapping.bodies,
                *extra.get(t.mapping.effector, []),
            }
            for t in leads
        ]
        contact_targets = lead_contacts(
            robot.mjcf_path, scene, timed.qpos, contact_targets, motion.target_names, bodies,
            [t.mapping.contact_lead for t in leads],
        )  # fmt: skip
    warp = timed.warp

    def retime(t: float) -> float:
        return float(np.interp(t, motion.times - motion.times[0], warp))

    keyposes = []
    for pose in motion.metadata.get("keyposes", []) or []:
        new_time = retime(float(pose.get("time", 0.0)) - float(motion.times[0]))
        keyposes.append({**pose, "time": new_time, "frame": int(np.argmin(np.abs(timed.times - new_time)))})
    quasi = [
        [retime(float(a) - motion.times[0]), retime(float(b) - motion.times[0])]
        for a, b in motion.metadata.get("quasi_static", []) or []
    ]
    metadata = {
        "robot": {"name": robot.name, "config_sha256": robot.sha256, "scale": scale},
        "scene": scene,
        "keyposes": keyposes,
        "quasi_static": quasi,
        "character": motion.metadata.get("character", {}),
        "ik_contact_targets": ik_contact_targets,  # popped by retarget() for its report
    }
    inputs_sha = {str(robot.path): robot.sha256}
    if input_path is not None:
        inputs_sha[str(input_path)] = sha256_file(input_path)
    provenance = new_provenance(
        scenario=motion.provenance.get("scenario"),
        robot_config=str(robot.path),
        source_provenance=motion.provenance,
    )
    provenance["inputs"] = inputs_sha
    qpos = timed.qpos
    return Motion(
        kind="robot",
        fps=fps,
        joint_names=kin.joint_names,
        times=timed.times,
        joint_positions=qpos[:, kin.joint_qpos],
        root_position=qpos[:, 0:3],
        root_orientation=qpos[:, 3:7],
        contact_names=contact_names,
        target_names=motion.target_names,
        contact_targets=contact_targets,
        provenance=provenance,
        metadata=metadata,
    )
