"""The seat contact measured on the robot's geoms, for a motion planned on the robot's own body.

The plan (and the config's seat site) put a seat point fixed to the pelvis on the seat. A seated robot
rests on whichever of the seat effector's collision geoms is lowest, and where that is below the pelvis
depends on the hip angles. Measured on the solved IK frames of op3/chair_sit: the hip blocks sink 2.0 mm
into the seat, and the dry-run's seat carries its planned share. With the toes turned out 25 degrees (hip
yaw 0.47 rad, hip roll 0.11 rad) the same seat point left them 3.5 mm above it (0.1 mm with the seat's
orientation a weighted task, ``keyrobot.retarget.sequence``), and in the dry-run the seat carried 0 to 3 N
where 12 to 15 N were planned.

This module measures, on the solved frames, the signed distance from the seat effector's geoms to the
seat's object. When a seated stance is off ``SEAT_PRESS`` by more than ``SEAT_TOLERANCE``, it moves that
stance's seat and root targets vertically, faded in over the ``SEAT_FADE`` before the stance, so that
the IK can solve the frames again.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace

import mujoco
import numpy as np

from keyrobot.retarget.config import SEAT_EFFECTOR
from keyrobot.retarget.kinematics import SCENE_PREFIX
from keyrobot.retarget.sequence import SequenceInputs, landing_frames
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
    out = np.full(len(qpos), SEARCH)
    for i, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        for g in robot:
            for s in scene:
                out[i] = min(out[i], mujoco.mj_geomDistance(model, data, g, s, SEARCH, fromto))
    return out


def seat_shifts(
    model: mujoco.MjModel,
    inputs: SequenceInputs,
    times: np.ndarray,
    qpos: np.ndarray,
    target_names: tuple[str, ...],
) -> tuple[np.ndarray, list[dict]]:
    """(T,) [m] the vertical shift of the seat and root targets that holds every seated stance SEAT_PRESS
    deep (zeros where none is needed), and per seated stance what was measured."""
    shift = np.zeros(times.shape[0])
    stances: list[dict] = []
    for effector, start, end, index in _seated_stances(inputs):
        robot, scene = seat_geoms(model, effector.mapping.bodies, target_names[index])
        if not robot or not scene:
            continue
        distance = float(np.mean(seat_depths(model, qpos[start:end], robot, scene)))
        needed = distance + SEAT_PRESS  # > 0: the geoms hover, the targets go down
        stances.append({"target": target_names[index], "t_start": float(times[start]),
                        "t_end": float(times[end - 1]), "mean_depth_mm": -1e3 * distance,
                        "press_mm": 1e3 * SEAT_PRESS, "shift_mm": 0.0})  # fmt: skip
        if abs(needed) <= SEAT_TOLERANCE:
            continue
        stances[-1]["shift_mm"] = -1e3 * needed
        fade = np.clip((times - (times[start] - SEAT_FADE)) / SEAT_FADE, 0.0, 1.0)
        fade[start:end] = 1.0
        if end < len(times):  # standing up: fade out over as long after the stance
            fade[end:] = np.clip(1.0 - (times[end:] - times[end - 1]) / SEAT_FADE, 0.0, 1.0)
        shift = np.where(np.abs(fade * needed) > np.abs(shift), -fade * needed, shift)
    return shift, stances


def _seated_stances(inputs: SequenceInputs) -> Iterator[tuple[EffectorTargets, int, int, int]]:
    """(seat effector, first frame, end frame exclusive, target index) of every seated stance."""
    for effector in inputs.effectors:
        if effector.mapping.effector == SEAT_EFFECTOR:
            for start, end, index in contact_intervals(np.where(effector.contact, effector.target_index, -1)):
                yield effector, start, end, index


def seat_measure_end(inputs: SequenceInputs) -> int:
    """The frame after the last seated stance: :func:`seat_shifts` measures no frame from here on, so a
    first solve may stop here (0 with no seat effector or no seated stance)."""
    return max((end for _, _, end, _ in _seated_stances(inputs)), default=0)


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
