"""Rotation helpers, vectorised over leading axes (numpy only).

Conventions (docs/interfaces.md): right-handed frames, quaternions unit and
**w-first** ``(w, x, y, z)``. Every function accepts arrays with any number of
leading axes (``...``) and never loops over them in Python.

Euler orders are *intrinsic* strings over ``"xyz"``: ``"yxz"`` means
``R = R_y(a) @ R_x(b) @ R_z(c)`` (first about the parent's y, then about the
new x, then about the new z). This is also how BVH reads its channel lists.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.spatial.transform import Rotation

_AXIS = {"x": 0, "y": 1, "z": 2}


def axis_rotation(angle: np.ndarray | float, axis: int) -> np.ndarray:
    """Rotation matrices about a principal axis (0 = x, 1 = y, 2 = z).

    angle: (...) [rad] -> (..., 3, 3).
    """
    a = np.asarray(angle, dtype=float)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros((*a.shape, 3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    out[..., axis, axis] = 1.0
    out[..., i, i] = c
    out[..., j, j] = c
    out[..., i, j] = -s
    out[..., j, i] = s
    return out


def rot_x(angle: np.ndarray | float) -> np.ndarray:
    """Rotation about x; angle (...) [rad] -> (..., 3, 3)."""
    return axis_rotation(angle, 0)


def rot_y(angle: np.ndarray | float) -> np.ndarray:
    """Rotation about y; angle (...) [rad] -> (..., 3, 3)."""
    return axis_rotation(angle, 1)


def rot_z(angle: np.ndarray | float) -> np.ndarray:
    """Rotation about z; angle (...) [rad] -> (..., 3, 3)."""
    return axis_rotation(angle, 2)


def rot_zy(yaw: np.ndarray | float, pitch: np.ndarray | float) -> np.ndarray:
    """``rot_z(yaw) @ rot_y(pitch)`` written out (a heading, then a pitch: a pelvis, a planted foot); yaw and
    pitch (...) broadcast [rad] -> (..., 3, 3). The same entries as the product, in a third of the calls."""
    yaw, pitch = np.asarray(yaw, dtype=float), np.asarray(pitch, dtype=float)
    cz, sz, cy, sy = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    out = np.empty((*np.broadcast_shapes(yaw.shape, pitch.shape), 3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 0, 2] = cz * cy, -sz, cz * sy
    out[..., 1, 0], out[..., 1, 1], out[..., 1, 2] = sz * cy, cz, sz * sy
    out[..., 2, 0], out[..., 2, 1], out[..., 2, 2] = -sy, 0.0, cy
    return out


def euler_to_matrix(angles: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic Euler angles to matrices; angles (..., len(order)) [rad] -> (..., 3, 3)."""
    angles = np.asarray(angles, dtype=float)
    if not order:
        return np.broadcast_to(np.eye(3), (*angles.shape[:-1], 3, 3)).copy()
    out = axis_rotation(angles[..., 0], _AXIS[order[0]])  # (the identity's product with it, exactly)
    for k, name in enumerate(order[1:], start=1):
        out = out @ axis_rotation(angles[..., k], _AXIS[name])
    return out


@functools.cache
def _euler_axes(order: str) -> tuple[int, int, int, float]:
    """(i, j, k, sign) of an intrinsic Euler order: its axes completed to three, and +1 for a cyclic order."""
    axes = [_AXIS[c] for c in order]
    for c in range(3):
        if c not in axes:
            axes.append(c)
    i, j, k = axes
    return i, j, k, 1.0 if (i, j, k) in ((0, 1, 2), (1, 2, 0), (2, 0, 1)) else -1.0


def matrix_to_euler(R: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic Euler angles of rotation matrices; R (..., 3, 3) -> (..., len(order)) [rad].

    ``order`` has 1 to 3 distinct axes. With fewer than three axes the missing
    ones are taken as zero: the result is exact when ``R`` is representable in
    that order and a projection otherwise. The middle angle of a three-axis
    order lies in [-pi/2, pi/2].
    """
    R = np.asarray(R, dtype=float)
    i, j, k, sign = _euler_axes(order)
    b = np.arcsin(np.minimum(np.maximum(sign * R[..., i, k], -1.0), 1.0))
    a = np.arctan2(-sign * R[..., j, k], R[..., k, k])
    c = np.arctan2(-sign * R[..., i, j], R[..., i, i])
    return np.concatenate([a[..., None], b[..., None], c[..., None]][: len(order)], axis=-1)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) w-first -> rotation matrices (..., 3, 3), normalised first.

    The arithmetic of scipy's ``Rotation.from_quat(q, scalar_first=True).as_matrix()`` (1.17), operation for
    operation, so the matrices are bit-identical to it; without its ~0.15 ms of overhead per call, which
    the planner's many small calls paid. Like scipy, a quaternion of zero (or NaN) norm is a ValueError."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = (q[..., k] for k in range(4))
    norm = np.sqrt(x * x + y * y + z * z + w * w)
    if not np.all(norm > 0):
        raise ValueError("Found zero norm quaternions in `quat`.")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    out = np.empty((*q.shape[:-1], 3, 3))
    out[..., 0, 0] = x2 - y2 - z2 + w2
    out[..., 1, 0] = 2 * (xy + zw)
    out[..., 2, 0] = 2 * (xz - yw)
    out[..., 0, 1] = 2 * (xy - zw)
    out[..., 1, 1] = -x2 + y2 - z2 + w2
    out[..., 2, 1] = 2 * (yz + xw)
    out[..., 0, 2] = 2 * (xz + yw)
    out[..., 1, 2] = 2 * (yz - xw)
    out[..., 2, 2] = -x2 - y2 + z2 + w2
    return out


def matrix_to_quat(R: np.ndarray, orthonormal: bool = False) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> unit quaternions (..., 4), w-first, w >= 0 (scipy).

    ``orthonormal``: the matrices are rotations to float precision (our own products): scipy's validity check
    (~0.2 ms a call whatever the batch size, scipy 1.17) is skipped, and so is scipy itself
    (:func:`_valid_matrix_to_quat` does its arithmetic)."""
    R = np.asarray(R, dtype=float)
    if orthonormal:
        return _valid_matrix_to_quat(R.reshape(-1, 3, 3)).reshape(*R.shape[:-2], 4)
    rotation = Rotation.from_matrix(R.reshape(-1, 3, 3), assume_valid=orthonormal)
    quat = rotation.as_quat(canonical=True, scalar_first=True)
    return quat.reshape(*R.shape[:-2], 4)


def _valid_matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """(N,3,3) rotations -> (N,4) w-first quaternions by the arithmetic of scipy's
    ``Rotation.from_matrix(m, assume_valid=True).as_quat(canonical=True, scalar_first=True)`` (1.17),
    operation for operation (bit-identical), without its per-call overhead: the quaternion from the
    largest of the diagonal and the trace, normalised, its sign made canonical."""
    trace = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    choice = np.argmax(np.column_stack([m[:, 0, 0], m[:, 1, 1], m[:, 2, 2], trace]), axis=1)
    q = np.empty((len(m), 4))  # x, y, z, w
    for c in range(4):
        rows = choice == c
        if not rows.any():  # (few matrices, usually one or two of the four cases)
            continue
        ms, tr = m[rows], trace[rows]
        if c < 3:
            i, j, k = c, (c + 1) % 3, (c + 2) % 3
            q[rows, i] = 1 - tr + 2 * ms[:, i, i]
            q[rows, j] = ms[:, j, i] + ms[:, i, j]
            q[rows, k] = ms[:, k, i] + ms[:, i, k]
            q[rows, 3] = ms[:, k, j] - ms[:, j, k]
        else:
            q[rows, 0] = ms[:, 2, 1] - ms[:, 1, 2]
            q[rows, 1] = ms[:, 0, 2] - ms[:, 2, 0]
            q[rows, 2] = ms[:, 1, 0] - ms[:, 0, 1]
            q[rows, 3] = 1 + tr
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    q = q / np.sqrt(x * x + y * y + z * z + w * w)[:, None]
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    flip = (w < 0) | ((w == 0) & ((x < 0) | ((x == 0) & ((y < 0) | ((y == 0) & (z < 0))))))
    q = np.where(flip[:, None], -q, q)
    return q[:, [3, 0, 1, 2]]

def quat_multiply(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Hamilton product q1 * q2 of w-first quaternions (..., 4)."""
    w1, x1, y1, z1 = np.moveaxis(np.asarray(q1, float), -1, 0)
    w2, x2, y2, z2 = np.moveaxis(np.asarray(q2, float), -1, 0)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def quat_slerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """Spherical linear interpolation, shortest arc; q0, q1 (..., 4), t (...) in [0, 1] -> (..., 4)."""
    q0 = np.asarray(q0, float)
    q1 = np.asarray(q1, float)
    t = np.asarray(t, float)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    small = theta < 1e-6
    sin_theta = np.where(small, 1.0, np.sin(theta))
    w0 = np.where(small, 1 - t, np.sin((1 - t) * theta) / sin_theta)
    w1 = np.where(small, t, np.sin(t * theta) / sin_theta)
    q = w0 * q0 + w1 * q1
    return q / np.sqrt(np.add.reduce(q * q, axis=-1, keepdims=True))  # np.linalg.norm's arithmetic


def slerp_matrix(R0: np.ndarray, R1: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """Slerp between rotation matrices (..., 3, 3) at t (...) -> (..., 3, 3); the ends broadcast against ``t``,
    so pass fixed ends as single (3, 3) matrices (each is converted to a quaternion once)."""
    R0, R1 = np.asarray(R0, float), np.asarray(R1, float)
    pair = np.stack([R0, R1]) if R0.shape == R1.shape else np.stack(np.broadcast_arrays(R0, R1))
    ends = matrix_to_quat(pair, orthonormal=True)
    return quat_to_matrix(quat_slerp(ends[0], ends[1], t))


def yaw_quat(yaw: np.ndarray | float) -> np.ndarray:
    """Quaternion (..., 4) of a rotation by ``yaw`` [rad] about world z."""
    yaw = np.asarray(yaw, float)
    return np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], axis=-1)


def yaw_of(R: np.ndarray) -> np.ndarray:
    """Heading [rad] of the x axis of rotation matrices (..., 3, 3) projected on the ground."""
    R = np.asarray(R, float)
    return np.arctan2(R[..., 1, 0], R[..., 0, 0])
