"""Self-collision sweep of the OP3 model's joints: where each joint's collision-free range ends.

For every hinge joint, starting from the zero pose and from the ``stand`` keyframe, with each neighbouring
joint of the same chain (the parent and child hinges) held at a few values, the joint is stepped away from
its start value in both directions until MuJoCo's collision detection (``mj_forward`` then ``data.contact``)
reports a penetrating contact between two robot geoms. Excluded pairs never appear in ``data.contact``
(MuJoCo filters them, and parent/child pairs, in the broad phase).

Each contact is classed as
- ``chain``: the moved links against their own limb or the torso (an ancestor of every limb). These
  collisions exist whatever the other limbs do, so they bound the joint range.
- ``other``: against another limb (the other leg, an arm against a leg, an arm against the head), and
  against the torso when the moved links hang from a joint of their limb that sits elsewhere (a forearm
  below its shoulder, a shank and foot below the hip): the proximal joints move them clear of the torso
  (arm forward, hip extended). These depend on the pose; they are reported but left to the per-frame
  self-collision checks of the retargeting and the dry-run.

The final range is ``[max(human_lo, sweep_lo) + margin, min(human_hi, sweep_hi) - margin]``, rounded
towards the inside to 0.01 rad. Run ``python keyrobot/sim/robots/op3/sweep_ranges.py`` and paste the
table into README.md; the MJCF ranges are then edited by hand to match.
"""

from __future__ import annotations

import argparse
import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

MODEL_XML = Path(__file__).resolve().parent / "op3.xml"
LEVER = 0.01
"""[m] a proximal joint further than this from the moved joint's axis is a lever that moves it clear."""

# Human-like ranges [rad] in this model's convention (same axes both sides: pitch +y, roll +x, yaw +z).
# Sources: standard clinical ranges of motion (neck, shoulder, elbow, hip, knee, ankle); see README.md.
HUMAN_RANGES: dict[str, tuple[float, float]] = {
    "head_pan": (-1.40, 1.40),  # neck rotation 80 deg each way
    "head_tilt": (-1.05, 0.87),  # extension (look up) 60 deg, flexion (look down) 50 deg
    "l_sho_pitch": (-3.14, 1.05),  # flexion (forward) 180 deg, extension 60 deg
    "l_sho_roll": (-2.09, 1.57),  # zero = arm out sideways (90 deg abduction): adduction 30 deg past the side
    "l_el": (-2.53, 0.17),  # flexion 145 deg towards the body, hyperextension 10 deg
    "r_sho_pitch": (-3.14, 1.05),
    "r_sho_roll": (-1.57, 2.09),
    "r_el": (-0.17, 2.53),
    "l_hip_yaw": (-0.79, 0.79),  # internal/external rotation 45 deg
    "l_hip_roll": (-0.52, 0.79),  # adduction 30 deg, abduction 45 deg (left: + = abduction)
    "l_hip_pitch": (-2.09, 0.52),  # flexion 120 deg (thigh forward = negative), extension 30 deg
    "l_knee": (-0.09, 2.62),  # hyperextension 5 deg, flexion 150 deg
    "l_ank_pitch": (-0.79, 0.87),  # dorsiflexion 45 deg (weight-bearing squat), plantarflexion 50 deg
    "l_ank_roll": (-0.52, 0.35),  # inversion 30 deg, eversion 20 deg (left: + = eversion)
    "r_hip_yaw": (-0.79, 0.79),
    "r_hip_roll": (-0.79, 0.52),
    "r_hip_pitch": (-2.09, 0.52),
    "r_knee": (-0.09, 2.62),
    "r_ank_pitch": (-0.79, 0.87),
    "r_ank_roll": (-0.35, 0.52),
}
NEIGHBOUR_STEP = 0.25  # [rad] neighbouring joints are held at their start value and +/- this
LIMBS = ("head", "l_sho", "r_sho", "l_hip", "r_hip")  # the torso's child chains, by first body name


@dataclass(frozen=True)
class SweepResult:
    """Collision-free interval [rad] of one joint and the first contact met at each end."""

    joint: str
    chain_lo: float  # first colliding angle below the start, chain contacts only (-inf: none)
    chain_hi: float
    any_lo: float  # first colliding angle with any robot geom (-inf: none)
    any_hi: float
    why_lo: str  # geom pair of the limiting chain contact ("" if none)
    why_hi: str


def _limb_of(model: mujoco.MjModel, body: int) -> str:
    """Name of the torso child chain a body belongs to ("torso" for the torso itself)."""
    while model.body_parentid[body] not in (0, 1):
        body = model.body_parentid[body]
    if model.body_parentid[body] == 0:
        return "torso"
    name = model.body(body).name
    return next((limb for limb in LIMBS if name.startswith(limb)), name)


def _behind_a_lever(model: mujoco.MjModel, data: mujoco.MjData, moved: set[int]) -> bool:
    """True when the moved chain hangs from a joint of its limb that sits elsewhere (an elbow below its
    shoulder, a knee below its hip): the torso it may meet can then be moved out of its way."""
    root = next(b for b in moved if model.body_parentid[b] not in moved)
    here = [data.xanchor[j] for j in range(model.njnt) if model.jnt_bodyid[j] == root]
    body = int(model.body_parentid[root])
    while body > 1:  # up to the torso (1)
        for j in range(model.njnt):
            if model.jnt_bodyid[j] == body and here and np.linalg.norm(data.xanchor[j] - here[0]) > LEVER:
                return True
        body = int(model.body_parentid[body])
    return False


def contacts(model: mujoco.MjModel, data: mujoco.MjData, moved: set[int]) -> list[tuple[bool, str]]:
    """Penetrating contacts involving a moved body: (is_chain_contact, "geom1/geom2")."""
    found = []
    lever = _behind_a_lever(model, data, moved)
    for c in data.contact[: data.ncon]:
        if c.dist >= 0.0 or c.exclude != 0:
            continue
        b1, b2 = int(model.geom_bodyid[c.geom1]), int(model.geom_bodyid[c.geom2])
        if (b1 in moved) == (b2 in moved):
            continue
        mover, other = (b1, b2) if b1 in moved else (b2, b1)
        limb = _limb_of(model, other)
        chain = limb == _limb_of(model, mover) or (limb == "torso" and not lever)
        found.append((chain, f"{model.geom(c.geom1).name}/{model.geom(c.geom2).name}"))
    return found


def subtree(model: mujoco.MjModel, body: int) -> set[int]:
    """Ids of ``body`` and every body below it."""
    return {b for b in range(model.nbody) if _is_descendant(model, b, body)}


def _is_descendant(model: mujoco.MjModel, body: int, root: int) -> bool:
    while body > 0:
        if body == root:
            return True
        body = model.body_parentid[body]
    return False


def _neighbours(model: mujoco.MjModel, joint: int) -> list[int]:
    """Hinge joints directly before and after ``joint`` in its chain."""
    body = model.jnt_bodyid[joint]
    result = [j for j in range(1, model.njnt) if model.jnt_bodyid[j] == model.body_parentid[body]]
    result += [j for j in range(1, model.njnt) if model.body_parentid[model.jnt_bodyid[j]] == body]
    return result


def _start_poses(model: mujoco.MjModel, joint: int) -> list[np.ndarray]:
    """Start qpos: zero pose and stand keyframe, each neighbour at its start value and +/-NEIGHBOUR_STEP."""
    zero = model.qpos0.copy()
    stand = model.key("stand").qpos.copy()
    poses = []
    neighbours = _neighbours(model, joint)
    for base in (zero, stand):
        choices = []
        for n in neighbours:
            lo, hi = HUMAN_RANGES[model.joint(n).name]
            start = float(base[model.jnt_qposadr[n]])
            around = (start - NEIGHBOUR_STEP, start, start + NEIGHBOUR_STEP)
            choices.append(sorted({min(max(v, lo), hi) for v in around}))
        for values in itertools.product(*choices):
            q = base.copy()
            for n, v in zip(neighbours, values, strict=True):
                q[model.jnt_qposadr[n]] = v
            poses.append(q)
    return poses


def sweep_joint(model: mujoco.MjModel, data: mujoco.MjData, joint: int, step: float) -> SweepResult:
    """Sweep one hinge joint from every start pose to +/-pi; keep the tightest collision-free interval."""
    adr = model.jnt_qposadr[joint]
    moved = subtree(model, int(model.jnt_bodyid[joint]))
    chain = [-math.inf, math.inf]
    anyc = [-math.inf, math.inf]
    why = ["", ""]
    for q in _start_poses(model, joint):
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        if contacts(model, data, moved):
            continue  # the start itself collides: not a valid start
        start = q[adr]
        for side, sign in ((0, -1.0), (1, 1.0)):
            found_any = False
            for k in range(1, int(math.pi / step) + 1):
                angle = start + sign * k * step
                data.qpos[adr] = angle
                mujoco.mj_forward(model, data)
                hits = contacts(model, data, moved)
                if hits and not found_any:
                    found_any = True
                    if sign * (angle - anyc[side]) < 0:
                        anyc[side] = angle
                chain_hits = [pair for is_chain, pair in hits if is_chain]
                if chain_hits:
                    if sign * (angle - chain[side]) < 0:
                        chain[side] = angle
                        why[side] = chain_hits[0]
                    break
    name = model.joint(joint).name
    return SweepResult(name, chain[0], chain[1], anyc[0], anyc[1], why[0], why[1])


def final_range(result: SweepResult, margin: float) -> tuple[float, float]:
    """min(human-like, collision-free sweep) minus the margin, rounded inwards to 0.01 rad."""
    human_lo, human_hi = HUMAN_RANGES[result.joint]
    lo = max(human_lo, result.chain_lo) + margin
    hi = min(human_hi, result.chain_hi) - margin
    return math.ceil(lo * 100 - 1e-9) / 100, math.floor(hi * 100 + 1e-9) / 100


def _fmt(value: float) -> str:
    return "none" if math.isinf(value) else f"{value:+.2f}"


def main() -> None:
    """Sweep every joint and print a Markdown table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, default=MODEL_XML, help="MJCF of the robot (no floor)")
    parser.add_argument("--step", type=float, default=0.01, help="sweep step [rad]")
    parser.add_argument("--margin", type=float, default=0.05, help="margin taken off each end [rad]")
    args = parser.parse_args()
    model = mujoco.MjModel.from_xml_path(str(args.model))
    data = mujoco.MjData(model)
    print("| joint | human-like | sweep (chain) | first chain contact lo / hi | sweep (any) | final |")
    print("|---|---|---|---|---|---|")
    for j in range(1, model.njnt):
        r = sweep_joint(model, data, j, args.step)
        h = HUMAN_RANGES[r.joint]
        lo, hi = final_range(r, args.margin)
        print(
            f"| {r.joint} | {h[0]:+.2f} .. {h[1]:+.2f} | {_fmt(r.chain_lo)} .. {_fmt(r.chain_hi)} | "
            f"{r.why_lo or '-'} / {r.why_hi or '-'} | {_fmt(r.any_lo)} .. {_fmt(r.any_hi)} | "
            f"{lo:+.2f} .. {hi:+.2f} |"
        )


if __name__ == "__main__":
    main()
