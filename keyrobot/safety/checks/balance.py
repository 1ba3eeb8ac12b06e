"""Balance: centre of mass and centre of pressure inside the support polygon, in quasi-static periods.

The support polygon at a step is the convex hull (horizontal plane) of the sole
polygon vertices (``keyrobot.robot_body``: all the foot's collision geoms) of each foot that carries load, plus the centre of pressure of every
other body that carries load (pelvis on a seat, hands). The margin of a point q
is its signed distance to that hull, positive inside [m], computed for all
samples at once through the hull's support function h(n) = max_i n.p_i:
margin(q) = min over directions n of h(n) - n.q (exact as the directions get
dense; 48 directions, 7.5 degrees apart, overestimate it by at most r (1/cos(3.75 deg) - 1),
0.2 % of the polygon's radius r: 0.2 mm on a 0.1 m foot).
Quasi-static motion changes slowly, so the check samples one step per command
period (8 ms at 125 Hz); the first 0.1 s of the run (dropping onto the floor)
is skipped.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from keyrobot.safety.checks.base import Check, CheckResult
from keyrobot.safety.context import Context

LOAD_FRACTION = 0.05  # of the robot's weight, for a contact to count as support
NO_SUPPORT = -1.0  # margin [m] reported when nothing supports the robot
_SKIP_START_S = 0.1
_ANGLES = np.linspace(0.0, 2 * np.pi, 48, endpoint=False)
_DIRECTIONS = np.column_stack([np.cos(_ANGLES), np.sin(_ANGLES)])  # (D, 2)


def rotation_matrices(quat: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices of (N, 4) w-first unit quaternions."""
    w, x, y, z = quat.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def support_function(points: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(R, D) h(n) = max over the valid of (R, M, 2) ``points`` of n.p, for the sampled directions n.

    Columns never valid in any row are dropped first (most bodies never carry load).
    """
    used = valid.any(axis=0)
    points, valid = points[:, used], valid[:, used]
    projection = points @ _DIRECTIONS.T  # (R, M, D)
    projection[~valid] = -np.inf
    return projection.max(axis=1)


def polygon_margins(points: np.ndarray, valid: np.ndarray, query: np.ndarray) -> np.ndarray:
    """(R,) signed distance [m] of (R, 2) ``query`` to the hull of the valid ones of (R, M, 2) ``points``.

    Positive inside; ``NO_SUPPORT`` for rows without any valid point.
    """
    return margins_from_support(support_function(points, valid), np.asarray(valid.any(axis=1)), query)


def margins_from_support(support: np.ndarray, supported: np.ndarray, query: np.ndarray) -> np.ndarray:
    """(R,) margins of (R, 2) ``query`` given the (R, D) support function; ``NO_SUPPORT`` where unsupported."""
    margins = (support - query @ _DIRECTIONS.T).min(axis=1)
    return np.where(supported, margins, NO_SUPPORT)


class BalanceSeries(NamedTuple):
    """Margins at the sampled steps: ``rows`` (R,) step indices, ``com`` and ``cop`` (R,) [m] (cop inf unloaded)."""

    rows: np.ndarray
    com: np.ndarray
    cop: np.ndarray


def balance_series(ctx: Context) -> BalanceSeries:
    """CoM and CoP margins at one step per command period inside the quasi-static periods."""
    trace, scene = ctx.trace, ctx.scene
    rate = 1.0 / float(np.median(np.diff(trace.command_t))) if len(trace.command_t) > 1 else 1.0 / trace.dt
    stride = max(1, round(1.0 / (trace.dt * rate)))
    rows = np.flatnonzero(ctx.quasi_static & (trace.t >= trace.t[0] + _SKIP_START_S))[::stride]
    if len(rows) == 0:
        return BalanceSeries(rows, np.zeros(0), np.zeros(0))
    fz = ctx.contact_fz[rows]  # (R, B, K)
    load = fz.sum(axis=2)  # (R, B)
    loaded = load > LOAD_FRACTION * ctx.weight
    point_sets, valid_sets = [], []
    foot_bodies = set()
    for effector, polygon in scene.foot_polygons.items():
        body = scene.effector_bodies[effector][0]
        foot_bodies.add(body)
        pos = ctx.sensor(f"foot_pos/{effector}")[rows]
        rotation = rotation_matrices(ctx.sensor(f"foot_quat/{effector}")[rows])
        corners = pos[:, None, :] + np.einsum("rij,mj->rmi", rotation, polygon)
        point_sets.append(corners[:, :, :2])
        valid_sets.append(np.repeat(loaded[:, body : body + 1], len(polygon), axis=1))
    others = [b for b in range(len(scene.bodies)) if b not in foot_bodies]
    points = ctx.contact_point[rows]  # (R, B, K, 3)
    body_cop = np.einsum("rbk,rbkd->rbd", fz, points) / np.maximum(load, 1e-12)[:, :, None]
    point_sets.append(body_cop[:, others, :2])
    valid_sets.append(loaded[:, others])
    support, valid = np.concatenate(point_sets, axis=1), np.concatenate(valid_sets, axis=1)
    total = load.sum(axis=1)
    cop = np.einsum("rbk,rbkd->rd", fz, points)[:, :2] / np.maximum(total, 1e-12)[:, None]
    h, supported = support_function(support, valid), np.asarray(valid.any(axis=1))
    margin_com = margins_from_support(h, supported, ctx.sensor("com")[rows, :2])
    margin_cop = np.where(total > LOAD_FRACTION * ctx.weight, margins_from_support(h, supported, cop), np.inf)
    return BalanceSeries(rows, margin_com, margin_cop)


class Balance(Check):
    """Smallest margin of the CoM projection and of the CoP inside the support polygon."""

    name, unit, threshold_key, direction = "balance", "m", "balance_margin", "min"

    def evaluate(self, ctx: Context) -> CheckResult:
        series = balance_series(ctx)
        if len(series.rows) == 0:
            return self.result(ctx, 0.0, -1, "", "no quasi-static period", threshold=-np.inf)
        i_com, i_cop = int(np.argmin(series.com)), int(np.argmin(series.cop))
        if series.com[i_com] <= series.cop[i_cop]:
            worst, row, where = series.com[i_com], series.rows[i_com], "com"
        else:
            worst, row, where = series.cop[i_cop], series.rows[i_cop], "cop"
        return self.result(
            ctx,
            worst,
            int(row),
            where,
            f"{len(series.rows)} quasi-static samples; min CoM margin {series.com.min():.4f} m",
        )
