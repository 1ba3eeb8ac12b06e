"""Motion-quality measurements shared by the synthesis tests (not a test module)."""

from __future__ import annotations

import copy
import itertools
import tomllib

import numpy as np

from keyrobot.character.rotations import quat_to_matrix
from keyrobot.planning.balance import margin
from keyrobot.planning.scenario import parse_scenario
from keyrobot.planning.support import support_polygon
from keyrobot.planning.synthesize import Synthesis
from keyrobot.resources import scenario_path

POINTS = ("l_foot", "r_foot", "l_heel", "r_heel", "l_toe", "r_toe", "l_hand", "r_hand", "pelvis")
TRUNK = ("spine_flex", "spine_lat", "spine_rot", "chest_flex", "chest_lat", "chest_rot",
         "neck_flex", "neck_lat", "neck_rot")  # fmt: skip


def frames_of(result: Synthesis):
    m = result.motion
    return result.skeleton.effector_frames(m.joint_positions, m.root_position, m.root_orientation)


def _ref(effector: str) -> str:
    # The contact point that must not slide: the ball for feet (it is the tip-toe pivot).
    return {"l_foot": "l_toe", "r_foot": "r_toe"}.get(effector, effector)


def worst_slide(result: Synthesis) -> float:
    """Largest displacement [m] of a supporting contact point during one uninterrupted support."""
    m, fr = result.motion, frames_of(result)
    worst = 0.0
    for j, eff in enumerate(m.contact_names):
        col = m.contact_targets[:, j]
        p = fr[_ref(eff)].position
        f = 0
        while f < len(col):
            if col[f] < 0:
                f += 1
                continue
            g = f
            while g + 1 < len(col) and col[g + 1] == col[f]:
                g += 1
            worst = max(worst, float(np.max(np.linalg.norm(p[f : g + 1] - p[f], axis=1))))
            f = g + 1
    return worst


def worst_penetration(result: Synthesis) -> float:
    """Deepest [m] any foot, hand or pelvis point goes into the ground or an object."""
    fr = frames_of(result)
    pts = np.concatenate([fr[n].position for n in POINTS])
    return float(np.max(result.scenario.scene.penetration(pts)))


def goal_errors(result: Synthesis) -> tuple[float, float, float]:
    """(worst contact distance [m], pelvis distance [m], pelvis angle [rad]) at the last frame."""
    m, fr = result.motion, frames_of(result)
    goal = result.keyposes[-1]
    dist = 0.0
    for _eff, c in goal.contacts.items():
        dist = max(dist, float(np.linalg.norm(fr[c.ref].position[-1] - c.point)))
    pelvis = float(np.linalg.norm(m.root_position[-1] - goal.root))
    R = quat_to_matrix(m.root_orientation[-1])
    angle = float(np.arccos(np.clip((np.trace(R.T @ goal.R_root) - 1) / 2, -1, 1)))
    heading = np.arctan2(R[1, 0], R[0, 0])
    spec = result.scenario.goals[-1].facing
    angle = max(angle, abs(float(np.angle(np.exp(1j * (heading - spec))))))
    return dist, pelvis, angle


def worst_keypose_balance(result: Synthesis) -> float:
    """Smallest margin [m] of the CoM (recomputed from the motion) inside the support region of each
    quasi-static key-pose (negative = outside)."""
    m, sk = result.motion, result.skeleton
    com = sk.center_of_mass(m.joint_positions, m.root_position, m.root_orientation)
    worst = np.inf
    for kp, f in zip(result.keyposes, result.trajectory.key_frames, strict=True):
        if not kp.quasi_static:
            continue
        # the region of the supports: the support polygon, or with a hand the push-only equilibrium region
        hull = support_polygon([kp.contacts[e] for e in kp.support], sk, kp.lifts)
        worst = min(worst, float(margin(hull, com[f, :2])) if len(hull) else -np.inf)
    return worst


def worst_joint_step(result: Synthesis) -> float:
    """Largest per-frame change [rad] of any joint (inf if anything is not finite)."""
    q = result.motion.joint_positions
    if not np.all(np.isfinite(q)) or not np.all(np.isfinite(result.motion.root_position)):
        return np.inf
    return float(np.max(np.abs(np.diff(q, axis=0))))


def trunk_overshoot(result: Synthesis) -> float:
    """Largest excursion [rad] of a goal-directed (trunk/neck) joint outside its two key values."""
    m, sk = result.motion, result.skeleton
    kf = result.trajectory.key_frames
    worst = 0.0
    for name in TRUNK:
        col = m.joint_positions[:, sk.joint_index(name)]
        for a, b in itertools.pairwise(kf):
            lo, hi = min(col[a], col[b]), max(col[a], col[b])
            seg = col[a : b + 1]
            worst = max(worst, float(np.max(np.maximum(seg - hi, lo - seg))))
    return worst


def load_dict(name: str) -> dict:
    return tomllib.loads(scenario_path(name).read_text())


def variant(name: str, rng: np.random.Generator) -> tuple[dict, str]:
    """A randomised copy of a shipped scenario: height, object size parameter, placement +/-15 cm, +/-20 deg."""
    data = copy.deepcopy(load_dict(name))
    data["character"]["height"] = float(rng.uniform(1.50, 1.90))
    for obj in data.get("objects", []):
        pos = obj.get("position", [0.0, 0.0, 0.0])
        obj["position"] = [
            pos[0] + float(rng.uniform(-0.15, 0.15)),
            pos[1] + float(rng.uniform(-0.15, 0.15)),
            pos[2],
        ]
        obj["yaw_deg"] = obj.get("yaw_deg", 0.0) + float(rng.uniform(-20, 20))
        params = obj.setdefault("params", {})
        if obj["kind"] == "chair":
            params["seat_height"] = float(rng.uniform(0.35, 0.60))
        elif obj["kind"] == "box":
            params["height"] = float(rng.uniform(0.10, 0.40))
        elif obj["kind"] == "ladder":
            params["rung_spacing"] = float(rng.uniform(0.25, 0.35))
    text = f"{name} h={data['character']['height']:.2f} " + " ".join(
        f"{o['kind']}@({o['position'][0]:+.2f},{o['position'][1]:+.2f},{o['yaw_deg']:+.0f}deg) {o.get('params')}"
        for o in data.get("objects", [])
    )
    return data, text


def parse_variant(data: dict, label: str):
    return parse_scenario(data, label, label)
