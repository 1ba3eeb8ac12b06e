"""Interpolation of the key-poses at a fixed rate, then the contact correction.

1. Every joint independently through its key values with PCHIP (shape-preserving: no
   overshoot, monotone wherever the key values are); the root position likewise; the root
   orientation by slerp between consecutive key orientations, with the progress between
   them taken from a PCHIP of the key index (C1 and monotone in time).
2. Correction (vectorised per limb): while a contact supports, its limb is re-solved at
   every frame so the contact stays fixed in the world: a foot's ball and heading are held
   and its heel lift follows a PCHIP of the key lifts (6-DOF leg IK); a palm is held (arm
   IK, same elbow pole rule as the key-poses); a seated pelvis rolls about its seat point.
   A swinging foot or hand follows its Appendix B Bezier (ankle or palm) with the curve
   parameter a monotone cubic Hermite through (prep 0, transit s_ext, touchdown 1); the
   swinging foot's rotation slerps prep -> transit -> touchdown (the key-poses' own foot
   rotations), starting after 15 % of the first half and complete 30 % before touchdown, so
   the foot lifts off and lands level; in the air its ankle angles stay within their ranges.
   A swinging palm beyond a comfortable reach is pulled in smoothly. Free arms keep the
   joint interpolation. A DOF the body lacks (a robot's toes) stays at zero. At key-poses
   every correction reproduces the key pose exactly, so the result stays continuous.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import PchipInterpolator

from keyrobot.character.ik import leg_ik_pose, planar_limb_ik
from keyrobot.character.rotations import (
    euler_to_matrix,
    matrix_to_quat,
    quat_slerp,
    quat_to_matrix,
    rot_zy,
    slerp_matrix,
)
from keyrobot.character.skeleton import Skeleton
from keyrobot.planning.keyposes import KeyPose, PoseBuilder
from keyrobot.planning.posture import ARM_COMFORT, default_pole, hip_offsets
from keyrobot.planning.rules import bezier

CONTACT_ORDER = ("l_foot", "r_foot", "l_hand", "r_hand", "pelvis")


@dataclass
class Trajectory:
    """The sampled motion. times (T,) [s]; q (T,J) [rad]; root (T,3) [m]; quat (T,4) w-first;
    contact_targets (T,C) index into target_names or -1; key_frames (K,) frame of each key-pose."""

    times: np.ndarray
    q: np.ndarray
    root: np.ndarray
    quat: np.ndarray
    contact_names: tuple[str, ...]
    target_names: tuple[str, ...]
    contact_targets: np.ndarray
    key_frames: np.ndarray
    lean: np.ndarray


def _intervals(keyposes: list[KeyPose], key_frames: np.ndarray, effector: str):
    """(first frame, last frame, contact) of every key interval where ``effector`` supports throughout."""
    out = []
    same: dict[tuple[int, int], bool] = {}  # consecutive key-poses mostly share their Contact objects
    for k in range(len(keyposes) - 1):
        a, b = keyposes[k].contacts.get(effector), keyposes[k + 1].contacts.get(effector)
        if a is None:
            continue
        key = (id(a), id(b))
        if key not in same:
            same[key] = a.same_as(b)
        if same[key]:
            out.append((int(key_frames[k]), int(key_frames[k + 1]), a))
    return out


def _swings(keyposes: list[KeyPose], key_frames: np.ndarray, effector: str):
    """(prep frame, transit frame, touchdown frame, curve, s_ext) of every swing of ``effector``."""
    out = []
    for k in range(1, len(keyposes) - 1):
        kp = keyposes[k]
        if kp.name == "transit" and kp.effector == effector and kp.curve is not None:
            out.append(
                (int(key_frames[k - 1]), int(key_frames[k]), int(key_frames[k + 1]), kp.curve, kp.s_ext)
            )
    return out


def _unwrap_columns(q: np.ndarray) -> np.ndarray:
    """``np.unwrap(q, axis=0)``, run only on the columns that step by pi or more somewhere (unwrap leaves the
    others as they are, and over thousands of frames its passes over every column are most of its cost)."""
    jumps = ~(np.abs(np.diff(q, axis=0)).max(axis=0, initial=0.0) < np.pi)  # (NaN steps count: unwrap spreads them)
    if not jumps.any():
        return q
    out = q.copy()
    out[:, jumps] = np.unwrap(q[:, jumps], axis=0)
    return out


def swing_parameter(t_key: np.ndarray, s_ext: float, t: np.ndarray) -> np.ndarray:
    """Curve parameter s(t) through (t0, 0), (t1, s_ext), (t2, 1): monotone cubic Hermite, zero speed at
    both ends (the swing starts and lands softly), harmonic-mean slope at the transit."""
    t0, t1, t2 = (float(v) for v in t_key)
    m1, m2 = s_ext / max(t1 - t0, 1e-9), (1 - s_ext) / max(t2 - t1, 1e-9)
    mid = 0.0 if m1 * m2 <= 0 else 2 * m1 * m2 / (m1 + m2)
    return np.clip(_hermite([t0, t1, t2], [0.0, s_ext, 1.0], [0.0, mid, 0.0], t), 0.0, 1.0)


def _hermite(x: list[float], y: list[float], dydx: list[float], t: np.ndarray) -> np.ndarray:
    """``scipy.interpolate.CubicHermiteSpline(x, y, dydx)(t)`` with its coefficients and its sum of powers
    (extrapolating past the ends), without its construction (~0.5 ms, asked once per swing)."""
    x, y, dydx = (np.asarray(v, float) for v in (x, y, dydx))
    dx = np.diff(x)
    if not np.all(dx > 0):
        raise ValueError("`x` must be strictly increasing sequence.")
    slope = np.diff(y) / dx
    tt = (dydx[:-1] + dydx[1:] - 2 * slope) / dx
    c3, c2, c1, c0 = tt / dx, (slope - dydx[:-1]) / dx - tt, dydx[:-1], y[:-1]  # of s^3, s^2, s, 1
    k = np.clip(np.searchsorted(x, t, side="right") - 1, 0, len(dx) - 1)
    s = np.asarray(t, float) - x[k]
    s2 = s * s
    return c0[k] + c1[k] * s + c2[k] * s2 + c3[k] * (s2 * s)


def trunk_frames(skeleton: Skeleton, q: np.ndarray, root: np.ndarray, R_root: np.ndarray):
    """Thorax rotation (T,3,3) and shoulder centres {side: (T,3)}: the part of the FK the arms need."""
    R, p = R_root, root
    for name in ("abdomen", "thorax"):
        seg = skeleton.segments[skeleton.segment_index(name)]
        p = p + R @ seg.offset
        R = R @ euler_to_matrix(q[:, skeleton.dof_slice(name)], seg.order)
    shoulders = {side: p + R @ skeleton.segments[skeleton.segment_index(f"{side}_upperarm")].offset for side in "lr"}
    return R, shoulders


def rotation_progress(t: np.ndarray, t0: float, t1: float, lag: float, lead: float) -> np.ndarray:
    """Smoothstep progress of the swing foot's rotation over [t0, t1]: it starts after ``lag`` and is
    complete ``lead`` (fractions of the interval) before t1, so the foot lifts off and lands level."""
    tau = (t - t0) / max(t1 - t0, 1e-9)
    x = np.clip((tau - lag) / max(1.0 - lag - lead, 1e-9), 0.0, 1.0)
    return x * x * (3 - 2 * x)


class _Held:
    """The frames of some support intervals, and a per-frame view of their contacts."""

    def __init__(self, intervals) -> None:
        self.contacts = [c for _, _, c in intervals]
        self.counts = [f1 - f0 + 1 for f0, f1, _ in intervals]
        ranges = [np.arange(f0, f1 + 1) for f0, f1, _ in intervals]
        self.frames = np.concatenate(ranges) if ranges else np.zeros(0, int)

    def per_frame(self, values: list) -> np.ndarray:
        """One row per frame from one value per interval (the same rows as stacking it frame by frame)."""
        return np.repeat(np.stack(values), self.counts, axis=0)


def interpolate(keyposes: list[KeyPose], builder: PoseBuilder, fps: float,
                target_names: tuple[str, ...]) -> Trajectory:  # fmt: skip
    """Sample the key-poses at ``fps`` and apply the contact correction (module docstring)."""
    skeleton: Skeleton = builder.skeleton
    d = skeleton.dims
    t_k = np.array([kp.time for kp in keyposes])
    key_frames = np.round(t_k * fps).astype(int)
    n = int(key_frames[-1]) + 1
    times = np.arange(n) / fps
    Qk = np.unwrap(np.stack([kp.q for kp in keyposes]), axis=0)
    # One PCHIP for every channel (joints, root, lean, key index, heel lifts): each column is
    # interpolated independently, a single call keeps it fast.
    J = Qk.shape[1]
    lifts_k = np.array([[kp.lifts.get(f"{side}_foot", 0.0) for side in "lr"] for kp in keyposes])
    channels = np.column_stack([Qk, np.stack([kp.root for kp in keyposes]), [kp.lean for kp in keyposes],
                                np.arange(len(t_k), dtype=float), lifts_k])  # fmt: skip
    sampled = PchipInterpolator(t_k, channels, axis=0)(times)
    q = sampled[:, :J].copy()
    root = sampled[:, J : J + 3].copy()
    lean = sampled[:, J + 3]
    u = sampled[:, J + 4]
    lift_t = {"l": sampled[:, J + 5], "r": sampled[:, J + 6]}
    quat_k = matrix_to_quat(np.stack([kp.R_root for kp in keyposes]), orthonormal=True)
    for k in range(1, len(quat_k)):
        if np.dot(quat_k[k], quat_k[k - 1]) < 0:
            quat_k[k] = -quat_k[k]
    seg = np.clip(np.floor(u).astype(int), 0, len(t_k) - 2)
    quat = quat_slerp(quat_k[seg], quat_k[seg + 1], np.clip(u - seg, 0.0, 1.0))
    R_root = quat_to_matrix(quat)

    intervals = {eff: _intervals(keyposes, key_frames, eff) for eff in CONTACT_ORDER}
    # Seated pelvis: roll about the seat point.
    held = _Held(intervals["pelvis"])
    if len(held.frames):
        seat = skeleton.effector_point("pelvis")[1]
        pts = held.per_frame([c.point for c in held.contacts])
        root[held.frames] = pts - R_root[held.frames] @ seat

    # Legs.
    offs = hip_offsets(skeleton, R_root)
    tf_k = skeleton.forward_kinematics(
        Qk, np.stack([kp.root for kp in keyposes]), np.stack([kp.R_root for kp in keyposes])
    )
    Rk_foot = {side: tf_k.rotations[:, skeleton.segment_index(f"{side}_foot")] for side in "lr"}
    for side in "lr":
        eff = f"{side}_foot"
        a = skeleton.joint_index(f"{side}_hip_flex")
        lifts = lift_t[side]
        held = _Held(intervals[eff])
        frames = held.frames
        if len(frames):
            balls = held.per_frame([c.ball for c in held.contacts])
            yaws = held.per_frame([c.yaw for c in held.contacts])
            lift = np.maximum(lifts[frames], 0.0)
            R_foot = rot_zy(yaws, lift)
            ankle = balls - R_foot @ np.array([d.ball_front, 0.0, -d.ankle_height])
            sol = leg_ik_pose(
                R_root[frames], root[frames] + offs[side][frames], ankle, R_foot, d.thigh, d.shank, skeleton.hip_sequence
            )
            q[frames, a : a + 6] = sol.angles
            toe = skeleton.joint_index(f"{side}_toe")
            q[frames, toe] = 0.0 if skeleton.fixed[toe] else -lift
        for f0, f1, f2, P, s_ext in _swings(keyposes, key_frames, eff):
            fr = np.arange(f0, f2 + 1)
            s = swing_parameter(times[[f0, f1, f2]], s_ext, times[fr])
            # Foot rotation: slerp prep -> transit -> touchdown (the key-poses' own foot rotations).
            kidx = [int(np.searchsorted(key_frames, f)) for f in (f0, f1, f2)]
            Rk = np.stack([Rk_foot[side][i] for i in kidx])
            first = fr <= f1
            u = np.where(first, rotation_progress(times[fr], times[f0], times[f1], lag=0.15, lead=0.0),
                         rotation_progress(times[fr], times[f1], times[f2], lag=0.0, lead=0.3))  # fmt: skip
            R_foot = np.empty((len(fr), 3, 3))  # each half slerps between its own key rotations only
            for half, (R0, R1) in ((first, Rk[:2]), (~first, Rk[1:])):
                if half.any():
                    R_foot[half] = slerp_matrix(R0, R1, u[half])
            sol = leg_ik_pose(R_root[fr], root[fr] + offs[side][fr], bezier(P, s), R_foot, d.thigh, d.shank,
                              skeleton.hip_sequence)  # fmt: skip
            q[fr, a : a + 6] = sol.angles
            # In the air the ankle angles do not move the ankle: keep them within the joint limits
            # (or within the swing's end values, so the ends stay continuous).
            for j in (a + 4, a + 5):
                lo = min(skeleton.lower[j], q[f0, j], q[f2, j])
                hi = max(skeleton.upper[j], q[f0, j], q[f2, j])
                q[fr, j] = np.minimum(np.maximum(q[fr, j], lo), hi)

    # Arms (need the thorax frame of the interpolated trunk).
    R_thorax, shoulders = trunk_frames(skeleton, q, root, R_root)
    for side in "lr":
        eff = f"{side}_hand"
        a = skeleton.joint_index(f"{side}_sho_flex")
        shoulder = shoulders[side]
        palms = np.full((n, 3), np.nan)
        holds = _Held(intervals[eff])
        if len(holds.frames):
            palms[holds.frames] = holds.per_frame([c.point for c in holds.contacts])
        for f0, f1, f2, P, s_ext in _swings(keyposes, key_frames, eff):
            fr = np.arange(f0, f2 + 1)
            palms[fr] = bezier(P, swing_parameter(times[[f0, f1, f2]], s_ext, times[fr]))
        held = ~np.isnan(palms[:, 0])
        arm = d.upper_arm + d.forearm + d.palm
        for f0, _, f2, _, _ in _swings(keyposes, key_frames, eff):
            # A swinging palm beyond a comfortable reach is pulled in smoothly (the ends are kept).
            fr = np.arange(f0, f2 + 1)
            v = palms[fr] - shoulder[fr]
            dist = np.linalg.norm(v, axis=1)
            d0 = max(ARM_COMFORT * arm, dist[0], dist[-1])
            d1 = max(0.995 * arm, d0 + 1e-6)
            soft = np.where(dist > d0, d0 + (d1 - d0) * np.tanh((dist - d0) / (d1 - d0)), dist)
            palms[fr] = shoulder[fr] + v * (soft / np.maximum(dist, 1e-12))[:, None]
        if held.any():
            pole = default_pole(R_root[held], side, lean[held])
            sol = planar_limb_ik(R_thorax[held], shoulder[held], palms[held], d.upper_arm, d.forearm + d.palm, pole,
                                 -1.0)  # fmt: skip
            q[held, a : a + 4] = sol.angles
            q[held, a + 4 : a + 6] = 0.0

    q = _unwrap_columns(q)  # analytic IK answers in (-pi, pi]: keep every joint continuous
    q[:, skeleton.fixed] = 0.0  # the DOFs the body lacks stay at zero

    # Contact table.
    names = tuple(e for e in CONTACT_ORDER if any(e in kp.contacts for kp in keyposes))
    table = np.full((n, len(names)), -1, np.int32)
    index = {t: i for i, t in enumerate(target_names)}
    for j, eff in enumerate(names):
        for f0, f1, c in intervals[eff]:
            table[f0 : f1 + 1, j] = index[c.target]
        for k, kp in enumerate(keyposes):
            if eff in kp.contacts:
                table[key_frames[k], j] = index[kp.contacts[eff].target]
    return Trajectory(times, q, root, quat, names, tuple(target_names), table, key_frames, lean)
