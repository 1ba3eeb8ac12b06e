"""The seat contact measured on the robot's geoms, for a motion planned on the robot's own body.

The plan (and the config's seat site) put a seat point fixed to the pelvis on the seat. A seated robot
rests on whichever of the seat effector's collision geoms is lowest, and where that is below the pelvis
depends on the hip angles. Measured on the solved IK frames of op3/chair_sit: the hip blocks sink 2.0 mm
into the seat, and the dry-run's seat carries its planned share. With the toes turned out 25 degrees (hip
yaw 0.47 rad, hip roll 0.11 rad) the same seat point left them 3.5 mm above it (0.1 mm with the seat's
orientation a weighted task, ``keyrobot.retarget.sequence``), and in the dry-run the seat carried 0 to 3 N
where 12 to 15 N were planned.

This module measures, on solved frames, the signed distance from the seat effector's geoms to the seat's
object. When a seated stance is off ``SEAT_PRESS`` by more than ``SEAT_TOLERANCE``, it moves that stance's
seat and root targets vertically, faded in over the ``SEAT_FADE`` before the stance, and the IK solves the
frames from there with the moved targets (:func:`solve_seated`). A still stance (inputs constant over it,
as on both op3/ chairs) has one configuration: it is measured on its first frame solved ahead, before the
frames that lead to it, so no frame is solved twice (op3/chair_sit had solved 201 frames for 151).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace

import mujoco
import numpy as np

from keyrobot.retarget.config import SEAT_EFFECTOR
from keyrobot.retarget.kinematics import SCENE_PREFIX
from keyrobot.retarget.sequence import SequenceInputs, SequenceSolver, landing_frames
from keyrobot.retarget.targets import EffectorTargets, contact_intervals

SEAT_PRESS = 0.002
"""[m] how deep the seat effector's lowest geom is held in the seat: the depth op3/chair_sit had (hip
blocks 2.0 mm in) when it passed the dry-run with its robust variants."""
SEAT_TOLERANCE = 0.001
"""[m] a seated stance whose mean depth is this close to SEAT_PRESS keeps its targets."""
SEAT_FADE = 0.25
"""[s] the shift fades in over this long before the stance (the IK's contact-weight ramp), so the seat is
approached, not stepped onto."""
SEARCH = 0.05
"""[m] distances beyond this are not measured (far from the seat)."""


def seat_geoms(model: mujoco.MjModel, bodies: tuple[str, ...], target: str) -> tuple[list[int], list[int]]:
    """The collision geoms of the seat effector's ``bodies``, and the seat's: the geom named like the target
    (``chair.seat`` -> ``scene/chair/seat``) when there is one, else every geom of the target's object."""
    body_ids = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in bodies} - {-1}
    collides = (model.geom_contype | model.geom_conaffinity) != 0
    robot = [g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in body_ids and collides[g]]
    owner, _, part = target.partition(".")
    named = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{SCENE_PREFIX}{owner}/{part}")
    if named >= 0:
        return robot, [named]
    prefix = f"{SCENE_PREFIX}{owner}/"
    return robot, [g for g in range(model.ngeom) if (model.geom(g).name or "").startswith(prefix)]


def seat_depths(model: mujoco.MjModel, qpos: np.ndarray, robot: list[int], scene: list[int]) -> np.ndarray:
    """(F,) [m] signed distance of the nearest robot geom to the seat object at each row of ``qpos`` (F, nq)
    (negative: inside); +SEARCH where nothing is within SEARCH."""
    data = mujoco.MjData(model)
    fromto = np.zeros(6)
    pairs = [(g, s) for g in robot for s in scene]
    kinematics, distance, qpos_buffer = mujoco.mj_kinematics, mujoco.mj_geomDistance, data.qpos
    out = []
    for q in qpos:  # a long seated stance measures every frame: the loop is kept lean
        qpos_buffer[:] = q
        kinematics(model, data)
        out.append(min([SEARCH] + [distance(model, data, g, s, SEARCH, fromto) for g, s in pairs]))
    return np.array(out, dtype=float).reshape(len(qpos))


def solve_seated(
    solver: SequenceSolver,
    model: mujoco.MjModel,
    inputs: SequenceInputs,
    times: np.ndarray,
    target_names: tuple[str, ...],
) -> tuple[SequenceInputs, list[dict]]:
    """Solve every frame of ``solver`` (built on ``inputs``) with each seated stance SEAT_PRESS deep on the
    seat's geoms in ``model``; returns the inputs solved (the seat and root targets moved where needed) and
    per seated stance what was measured.

    The stances are taken in order. A still stance (:func:`still`) is measured on its first frame solved
    ahead from the frame before its shift would begin (``SequenceSolver.ahead``), and its frames, solved with
    that shift, are measured again: should they be off by more than SEAT_TOLERANCE, the shift is corrected
    by what they show and solved once more. A stance that moves is measured as the mean over its frames
    solved in order, and the solve goes back to where its shift begins."""
    shift = np.zeros(times.shape[0])
    stances: list[dict] = []
    base, solved = inputs, 0  # solved: the frames solved with the current inputs

    def depth(rows: np.ndarray) -> float:
        return float(np.mean(seat_depths(model, rows, robot, scene)))

    def shifted(needed: float) -> tuple[np.ndarray, SequenceInputs]:
        moved = np.where(np.abs(profile * needed) > np.abs(shift), -profile * needed, shift)
        return moved, shifted_inputs(base, moved)

    for effector, start, end, index in _seated_stances(base):
        robot, scene = seat_geoms(model, effector.mapping.bodies, target_names[index])
        if not robot or not scene:
            continue
        profile = _fade(times, start, end)
        begin = first_shifted_frame(base, profile)  # the first frame a shift of this stance changes
        ahead = still(base, start, end)
        if ahead:
            if begin > solved:
                solver.run(solved, begin)
                solved = begin
            seen = solver.ahead(start, solver.qpos[begin - 1] if begin > 0 else None)
            distance = depth(seen[None])
        else:
            if end > solved:
                solver.run(solved, end)
                solved = end
            distance = depth(solver.qpos[start:end])
        needed = distance + SEAT_PRESS  # > 0: the geoms hover, the targets go down
        stance = {"target": target_names[index], "t_start": float(times[start]), "t_end": float(times[end - 1]),
                  "mean_depth_mm": -1e3 * distance, "press_mm": 1e3 * SEAT_PRESS, "shift_mm": 0.0,
                  "measured_on": "its first frame, solved ahead" if ahead else "its frames"}  # fmt: skip
        stances.append(stance)
        moved, candidate = shift, inputs
        if abs(needed) > SEAT_TOLERANCE:
            moved, candidate = shifted(needed)
            solver.set_inputs(candidate)
            solved = min(solved, begin)
        else:
            needed = 0.0  # what the targets moved by
        if ahead:  # the stance's frames as solved with what the look-ahead found
            if end > solved:
                # a stance from the first frame: that frame was just solved ahead, and starts from there
                solver.run(solved, end, seen if solved == 0 and start == 0 else None)
                solved = end
            residual = depth(solver.qpos[start:end]) + SEAT_PRESS
            if abs(residual) > SEAT_TOLERANCE:  # not where it was seen to settle: shift by what they show too
                needed += residual
                moved, candidate = shifted(needed)
                solver.set_inputs(candidate)
                solved = min(solved, begin)
            stance["solved_depth_mm"] = -1e3 * (residual - SEAT_PRESS)
        if moved is not shift:
            stance["shift_mm"] = -1e3 * needed
            shift, inputs = moved, candidate
    solver.run(solved)
    return inputs, stances


def still(inputs: SequenceInputs, start: int, end: int, tolerance: float = 1e-9) -> bool:
    """True when the IK's targets (the root's, the posture, every effector's position, orientation, weights
    and contact) are constant over frames ``start`` .. ``end`` - 1, so that each frame, solved from the one
    before, settles where the first does. The balance rows may still change at the stance's ends (the seat
    counts as a support from its second frame, key-pose frames are quasi-static); they bind only on a CoM
    outside its region, and :func:`solve_seated` measures the frames as solved to make sure."""
    rows = slice(start, end)
    arrays = [inputs.p_root_world, inputs.R_root_world, inputs.q_posture]
    for e in inputs.effectors:
        arrays += [e.p_target_world, e.R_target_world, e.contact, e.target_index, e.weight, e.orientation_weight]
    return all(
        float(np.max(np.ptp(np.asarray(a[rows], dtype=float), axis=0), initial=0.0)) <= tolerance for a in arrays
    )


def _fade(times: np.ndarray, start: int, end: int) -> np.ndarray:
    """(T,) a seated stance's share of its shift per frame: 1 over the stance, faded in over the SEAT_FADE
    before it and, when the stance ends before the motion does (standing up), out over as long after it."""
    fade = np.clip((times - (times[start] - SEAT_FADE)) / SEAT_FADE, 0.0, 1.0)
    fade[start:end] = 1.0
    if end < len(times):
        fade[end:] = np.clip(1.0 - (times[end:] - times[end - 1]) / SEAT_FADE, 0.0, 1.0)
    return fade


def _seated_stances(inputs: SequenceInputs) -> Iterator[tuple[EffectorTargets, int, int, int]]:
    """(seat effector, first frame, end frame exclusive, target index) of every seated stance."""
    for effector in inputs.effectors:
        if effector.mapping.effector == SEAT_EFFECTOR:
            for start, end, index in contact_intervals(np.where(effector.contact, effector.target_index, -1)):
                yield effector, start, end, index


def first_shifted_frame(inputs: SequenceInputs, shift: np.ndarray) -> int:
    """The first frame whose IK inputs :func:`shifted_inputs` changes: where the seat or the root moves, or
    where the seat counts as a support yet to land at a landing frame that moves (its region is built at
    that target: ``sequence.landing_frames``). The IK solves frames in order, each from the one before,
    so the frames before this one need no second solve. T when nothing moves."""
    moved = shift != 0
    seat = [k for k, e in enumerate(inputs.effectors) if e.mapping.effector == SEAT_EFFECTOR]
    if seat:
        k = seat[0]
        moved = moved | (inputs.support[:, k] & moved[landing_frames(inputs)[:, k]])
    hits = np.flatnonzero(moved)
    return int(hits[0]) if hits.size else len(shift)


def shifted_inputs(inputs: SequenceInputs, shift: np.ndarray) -> SequenceInputs:
    """``inputs`` with the seat effector's and the root's targets moved up by ``shift`` (T,) [m]."""
    effectors = []
    for effector in inputs.effectors:
        if effector.mapping.effector == SEAT_EFFECTOR:
            p = effector.p_target_world.copy()
            p[:, 2] += shift
            effector = replace(effector, p_target_world=p)
        effectors.append(effector)
    root = inputs.p_root_world.copy()
    root[:, 2] += shift
    return replace(inputs, effectors=effectors, p_root_world=root)
