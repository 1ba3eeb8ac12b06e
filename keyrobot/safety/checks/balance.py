"""Balance on every sample of the run (settle and soft start included), each under a stated criterion.

Phases come from the motion's planned contacts at each sample (``classify_phases``, a function of its
own so the multi-contact criterion can be swapped for a static-equilibrium test):

* ``feet`` (only feet planned, on the floor or on an object) and ``none`` (nothing planned): criterion
  ``com_cop`` (check ``balance``): the CoM projection and the CoP inside the support polygon by
  ``balance_margin``;
* ``multi`` (a seat, a hand or a knee planned besides the feet): criterion ``contact_forces`` (check
  ``contact_load``), a clearly named placeholder until a static-equilibrium test replaces it: the planned
  contacts carry at least ``contact_load_fraction`` of the measured vertical contact force. By Newton that
  force is m (g + a_z), a_z the CoM's vertical acceleration, so a stand-up decelerating at its top is no
  shortfall, while a robot resting on something unplanned is; a robot that rests on nothing (less than
  ``LOAD_FRACTION`` of its weight on any contact) has share 0.
  (A CoP test is degenerate there: each body's contact is one centre of pressure, a seat is a point.)

The support polygon at a step is the convex hull (horizontal plane) of the sole
polygon vertices (``keyrobot.robot_body``: all the foot's collision geoms) of each foot that carries load, plus the centre of pressure of every
other body that carries load (pelvis on a seat, hands). The margin of a point q
is its signed distance to that hull, positive inside [m], computed for all
samples at once through the hull's support function h(n) = max_i n.p_i:
margin(q) = min over directions n of h(n) - n.q (exact as the directions get
dense; 48 directions, 7.5 degrees apart, overestimate it by at most r (1/cos(3.75 deg) - 1),
0.2 % of the polygon's radius r: 0.2 mm on a 0.1 m foot).
The check samples the last physics step of every command period (8 ms at 125 Hz): the goals change
once per period.
"""

from __future__ import annotations

import itertools
from typing import Any, NamedTuple

import numpy as np

from keyrobot.character.rotations import quat_to_matrix
from keyrobot.safety.checks.base import Check, CheckResult
from keyrobot.safety.context import Context

LOAD_FRACTION = 0.05  # of the robot's weight, for a contact to count as support
NO_SUPPORT = -1.0  # margin [m] reported when nothing supports the robot
CRITERIA = {
    "feet": "com_cop (check balance): CoM and CoP margins inside the feet's support polygon",
    "none": "com_cop (check balance): CoM and CoP margins inside the polygon of whatever carries load",
    "multi": "contact_forces (check contact_load, placeholder for a static-equilibrium test): the planned "
    "contacts carry >= contact_load_fraction of the measured vertical contact force, m (g + a_z)",
}
FOOT_EFFECTORS = ("l_foot", "r_foot")
CRITERIA["placement"] = (
    "support (first PLACEMENT_S of the settle: the model put down at its start pose comes to rest on its "
    "soles, a robust variant tilted by up to 0.03 rad rocks flat): some contact carries load; "
    "fall_tilt and fall_height judge the rest"
)
PLACEMENT_S = 0.25  # [s] at the start of the settle, as for impact
_ANGLES = np.linspace(0.0, 2 * np.pi, 48, endpoint=False)
_DIRECTIONS = np.column_stack([np.cos(_ANGLES), np.sin(_ANGLES)])  # (D, 2)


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
    """Margins at the sampled steps: ``rows`` (R,) step indices, ``com`` and ``cop`` (R,) [m] (cop inf unloaded),
    ``phase`` (R,) phase names, ``planned_share`` (R,) share of the vertical contact force the planned contacts
    carry (0 when less than ``LOAD_FRACTION`` of the weight rests on anything)."""

    rows: np.ndarray
    com: np.ndarray
    cop: np.ndarray
    phase: np.ndarray
    planned_share: np.ndarray


def sample_rows(ctx: Context) -> np.ndarray:
    """(R,) the last physics step of every command period of the run."""
    trace = ctx.trace
    rate = 1.0 / float(np.median(np.diff(trace.command_t))) if len(trace.command_t) > 1 else 1.0 / trace.dt
    stride = max(1, round(1.0 / (trace.dt * rate)))
    return np.arange(stride - 1, len(trace.t), stride)


def classify_phases(ctx: Context, rows: np.ndarray) -> np.ndarray:
    """(R,) ``feet``, ``multi`` or ``none`` at each sampled step, from the contacts planned at the motion
    frame in effect (frame 0 during the settle and the soft start)."""
    targets = np.asarray(ctx.motion.contact_targets)[ctx.frames[rows]]  # (R, C)
    active = targets >= 0
    feet = np.array([name in FOOT_EFFECTORS for name in ctx.motion.contact_names], bool)
    anything = active.any(axis=1) if active.size else np.zeros(len(rows), bool)
    other = (active & ~feet).any(axis=1) if active.size else np.zeros(len(rows), bool)
    t = ctx.trace.t[rows]
    placement = (t < ctx.trace.t[0] + PLACEMENT_S) & (t < 0)
    phase = np.where(other, "multi", np.where(anything, "feet", "none"))
    return np.where(placement, "placement", phase).astype("<U9")


def balance_series(ctx: Context) -> BalanceSeries:
    """CoM and CoP margins, phase and planned load share at one step per command period over the whole run."""
    cached = getattr(ctx, "_balance_series", None)
    if cached is not None:
        return cached
    series = _balance_series(ctx)
    ctx._balance_series = series  # type: ignore[attr-defined]
    return series


def _balance_series(ctx: Context) -> BalanceSeries:
    scene = ctx.scene
    rows = sample_rows(ctx)
    if len(rows) == 0:
        empty = np.zeros(0)
        return BalanceSeries(rows, empty, empty, np.zeros(0, "<U9"), empty)
    fz = ctx.contact_fz[rows]  # (R, B, K)
    load = fz.sum(axis=2)  # (R, B)
    loaded = load > LOAD_FRACTION * ctx.weight
    point_sets, valid_sets = [], []
    foot_bodies = set()
    for effector, polygon in scene.foot_polygons.items():
        body = scene.effector_bodies[effector][0]
        foot_bodies.add(body)
        pos = ctx.sensor(f"foot_pos/{effector}")[rows]
        rotation = quat_to_matrix(ctx.sensor(f"foot_quat/{effector}")[rows])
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
    resting = total > LOAD_FRACTION * ctx.weight  # something carries the robot: a CoP and a share exist
    margin_cop = np.where(resting, margins_from_support(h, supported, cop), np.inf)
    planned_fz = (fz * ctx.planned[rows]).sum(axis=(1, 2))
    planned_share = np.where(resting, planned_fz / np.maximum(total, 1e-12), 0.0)
    return BalanceSeries(rows, margin_com, margin_cop, classify_phases(ctx, rows), planned_share)


def criterion_margin(series: BalanceSeries) -> np.ndarray:
    """(R,) min(CoM, CoP) margin [m] of each sample (nothing loaded: the no-support margin); ``balance``
    judges it in ``feet`` and ``none`` samples."""
    cop = np.where(np.isfinite(series.cop), series.cop, NO_SUPPORT)
    return np.minimum(series.com, cop)


def phase_table(ctx: Context) -> list[dict[str, Any]]:
    """The report's ``balance_phases``: each run of consecutive samples of one phase, its span [s], criterion
    and the contacts planned at its start."""
    rows = sample_rows(ctx)
    if len(rows) == 0:
        return []
    phase = classify_phases(ctx, rows)
    edges = np.flatnonzero(np.concatenate([[True], phase[1:] != phase[:-1], [True]]))
    t, out = ctx.trace.t, []
    for start, end in itertools.pairwise(edges):
        planned = ctx.planned_frames[ctx.frames[rows[start]]]
        contacts = [
            f"{ctx.scene.bodies[b]}/{ctx.scene.targets[k]}" for b, k in zip(*np.nonzero(planned), strict=True)
        ]
        out.append(
            {
                "start_s": round(float(t[rows[start]]), 6),
                "end_s": round(float(t[rows[end - 1]]), 6),
                "samples": int(end - start),
                "phase": str(phase[start]),
                "criterion": CRITERIA[str(phase[start])],
                "planned_contacts": contacts,
            }
        )
    return out


class Balance(Check):
    """Smallest margin over every sample of the run, under each sample's phase criterion (see module doc)."""

    name, unit, threshold_key, direction = "balance", "m", "balance_margin", "min"

    def evaluate(self, ctx: Context) -> CheckResult:
        series = balance_series(ctx)
        counts = {p: int(np.count_nonzero(series.phase == p)) for p in CRITERIA}
        summary = f"{len(series.rows)} samples: feet {counts['feet']}, none {counts['none']} judged here"
        if len(series.rows) == 0:
            return self.result(ctx, NO_SUPPORT, -1, "", "no sample to check: an empty window fails")
        margin = criterion_margin(series)
        unsupported = np.flatnonzero((series.phase == "placement") & (margin <= NO_SUPPORT))
        if len(unsupported):
            i = unsupported[0]
            return self.result(
                ctx, NO_SUPPORT, int(series.rows[i]), "placement", "nothing supports the robot"
            )
        judged = np.flatnonzero((series.phase == "feet") | (series.phase == "none"))
        if len(judged) == 0:  # every sample is multi-contact: contact_load judges them all
            limit = float(ctx.thresholds.balance_margin)
            return self.result(ctx, limit, -1, "", f"{summary}; all multi-contact (check contact_load)")
        i = judged[int(np.argmin(margin[judged]))]
        where = "cop" if series.cop[i] <= series.com[i] else "com"
        return self.result(
            ctx,
            float(margin[i]),
            int(series.rows[i]),
            f"{where} ({series.phase[i]})",
            f"{summary}, multi {counts['multi']} by contact_load, placement {counts['placement']} by support; "
            "min CoM margin "
            f"{series.com[judged].min():.4f} m, min CoP margin {series.cop[judged].min():.4f} m",
        )


class ContactLoad(Check):
    """Multi-contact phases: the smallest share of the measured vertical contact force the planned contacts
    carry; the placeholder multi-contact criterion until a static-equilibrium test replaces it."""

    name, unit, threshold_key, direction = "contact_load", "share", "contact_load_fraction", "min"

    def evaluate(self, ctx: Context) -> CheckResult:
        series = balance_series(ctx)
        multi = np.flatnonzero(series.phase == "multi")
        if len(multi) == 0:
            return self.result(ctx, 1.0, -1, "", "no multi-contact phase")
        i = multi[int(np.argmin(series.planned_share[multi]))]
        return self.result(
            ctx,
            float(series.planned_share[i]),
            int(series.rows[i]),
            "planned contacts",
            f"{len(multi)} multi-contact samples; the planned contacts' share of the measured vertical contact "
            "force",
        )
