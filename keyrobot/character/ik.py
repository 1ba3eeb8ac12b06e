"""Analytic limb inverse kinematics, vectorised over frames.

* :func:`knee_angle` - the hinge angle from three lengths in a plane (law of cosines), the
  rule of the source's Appendix B ("finding the knee angle using three lengths in the
  plane").
* :func:`leg_ik_pose` - a 6-DOF leg (hip 3, knee 1, ankle 2) reaching a full foot pose
  (ankle position and foot rotation); closed form (the classic decomposition used for
  humanoid legs, e.g. Kajita et al., *Introduction to Humanoid Robotics*, 2014, sec. 2.5).
* :func:`planar_limb_ik` - a 2-segment limb reaching a point with the bend plane chosen by
  a pole direction (knee forward for a swing leg, elbow backward for an arm); the distal
  joints (ankle/toe, wrist) stay neutral.

All positions in world [m], rotations (T, 3, 3) segment-to-world; angles [rad] in the
axis convention of :mod:`keyrobot.character.skeleton`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from keyrobot.character.rotations import matrix_to_euler
from keyrobot.vectors import cross


class LimbSolution(NamedTuple):
    """Angles (T, n) [rad] of one limb and the reach excess (T,) [m] (> 0: target out of reach, clipped).

    ``planar_limb_ik`` also gives the proximal segment's world rotation (T,3,3) and the middle
    joint's position (T,3) (elbow or knee), which callers may reuse.
    """

    angles: np.ndarray
    excess: np.ndarray
    R_proximal: np.ndarray | None = None
    p_middle: np.ndarray | None = None


def _norm(v: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("...i,...i->...", v, v))


def _columns(*parts: np.ndarray) -> np.ndarray:
    """``np.stack(parts, axis=-1)`` without its argument checks (a few microseconds a call, called often)."""
    return np.concatenate([part[..., None] for part in parts], axis=-1)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.sum(a * b, -1, keepdims=True)`` (the same reduction, without the wrapper)."""
    return np.add.reduce(a * b, -1, keepdims=True)


def _clip(x, lo, hi):
    return np.minimum(np.maximum(x, lo), hi)


def knee_angle(thigh: float, shank: float, distance: np.ndarray | float) -> np.ndarray:
    """Hinge flexion [rad] (0 = straight) of a two-segment limb whose ends are ``distance`` apart.

    Law of cosines in the limb plane: the interior angle g satisfies
    ``d^2 = a^2 + b^2 - 2ab cos(g)``, the flexion is ``pi - g``. Distances outside
    ``[|a-b|, a+b]`` are clipped to that interval.
    """
    a, b = float(thigh), float(shank)
    d = _clip(np.asarray(distance, float), abs(a - b), a + b)
    cos_g = _clip((a * a + b * b - d * d) / (2 * a * b), -1.0, 1.0)
    return np.pi - np.arccos(cos_g)


_DOWN = np.array([0.0, 0.0, -1.0])


def _unit(v: np.ndarray, fallback: np.ndarray | None = None, norm: np.ndarray | None = None) -> np.ndarray:
    """v / |v| (a zero vector stays zero, or becomes ``fallback``); ``norm``: |v| when the caller has it."""
    n = (_norm(v) if norm is None else norm)[..., None]
    out = v / np.where(n < 1e-12, 1.0, n)
    if fallback is not None:
        out = np.where(n < 1e-9, fallback, out)
    return out


def proximal_angles(R_relative: np.ndarray, sequence: str = "yxz") -> np.ndarray:
    """(T, 3) flexion (y), abduction (x) and axial rotation (z) of a ball joint whose rotation
    ``R_relative`` (T,3,3) composes its axes in ``sequence`` from the parent outward (a human's hip and
    shoulder: ``"yxz"``; the OP3's hip: yaw, roll, pitch, ``"zxy"``)."""
    angles = matrix_to_euler(R_relative, sequence)
    if sequence == "yxz":
        return angles
    return angles[..., [sequence.index(axis) for axis in "yxz"]]


def leg_ik_pose(
    R_pelvis: np.ndarray,
    p_hip: np.ndarray,
    p_ankle: np.ndarray,
    R_foot: np.ndarray,
    thigh: float,
    shank: float,
    hip_sequence: str = "yxz",
) -> LimbSolution:
    """Leg angles reaching an ankle position with a foot rotation.

    R_pelvis (T,3,3); p_hip (T,3) hip joint centre; p_ankle (T,3); R_foot (T,3,3); ``hip_sequence``: the
    hip's composition order (:func:`proximal_angles`). Returns angles (T, 6): hip_flex, hip_abd, hip_rot,
    knee, ank_flex, ank_inv (the ankle composes yx).
    """
    a, b = float(thigh), float(shank)
    r = (p_hip - p_ankle)[:, None, :] @ R_foot  # hip seen from the foot frame, (T,1,3)
    r = r[:, 0]
    d_raw = _norm(r)
    d = _clip(d_raw, abs(a - b) + 1e-9, (a + b) * (1 - 1e-12))
    r = r * (d / np.maximum(d_raw, 1e-12))[:, None]
    cos_g = _clip((a * a + b * b - d * d) / (2 * a * b), -1.0, 1.0)  # knee_angle's interior angle
    k = np.pi - np.arccos(cos_g)
    inv = np.arctan2(r[:, 1], r[:, 2])
    flex = np.arctan2(-a * np.sqrt(1.0 - cos_g * cos_g), b - a * cos_g) - np.arctan2(r[:, 0], np.hypot(r[:, 1], r[:, 2]))
    # R_thigh = R_foot R_x(-inv) R_y(-(flex + k)) (= R_shank R_y(-k), R_shank = R_foot R_x(-inv) R_y(-flex))
    R_thigh = R_foot @ _rot_xy(-inv, -(flex + k))
    hip = proximal_angles(np.swapaxes(R_pelvis, -1, -2) @ R_thigh, hip_sequence)
    angles = np.concatenate([hip, k[:, None], flex[:, None], inv[:, None]], axis=1)
    return LimbSolution(angles, np.maximum(d_raw - (a + b), 0.0))


def _rot_xy(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``rot_x(x) @ rot_y(y)`` (T,) -> (T,3,3), written out (one array, not two and a product)."""
    cx, sx, cy, sy = np.cos(x), np.sin(x), np.cos(y), np.sin(y)
    out = np.empty((len(x), 3, 3))
    out[:, 0, 0], out[:, 0, 1], out[:, 0, 2] = cy, 0.0, sy
    out[:, 1, 0], out[:, 1, 1], out[:, 1, 2] = sx * sy, cx, -sx * cy
    out[:, 2, 0], out[:, 2, 1], out[:, 2, 2] = -cx * sy, sx, cx * cy
    return out


def planar_limb_ik(
    R_parent: np.ndarray,
    p_base: np.ndarray,
    p_target: np.ndarray,
    proximal: float,
    distal: float,
    pole: np.ndarray,
    bend: float,
    sequence: str = "yxz",
) -> LimbSolution:
    """Two-segment limb (segments along -z at rest) reaching ``p_target`` in the plane of ``pole``.

    R_parent (T,3,3): frame the proximal joint's Euler angles are relative to (pelvis for a
    leg, thorax for an arm); p_base (T,3) the proximal joint; p_target (T,3) the end of the
    distal segment; pole (T,3) world direction the middle joint is pushed toward;
    bend = +1 for a knee (hinge angle >= 0), -1 for an elbow (hinge angle <= 0).
    Returns angles (T, 4): proximal flex, abd, rot (composed in ``sequence``, :func:`proximal_angles`)
    and the hinge angle.
    """
    a, b = float(proximal), float(distal)
    dvec = p_target - p_base
    d_raw = _norm(dvec)
    d = _clip(d_raw, abs(a - b) + 1e-6, (a + b) * (1 - 1e-9))
    n = _unit(dvec, _DOWN, d_raw)
    pole_perp = _unit(pole - _dot(pole, n) * n)
    cos_s = _clip((a * a + d * d - b * b) / (2 * a * d), -1.0, 1.0)[:, None]
    sin_s = np.sqrt(1 - cos_s**2)
    # The proximal segment's frame in the bend plane (n, pole_perp): z from the middle joint back to the base,
    # x perpendicular to it on the side opposite ``bend`` (the distal segment's direction projected off z).
    z_p = -(cos_s * n + sin_s * pole_perp)
    x_p = bend * (cos_s * pole_perp - sin_s * n)
    p_mid = p_base - a * z_p
    R_prox = np.concatenate([x_p[:, :, None], cross(z_p, x_p)[:, :, None], z_p[:, :, None]], axis=2)
    angles = proximal_angles(np.swapaxes(R_parent, -1, -2) @ R_prox, sequence)
    hinge = bend * knee_angle(a, b, d)
    return LimbSolution(
        np.concatenate([angles, hinge[:, None]], axis=1), np.maximum(d_raw - (a + b), 0.0), R_prox, p_mid
    )
