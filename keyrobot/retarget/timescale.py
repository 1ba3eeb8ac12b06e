"""Time scaling: the fastest timing of the IK path that keeps every joint inside its velocity and
acceleration limits and never runs faster than the plan; never clip positions (which would break
the contacts).

The path (the sequence of configurations from the IK) is kept; only its timing changes. It is
a shape-preserving cubic (PCHIP, which never overshoots the samples, so joint limits still hold)
through the configurations, parameterised by the plan's own time s. The timing s(t) is
TOPP-RA's time-optimal one (`topp.py`) with ds/dt <= 1 (the plan's speed, or a lower per-frame
bound) as the path-speed bound; every column, floating base included, follows the same s(t).
The result is resampled at the output frame rate and the limits are measured on the resampled
frames by finite differences (as every later check measures them); where a difference exceeds
a limit (the continuous limits hold only at the grid points), that joint's limits are tightened
around that stretch of the path and the timing is recomputed, until none does.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from scipy.interpolate import PchipInterpolator

from keyrobot.retarget.topp import path_position, time_optimal_profile

_HEADROOM = 0.99  # the retimer aims at this fraction of each limit
_ACCEPT = 0.995  # finite differences up to this fraction of a limit pass (round-off stays inside)
GRID_PER_FRAME = 8  # TOPP-RA grid points per original frame interval, to start with
_MAX_GRID_PER_FRAME = 32  # where the finite differences need it, the grid gets this fine
_MAX_PASSES = 40
_TIGHTEN_POWER = 2.0  # a limit drops by the overshoot squared: converges in a few passes where the
# overshoot responds weakly to its own limit (at a corner the neighbours' timing matters too)
_LARGE = 1e12  # stands in for an infinite limit inside the solver


class TimeScaled(NamedTuple):
    """The retimed motion.

    times (N,) [s]; qpos (N, nq) joint + base configuration; source_frame (N,) nearest
    original frame; source_before/source_after (N,) the original frames each output frame
    lies between (equal on an original frame); warp: original times (T,) -> new times (T,); factor =
    new duration / original duration; passes: timing passes used (1 when no limit needed tightening).
    """

    times: np.ndarray
    qpos: np.ndarray
    source_frame: np.ndarray
    source_before: np.ndarray
    source_after: np.ndarray
    warp: np.ndarray
    factor: float
    passes: int
    within_limits: bool
    grid: TimingGrid | None = None  # the grid and aims the timing ended with (a re-timing starts from them)


class TimingGrid(NamedTuple):
    """Where a timing's passes left the grid: points per original frame interval (T-1,) and, per interval and
    joint, the fraction of the velocity and acceleration limits aimed at (T-1, J). A re-timing of the same
    path under limits that are only tighter starts from it, instead of refining the grid from scratch again."""

    per_interval: np.ndarray
    aim_v: np.ndarray
    aim_a: np.ndarray


def finite_differences(times: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(velocity (N-1, J) [rad/s] per interval, acceleration (N-2, J) [rad/s^2] per interior frame)."""
    if q.shape[0] < 2:
        return np.zeros((0, q.shape[1])), np.zeros((0, q.shape[1]))
    dt = np.diff(times)
    velocity = np.diff(q, axis=0) / dt[:, None]
    if q.shape[0] < 3:
        return velocity, np.zeros((0, q.shape[1]))
    mid = 0.5 * (dt[1:] + dt[:-1])
    acceleration = np.diff(velocity, axis=0) / mid[:, None]
    return velocity, acceleration


def configuration_path(times: np.ndarray, qpos: np.ndarray, quat_slice: slice | None) -> PchipInterpolator:
    """The PCHIP path through the configurations (T, nq), parameterised by the plan's time from 0 [s];
    quaternion columns are first put on one hemisphere."""
    qpos = qpos.copy()
    if quat_slice is not None:
        quats = qpos[:, quat_slice]
        flips = np.cumprod(np.where(np.sum(quats[1:] * quats[:-1], axis=1) < 0, -1.0, 1.0))
        quats[1:] *= flips[:, None]
    return PchipInterpolator(times - times[0], qpos, axis=0)


def path_grid(times: np.ndarray, per_interval: np.ndarray | int = GRID_PER_FRAME) -> np.ndarray:
    """TOPP-RA grid on the plan's time from 0 [s]: ``per_interval`` (T-1,) (or one count for all)
    evenly spaced points in each original frame interval; every original frame is on it."""
    s = times - times[0]
    counts = np.broadcast_to(np.asarray(per_interval, int), (len(s) - 1,))
    interval = np.repeat(np.arange(len(s) - 1), counts)
    step = np.arange(len(interval)) - np.repeat(np.cumsum(counts) - counts, counts)
    inner = s[interval] + np.diff(s)[interval] * step / counts[interval]
    return np.concatenate([inner, s[-1:]])


def path_derivatives(
    path: PchipInterpolator, grid: np.ndarray, columns: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q'(s), q''(s) from the right, q''(s) from the left) (G, J) of ``columns`` at the grid points
    (PCHIP's second derivative jumps at the knots; the limits must hold on both sides)."""
    with np.errstate(over="ignore", invalid="ignore"):
        dq = path(grid, 1)[:, columns]
        right = path(grid, 2)[:, columns]
        left = path(np.nextafter(grid, -np.inf), 2)[:, columns]
    return np.nan_to_num(dq), np.nan_to_num(right), np.nan_to_num(left)


def time_scale(
    times: np.ndarray,
    qpos: np.ndarray,
    joint_qpos: np.ndarray,
    max_velocity: np.ndarray,
    max_acceleration: np.ndarray,
    fps: float,
    quat_slice: slice | None = slice(3, 7),
    path_speed: np.ndarray | None = None,
    start: TimingGrid | None = None,
) -> TimeScaled:
    """Retime a configuration path (T, nq) sampled at ``times`` (T,) to respect the limits.

    ``joint_qpos`` (J,) columns of the limited joints; limits (J,) or per original frame (T, J)
    [rad/s], [rad/s^2] (inf: none); the output is sampled at ``fps`` [Hz] starting at 0, from rest
    to rest. ``path_speed`` (T,) an upper bound on the path speed per original frame as a fraction
    of the plan's (default 1: never faster than the plan). Quaternion columns are renormalised.
    ``start``: the ``grid`` of an earlier timing of this path whose limits were at most these (a re-timing).
    """
    T = times.shape[0]
    if T < 2:
        zero = np.zeros(T, dtype=int)
        return TimeScaled(times - times[0], qpos.copy(), zero, zero, zero, times - times[0], 1.0, 0, True)
    path = configuration_path(times, qpos, quat_slice)
    s_knots = times - times[0]
    J = len(joint_qpos)
    v_max = np.broadcast_to(np.asarray(max_velocity, float), (T, J))
    a_max = np.broadcast_to(np.asarray(max_acceleration, float), (T, J))
    speed = np.ones(T) if path_speed is None else np.clip(np.asarray(path_speed, float), 1e-3, 1.0)
    if not (np.isfinite(v_max).any() or np.isfinite(a_max).any()) and np.all(speed == 1.0):
        # no limits: the plan's own timing
        profile_t, passes, within, grid = s_knots, 1, True, None
        out_times, s_out = _sample(s_knots[-1], fps, lambda t: np.minimum(t, s_knots[-1]))
    else:
        profile_t, out_times, s_out, passes, within, grid = _optimal_timing(
            path, s_knots, joint_qpos, v_max, a_max, speed, fps, start
        )
    out = path(s_out)
    if quat_slice is not None:
        out[:, quat_slice] /= np.linalg.norm(out[:, quat_slice], axis=1, keepdims=True)
    position = np.interp(s_out, s_knots, np.arange(T))
    source = np.clip(np.rint(position).astype(int), 0, T - 1)
    before = np.clip(np.floor(position + 1e-9).astype(int), 0, T - 1)
    after = np.clip(np.ceil(position - 1e-9).astype(int), 0, T - 1)
    factor = float(profile_t[-1] / s_knots[-1])
    return TimeScaled(out_times, out, source, before, after, profile_t, factor, passes, within, grid)


def _optimal_timing(
    path: PchipInterpolator,
    s_knots: np.ndarray,
    joint_qpos: np.ndarray,
    v_max: np.ndarray,
    a_max: np.ndarray,
    speed: np.ndarray,
    fps: float,
    start: TimingGrid | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, bool, TimingGrid]:
    """TOPP-RA timing verified on the resampled frames: (new times of the original frames (T,),
    output times (N,), their path positions (N,), passes, whether every difference is inside, the grid
    and aims it ended with); from ``start``'s grid and aims when given."""
    T, J = v_max.shape
    if start is not None and start.aim_v.shape == (T - 1, J):
        per_interval, aim_v, aim_a = start.per_interval.copy(), start.aim_v.copy(), start.aim_a.copy()
    else:
        per_interval = np.full(T - 1, GRID_PER_FRAME)
        # per original frame interval and joint: the fraction of the limits the retimer aims at
        aim_v = np.full((T - 1, J), _HEADROOM)
        aim_a = np.full((T - 1, J), _HEADROOM)
    v_interval = np.minimum(v_max[:-1], v_max[1:])  # the limits over each original frame interval
    a_interval = np.minimum(a_max[:-1], a_max[1:])
    within = False
    for passes in range(1, _MAX_PASSES + 1):  # noqa: B007
        grid = path_grid(s_knots, per_interval)
        knot = np.searchsorted(grid, s_knots)  # the knots' grid indices
        interval = np.clip(np.searchsorted(s_knots, grid, side="right") - 1, 0, T - 2)
        previous = np.clip(interval - np.isin(np.arange(len(grid)), knot), 0, T - 2)  # a knot: both sides
        dq, ddq, ddq_left = path_derivatives(path, grid, joint_qpos)
        v_cap = np.minimum(aim_v * v_interval, _LARGE)
        a_cap = np.minimum(aim_a * a_interval, _LARGE)
        x_max = np.interp(grid, s_knots, speed) ** 2
        profile = time_optimal_profile(
            grid, dq, ddq, np.minimum(v_cap[interval], v_cap[previous]),
            np.minimum(a_cap[interval], a_cap[previous]), x_max, ddq_left,
        )  # fmt: skip
        out_times, s_out = _sample(profile.t[-1], fps, lambda t, p=profile, g=grid: path_position(p, g, t))
        frame = np.interp(s_out, s_knots, np.arange(T))
        lo, hi = np.floor(frame).astype(int), np.ceil(frame).astype(int)
        v_out, a_out = np.minimum(v_max[lo], v_max[hi]), np.minimum(a_max[lo], a_max[hi])
        ratio_v, ratio_a = _limit_ratios(out_times, path(s_out)[:, joint_qpos], v_out, a_out)
        if ratio_v.max(initial=0.0) <= _ACCEPT and ratio_a.max(initial=0.0) <= _ACCEPT:
            within = True
            break
        _refine_or_tighten(per_interval, aim_v, s_knots, s_out[:-1], s_out[1:], ratio_v)
        _refine_or_tighten(per_interval, aim_a, s_knots, s_out[:-2], s_out[2:], ratio_a)
    return profile.t[knot], out_times, s_out, passes, within, TimingGrid(per_interval, aim_v, aim_a)


def _sample(
    duration: float, fps: float, s_of_t: Callable[[np.ndarray], np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """Output times (N,) from 0 at ``fps`` covering ``duration`` [s], and the path positions there."""
    count = int(np.ceil(duration * fps - 1e-9)) + 1
    out_times = np.arange(count) / fps
    return out_times, s_of_t(np.minimum(out_times, duration))


def _limit_ratios(
    times: np.ndarray, q: np.ndarray, v_max: np.ndarray, a_max: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Finite-difference velocity (N-1, J) and acceleration (N-2, J) as fractions of the limits
    (N, J) at the output frames (the smallest over each difference's stencil)."""
    velocity, acceleration = finite_differences(times, q)
    v_stencil = np.minimum(v_max[:-1], v_max[1:])
    a_stencil = np.minimum(np.minimum(a_max[:-2], a_max[1:-1]), a_max[2:])
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.nan_to_num(np.abs(velocity) / v_stencil), np.nan_to_num(np.abs(acceleration) / a_stencil)


def _refine_or_tighten(
    per_interval: np.ndarray,
    aim: np.ndarray,
    s_knots: np.ndarray,
    s_lo: np.ndarray,
    s_hi: np.ndarray,
    ratio: np.ndarray,
) -> None:
    """For each finite difference beyond _ACCEPT (``ratio`` (M, J) of the limit; its stencil spans
    [s_lo, s_hi] (M,) of the plan's time), in place: the original frame intervals it spans get a
    grid twice as fine (the limits hold at the grid points, so a finer grid holds them in between),
    or, once the grid there is at _MAX_GRID_PER_FRAME, that joint's ``aim`` (T-1, J) there drops by
    the overshoot squared. Either way only that stretch of the path slows down."""
    rows, joints = np.nonzero(ratio > _ACCEPT)
    if not len(rows):
        return
    last = len(s_knots) - 2
    first = np.clip(np.searchsorted(s_knots, s_lo[rows], side="right") - 1, 0, last)
    end = np.clip(np.searchsorted(s_knots, s_hi[rows], side="left"), first + 1, last + 1)
    spans = np.zeros(len(per_interval), bool)
    scale = np.ones_like(aim)
    for a, b, j, r in zip(first, end, joints, ratio[rows, joints], strict=True):
        spans[a:b] = True
        coarse = per_interval[a:b] < _MAX_GRID_PER_FRAME
        if not coarse.all():
            scale[a:b, j] = np.minimum(
                scale[a:b, j], np.where(coarse, 1.0, (_HEADROOM * _ACCEPT / r) ** _TIGHTEN_POWER)
            )
    per_interval[spans] = np.minimum(2 * per_interval[spans], _MAX_GRID_PER_FRAME)
    aim *= scale
