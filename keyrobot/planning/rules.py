"""The two rules the source fixes exactly: Appendix A (pelvis height) and Appendix B (swing foot).

Appendix A. ``y_bar = max(previous key-pose height, goal height)``; the pelvis height is
``min(y_bar, y_LF, y_RF)`` where ``y_*F`` is the highest pelvis the foot allows: from the
heel (foot flat) for a support foot, from the toe (tip-toe pose) for the swing foot at
contact engagement; in a transit key-pose only the support foot counts. We compute
``y_*F`` exactly from the geometry: the ankle is placed by the contact (heel flat or
tip-toe about the ball), the hip joint's horizontal position is fixed by the pelvis's 2D
position and orientation, and the hip may be at most ``reach`` (= ``leg_reach`` x
(thigh + shank)) from the ankle, so ``y = z_ankle + sqrt(reach^2 - d_xy^2) - dz_hip`` with
``dz_hip`` the hip centre's height above the pelvis root.

Appendix B. Cubic Bezier ``P0 = p_foot_prep``, ``P3 = p_foot_td``, ``P1 = P0 + v0``,
``P2 = P3 + v1`` with ``v0 = alpha (p_hip_prep - p_foot_prep)`` and
``v1 = beta (p_hip_td - p_foot_td) + alpha (p_foot_prep - p_foot_td)``; beta inversely
proportional to the step length, clipped into (0, 1); the transit foot point is the curve's
extreme point (the highest point); its rotation is ``Slerp(R_prep, R_td; t_sw)`` with
``t_sw = l_ext / L_arc`` (arc lengths).
"""

from __future__ import annotations

import numpy as np

from keyrobot.character.rotations import rot_zy

# 16-point Gauss-Legendre nodes on [0, 1] for arc lengths.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(16)
_GL_X = 0.5 * (_GL_X + 1.0)
_GL_W = 0.5 * _GL_W


# ---------------------------------------------------------------- Appendix A
def ankle_from_ball(ball: np.ndarray, yaw: np.ndarray | float, lift: np.ndarray | float,
                    ball_front: float, ankle_height: float) -> np.ndarray:  # fmt: skip
    """Ankle position (..., 3) [m] of a foot whose ball is at ``ball`` (..., 3), heading ``yaw``
    [rad], heel lifted by ``lift`` [rad] about the ball (0 = flat, > 0 = tip-toe)."""
    R = rot_zy(yaw, lift)
    return np.asarray(ball, float) - R @ np.array([ball_front, 0.0, -ankle_height])


def max_pelvis_height(
    root_xy: np.ndarray, hip_offset: np.ndarray, ankle: np.ndarray, reach: float
) -> np.ndarray:
    """Highest pelvis root height [m] with the hip within ``reach`` [m] of ``ankle``.

    root_xy (..., 2) pelvis root position; hip_offset (..., 3) the hip centre relative to the
    root in world axes (``R_pelvis @ offset``); ankle (..., 3). Returns ``-inf`` where the hip
    cannot reach the ankle at any height.
    """
    hip_xy = np.asarray(root_xy, float) + np.asarray(hip_offset, float)[..., :2]
    d2 = np.sum((hip_xy - np.asarray(ankle, float)[..., :2]) ** 2, axis=-1)
    room = reach * reach - d2
    z = (
        np.asarray(ankle, float)[..., 2]
        + np.sqrt(np.maximum(room, 0.0))
        - np.asarray(hip_offset, float)[..., 2]
    )
    return np.where(room >= 0, z, -np.inf)


def pelvis_height(previous: float, goal: float, foot_limits: list[np.ndarray] | list[float]) -> np.ndarray:
    """Appendix A: ``min(max(previous, goal), *foot_limits)`` [m] (foot limits may be arrays)."""
    y_bar = max(float(previous), float(goal))
    out = np.asarray(y_bar, float)
    for lim in foot_limits:
        out = np.minimum(out, lim)
    return out


# ---------------------------------------------------------------- Appendix B
def beta_for_step(step_length: float, gain: float, lo: float, hi: float) -> float:
    """beta = gain / step length [m], clipped into [lo, hi] (inverse proportionality of Appendix B)."""
    if step_length <= 1e-9:
        return hi
    return float(np.clip(gain / step_length, lo, hi))


def swing_tangents(
    foot_prep, hip_prep, foot_td, hip_td, alpha: float, beta: float
) -> tuple[np.ndarray, np.ndarray]:
    """Appendix B eq. (9): the end tangents (v0, v1), each (3,) [m]."""
    foot_prep, hip_prep = np.asarray(foot_prep, float), np.asarray(hip_prep, float)
    foot_td, hip_td = np.asarray(foot_td, float), np.asarray(hip_td, float)
    v0 = alpha * (hip_prep - foot_prep)
    v1 = beta * (hip_td - foot_td) + alpha * (foot_prep - foot_td)
    return v0, v1


def bezier_control(foot_prep, foot_td, v0, v1) -> np.ndarray:
    """Control points (4, 3): P0 = foot_prep, P1 = P0 + v0, P2 = P3 + v1, P3 = foot_td."""
    p0, p3 = np.asarray(foot_prep, float), np.asarray(foot_td, float)
    return np.stack([p0, p0 + np.asarray(v0), p3 + np.asarray(v1), p3])


def bezier(P: np.ndarray, s: np.ndarray | float) -> np.ndarray:
    """Points (..., 3) of the cubic Bezier with control points P (4, 3) at parameters s (...)."""
    s = np.asarray(s, float)[..., None]
    u = 1.0 - s
    return u**3 * P[0] + 3 * u * u * s * P[1] + 3 * u * s * s * P[2] + s**3 * P[3]


def bezier_derivative(P: np.ndarray, s: np.ndarray | float) -> np.ndarray:
    """dB/ds (..., 3) at s (...)."""
    s = np.asarray(s, float)[..., None]
    u = 1.0 - s
    return 3 * (u * u * (P[1] - P[0]) + 2 * u * s * (P[2] - P[1]) + s * s * (P[3] - P[2]))


def _real_roots(a2: float, a1: float, a0: float) -> list[float]:
    """The non-zero real roots of ``a2 s^2 + a1 s + a0`` that ``np.roots`` reports (a complex pair counts when its
    imaginary part is below 1e-12), in closed form: np.roots takes the eigenvalues of the companion matrix, about
    0.3 ms a call."""
    a2, a1, a0 = float(a2), float(a1), float(a0)
    if a2 != 0.0 and a0 != 0.0:
        disc = a1 * a1 - 4.0 * a2 * a0
        if abs(disc) <= 1e-6 * max(a1 * a1, 4.0 * abs(a2 * a0)):  # (nearly) a double root: real or a complex pair
            return [float(r.real) for r in np.roots([a2, a1, a0]) if abs(r.imag) < 1e-12]  # is np.roots's call
        if disc < 0.0:
            return []
        half = -0.5 * (a1 + np.copysign(np.sqrt(disc), a1))  # no cancellation between a1 and the root
        return [half / a2, a0 / half]
    if a2 != 0.0:  # a0 == 0: the roots -a1/a2 and 0
        return [-a1 / a2] if a1 != 0.0 else []
    return [-a0 / a1] if a1 != 0.0 and a0 != 0.0 else []


def bezier_extreme(P: np.ndarray) -> float:
    """Parameter s* of the extreme point: the highest point (max z) of the curve.

    If z is monotone along the curve (no interior maximum), the point farthest from the
    chord P0-P3 is used instead (our fallback; the source does not say).
    """
    z = P[:, 2]
    # dz/ds = 3[(a) u^2 + 2 (b) u s + (c) s^2] with a = z1-z0, b = z2-z1, c = z3-z2.
    a, b, c = z[1] - z[0], z[2] - z[1], z[3] - z[2]
    # In powers of s: (a - 2b + c) s^2 + 2(b - a) s + a
    roots = _real_roots(a - 2 * b + c, 2 * (b - a), a) if abs(a - 2 * b + c) + abs(b - a) > 1e-15 else []
    cands = [r for r in roots if 1e-9 < r < 1 - 1e-9]
    best, best_z = None, -np.inf
    for s in cands:
        zs = float(bezier(P, s)[2])
        # a maximum, strictly above both ends
        if zs > max(z[0], z[3]) + 1e-12 and zs > best_z:
            best, best_z = s, zs
    if best is not None:
        return best
    ss = np.linspace(0.0, 1.0, 201)
    pts = bezier(P, ss)
    chord = P[3] - P[0]
    n = np.linalg.norm(chord)
    if n < 1e-12:
        return 0.5
    rel = pts - P[0]
    dist = np.linalg.norm(rel - np.outer(rel @ chord / n**2, chord), axis=1)
    return float(ss[int(np.argmax(dist))])


def arc_length(P: np.ndarray, s_end: float = 1.0) -> float:
    """Arc length [m] of the Bezier from s = 0 to ``s_end`` (16-point Gauss-Legendre)."""
    s = _GL_X * s_end
    speed = np.linalg.norm(bezier_derivative(P, s), axis=-1)
    return float(np.sum(_GL_W * speed) * s_end)


def swing_ratio(P: np.ndarray, s_ext: float) -> float:
    """t_sw = l_ext / L_arc, the arc-length ratio at the extreme point."""
    total = arc_length(P, 1.0)
    return 0.0 if total < 1e-12 else arc_length(P, s_ext) / total


def arc_parameter(P: np.ndarray, fraction: np.ndarray) -> np.ndarray:
    """Curve parameters s (N,) at the given arc-length fractions (N,) in [0, 1] (table lookup)."""
    ss = np.linspace(0.0, 1.0, 257)
    pts = bezier(P, ss)
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    if cum[-1] < 1e-12:
        return np.asarray(fraction, float)
    return np.interp(np.asarray(fraction, float) * cum[-1], cum, ss)
