"""Time-optimal path parameterisation (TOPP-RA) under box velocity and acceleration limits.

A path q(s) (here: s is the plan's own time) is given by its derivatives q'(s), q''(s) at grid
points s_0 < ... < s_N. With x = sdot^2 and u = sddot (constant on each grid interval, so
x_{i+1} = x_i + 2 (s_{i+1} - s_i) u_i), the limits are linear in (x, u):

    x |q'_j| ^ 2 <= v_j ^ 2,    |q'_j u + q''_j x| <= a_j,    x <= xdot_max ^ 2  (a path-speed bound).

TOPP-RA (Pham and Pham 2018, "A new approach to time-optimal path parameterization based on
reachability analysis") with its interpolation scheme: the acceleration limits hold at both
ends of every interval. For box limits every set involved is an interval in x with closed-form
ends, so no LP solver is needed: the admissible bound of every grid point is a Newton root of a
convex piecewise-linear test, all points at once, and the backward (controllable sets) and
forward (greedy) passes are swept over all grid points, then only where something changed.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

_STILL = 1e-6  # |q'_j| below this [rad per second of plan]: joint j only bounds x there (|q''_j| x <= a_j)
_NEWTON_STEPS = 60  # enough for the convex piecewise-linear overlap test (a handful are used)


class Profile(NamedTuple):
    """The time-optimal profile on the grid: x (N+1,) squared path speed [(ds/dt)^2], u (N,) path
    acceleration per interval [ds/dt^2], t (N+1,) time at each grid point [s]."""

    x: np.ndarray
    u: np.ndarray
    t: np.ndarray


def admissible_bound(
    dq: np.ndarray, ddq: np.ndarray, v_lim: np.ndarray, a_lim: np.ndarray, x_max: np.ndarray
) -> np.ndarray:
    """Largest x = sdot^2 (G,), at most ``x_max`` (G,), for which some u keeps every joint inside its
    limits at each grid point.

    dq, ddq (G, J) path derivatives; v_lim, a_lim (G, J) [rad/s], [rad/s^2] (per grid point, so
    limits can be tightened locally). Joint j allows u in [sigma_j x - alpha_j, sigma_j x + alpha_j]
    with alpha_j = a_j / |q'_j| and sigma_j = -q''_j / q'_j; they overlap while
    g(x) = max_j (sigma_j x - alpha_j) - min_k (sigma_k x + alpha_k) <= 0. g is convex and
    piecewise linear with g(0) < 0, so Newton's method from the velocity bound down reaches its
    root exactly in a few steps, all grid points at once.
    """
    w = np.abs(dq)
    moving = w > _STILL
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        bound = np.minimum(x_max, np.where(moving, (v_lim / w) ** 2, np.inf).min(axis=1))
        # a joint that does not move along the path here: only |q''_j| x <= a_j
        still = np.where(~moving & (np.abs(ddq) > 0), a_lim / np.abs(ddq), np.inf).min(axis=1)
        bound = np.minimum(bound, still)
        alpha = np.where(moving, a_lim / w, np.inf)
        sigma = np.where(moving, -ddq / np.where(moving, dq, 1.0), 0.0)
    rows = None  # every grid point (views, no copies), then those still apart
    for _ in range(_NEWTON_STEPS):
        sigma_r, alpha_r = (sigma, alpha) if rows is None else (sigma[rows], alpha[rows])
        x = (bound if rows is None else bound[rows])[:, None]
        scaled = sigma_r * x
        lower = scaled - alpha_r
        upper = np.add(scaled, alpha_r, out=scaled)
        highest_lower, lowest_upper = lower.max(axis=1), upper.min(axis=1)
        gap = highest_lower - lowest_upper
        candidates = np.flatnonzero(gap > 1e-12 * (np.abs(lowest_upper) + np.abs(highest_lower)))
        if not candidates.size:
            break
        # the binding joints (argmax/argmin cost more than max/min): only where the intervals are apart
        j, k = lower[candidates].argmax(axis=1), upper[candidates].argmin(axis=1)
        sigma_c = sigma_r[candidates]
        slope = sigma_c[np.arange(len(candidates)), j] - sigma_c[np.arange(len(candidates)), k]
        gap = gap[candidates]
        apart = (slope > 0) & (gap > 1e-12 * slope * x[candidates, 0])
        if not apart.any():
            break
        rows = (candidates if rows is None else rows[candidates])[apart]
        bound[rows] = np.maximum(bound[rows] - gap[apart] / slope[apart], 0.0)
    return bound * (1 - 1e-9)


def time_optimal_profile(
    s: np.ndarray,
    dq: np.ndarray,
    ddq: np.ndarray,
    v_lim: np.ndarray,
    a_lim: np.ndarray,
    x_max: np.ndarray,
    ddq_end: np.ndarray | None = None,
    x_start: float = 0.0,
) -> Profile:
    """The fastest parameterisation of a path through grid ``s`` (N+1,), from sdot^2 = ``x_start``
    to rest.

    dq, ddq (N+1, J) path derivatives at the grid points (ddq from the right, ``ddq_end`` from the
    left where q'' jumps; default ddq); v_lim, a_lim (N+1, J) the limits there; x_max (N+1,) an
    upper bound on sdot^2 (the path-speed bound). TOPP-RA's interpolation scheme: the acceleration
    limits hold at both ends of each interval with the interval's u (at s_i with x_i and at s_{i+1}
    with x_i + 2 h_i u_i), so all constraints of interval i are on (x_i, u_i). Raises ValueError
    when the start speed is not controllable (cannot be brought to rest within the limits).
    """
    h = np.diff(s)[:, None]
    end = ddq if ddq_end is None else ddq_end
    # the constraints of interval i as |P u + Q x_i| <= A, and x_i |dq_i|^2 <= v_i^2
    P = np.hstack([dq[:-1], dq[1:] + 2 * h * end[1:]])
    Q = np.hstack([ddq[:-1], end[1:]])
    A = np.hstack([a_lim[:-1], a_lim[1:]])
    V = np.hstack([v_lim[:-1], np.full_like(v_lim[1:], np.inf)])
    w = np.abs(P)
    r = Q * np.where(P < 0, -1.0, 1.0)
    moving = w > _STILL
    x_admissible = admissible_bound(P, Q, V, A, x_max[:-1])
    # u bounds from constraint j: (-a_j - r_j x) / w_j <= u <= (a_j - r_j x) / w_j
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        u_hi_const = np.where(moving, A / w, np.inf)
        u_hi_slope = np.where(moving, -r / w, 0.0)
        # backward pass, constraint from the lower u bound reaching below hi_{i+1}:
        # (w_j - 2 h r_j) x <= w_j hi_{i+1} + 2 h a_j
        c = w - 2 * h * r
        binding = moving & (c > 0)
        gain = np.where(binding, w / c, 0.0)
        offset = np.where(binding, 2 * h * A / c, np.inf)
        # the upper u bound must still reach above 0: (w_k - 2 h r_k) x >= -2 h a_k
        cap = np.where(moving & (c < 0), -2 * h * A / c, np.inf).min(axis=1)
    x_admissible = np.minimum(x_admissible, cap)
    hi = _backward(x_admissible, gain, offset)
    if x_start > hi[0] * (1 + 1e-9):
        raise ValueError(f"start path speed^2 {x_start} above the controllable {hi[0]}")
    step = 2 * h[:, 0]
    x = _forward(hi, min(x_start, hi[0]), step, u_hi_const, u_hi_slope)
    u = (x[1:] - x[:-1]) / step
    speed = np.sqrt(x)
    with np.errstate(divide="ignore"):
        dt = step / (speed[1:] + speed[:-1])
    if not np.all(np.isfinite(dt)):
        raise ValueError("the path speed is zero over a grid interval: no finite timing")
    return Profile(x, u, np.concatenate([[0.0], np.cumsum(dt)]))


def _backward(x_admissible: np.ndarray, gain: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """Upper ends hi (N+1,) of the controllable sets [0, hi_i] (hi_N = 0: at rest),
    hi_i = min(x_admissible_i, min_j (gain_ij hi_{i+1} + offset_ij)).

    The recurrence is increasing in hi_{i+1}, so it is iterated from hi = x_admissible down, all
    grid points at once, then only where the next point changed: each sweep fixes one more grid
    point of every braking stretch, so the sweeps number the longest stretch, not the grid.
    """
    N = len(x_admissible)
    hi = np.append(x_admissible, 0.0)
    rows = np.arange(N)
    while len(rows):
        new = np.maximum(
            0.0, np.minimum(hi[rows], (gain[rows] * hi[rows + 1, None] + offset[rows]).min(axis=1))
        )
        changed = new < hi[rows]
        hi[rows[changed]] = new[changed]
        rows = rows[changed] - 1
        rows = rows[rows >= 0]
    return hi


def _forward(
    hi: np.ndarray, x_start: float, step: np.ndarray, u_hi_const: np.ndarray, u_hi_slope: np.ndarray
) -> np.ndarray:
    """The greedy forward pass x_{i+1} = min(hi_{i+1}, x_i + step_i max u(x_i)), x_0 = ``x_start``.

    Iterated like :func:`_backward`: from x = hi, all grid points at once, then only after the
    points that changed; the result is the recurrence's, whatever the order.
    """
    N = len(step)
    x = hi.copy()
    x[0] = x_start
    rows = np.arange(N)
    while len(rows):
        u_hi = (u_hi_const[rows] + u_hi_slope[rows] * x[rows, None]).min(axis=1)
        new = np.minimum(np.maximum(x[rows] + step[rows] * u_hi, 0.0), hi[rows + 1])
        changed = new != x[rows + 1]
        x[rows[changed] + 1] = new[changed]
        rows = rows[changed] + 1
        rows = rows[rows < N]
    return x


def path_position(profile: Profile, s: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Path positions s(t) (M,) of ``profile`` on grid ``s`` at times ``t`` (M,) [s] (constant path
    acceleration per interval; clamped to the path's ends)."""
    t = np.clip(t, 0.0, profile.t[-1])
    i = np.clip(np.searchsorted(profile.t, t, side="right") - 1, 0, len(profile.u) - 1)
    tau = t - profile.t[i]
    out = s[i] + np.sqrt(profile.x[i]) * tau + 0.5 * profile.u[i] * tau**2
    return np.clip(out, s[i], s[i + 1])
