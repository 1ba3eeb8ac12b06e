"""Planned support is real: every planned contact touches in the simulation, and a contact the plan
loads carries a comparable force there.

For each planned contact (an effector on a target over a run of frames: the retargeting's stances,
``metadata["ik_stances"]``, where the motion carries them, else its contact labels; a label may run longer
than its stance by the effector's contact lead, which lets a lifting toe or an arriving thigh touch without
being called unplanned, but plans no support there), over its span trimmed by
``contact_time_tolerance`` at both ends (not at the motion's first frame; the last one runs into the
tail hold): the fraction of physics steps in which any of the effector's bodies touches the target
must be at least ``TOUCH_FRACTION``; and when the plan's equilibrium test (the retarget's
``metadata["planned_forces"]``) loads the contact with at least ``LOADED_BW`` of the robot's weight on
average, the simulated net force of those bodies on that target, averaged over the span, must be at
least ``FORCE_RATIO`` of the planned one. The check's value is the worst shortfall,
``max(0, 1 - min(touch / TOUCH_FRACTION, force ratio / FORCE_RATIO))`` over the contacts (0 passes);
``where`` names the contact. Spans shorter than two tolerances are not judged.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from keyrobot.motion import Motion
from keyrobot.safety.checks.base import Check, CheckResult
from keyrobot.safety.context import Context

TOUCH_FRACTION = 0.75  # of the trimmed span's steps in contact
LOADED_BW = 0.10  # robot weights: a contact the plan loads at least this much must carry a comparable force
FORCE_RATIO = 0.33  # simulated / planned mean force of a loaded contact


def planned_forces(ctx: Context) -> dict[str, np.ndarray]:
    """Effector -> (T,) planned contact force [N] of the motion's equilibrium test; empty when absent."""
    entry = ctx.motion.metadata.get("planned_forces") or {}
    names, values = entry.get("effectors", []), np.asarray(entry.get("newtons", []), dtype=float)
    if values.ndim != 2 or values.shape != (ctx.motion.num_frames, len(names)):
        return {}
    return {name: values[:, k] for k, name in enumerate(names)}


def planned_spans(motion: Motion) -> list[tuple[str, str, int, int]]:
    """(effector, target, first frame, end frame exclusive) of every planned contact: the retargeting's
    stances where the motion records them (``ik_stances``), else the runs of its contact labels."""
    stances = motion.metadata.get("ik_stances")
    if stances:
        return [(str(e), str(target), int(start), int(end)) for e, target, start, end in stances]
    spans = []
    targets = np.asarray(motion.contact_targets)
    for c, effector in enumerate(motion.contact_names):
        column = targets[:, c]
        edges = np.flatnonzero(np.diff(np.concatenate([[-1], column, [-1]])))
        for start, end in itertools.pairwise(edges):
            if column[start] >= 0:
                spans.append((effector, motion.target_names[int(column[start])], int(start), int(end)))
    return spans


def support_rows(ctx: Context) -> list[dict[str, Any]]:
    """One row per planned contact: planned and simulated force [N], touch fraction, shortfall, step of the worst."""
    motion, tol = ctx.motion, ctx.thresholds.contact_time_tolerance
    planned = planned_forces(ctx)
    block = ctx.contact_block  # (N, B, K, 7)
    rows_out = []
    n = motion.num_frames
    for effector, target, start, end in planned_spans(motion):
        bodies = ctx.scene.effector_bodies.get(effector, [])
        k = ctx.target_index(target)
        t0 = ctx.motion_t[start] + (tol if start > 0 else 0.0)
        t1 = ctx.motion_t[end - 1] + (ctx.thresholds.tail_time if end == n else -tol)
        steps = np.flatnonzero((ctx.trace.t >= t0) & (ctx.trace.t <= t1))
        if len(steps) < 2 or k < 0 or not bodies:
            continue
        sensors = block[:, bodies, k][steps]  # (steps, bodies, 7): the target's column first (no big copy)
        found = (sensors[..., 0] > 0).any(axis=1)
        force = np.linalg.norm(np.where(sensors[..., 0:1] > 0, sensors[..., 1:4], 0.0).sum(axis=1), axis=1)
        touch = float(found.mean())
        plan = planned.get(effector)
        plan_mean = None
        frames = ctx.frames[steps]
        if plan is not None:
            plan_mean = float(plan[frames].mean())
        sim_mean = float(force.mean())
        score = touch / TOUCH_FRACTION
        loaded = plan_mean is not None and plan_mean >= LOADED_BW * ctx.weight
        if loaded and plan_mean:
            score = min(score, (sim_mean / plan_mean) / FORCE_RATIO)
        worst_step = int(steps[int(np.argmin(force))]) if loaded else int(steps[int(np.argmin(found))])
        rows_out.append({
            "effector": effector, "target": target,
            "t_start": float(ctx.motion_t[start]), "t_end": float(ctx.motion_t[end - 1]),
            "planned_force_n": plan_mean, "planned_force_bw": None if plan_mean is None else plan_mean / ctx.weight,
            "simulated_force_n": sim_mean, "simulated_force_bw": sim_mean / ctx.weight,
            "touch_fraction": touch, "loaded": bool(loaded),
            "shortfall": max(0.0, 1.0 - score), "row": worst_step,
        })  # fmt: skip
    return rows_out


class PlannedSupport(Check):
    """Every planned contact touches during its span; a contact the plan loads with >= 10 % of the weight
    carries at least a third of its planned force in the simulation."""

    name, unit, threshold_key = "planned_support", "", "planned_support"

    def evaluate(self, ctx: Context) -> CheckResult:
        rows = support_rows(ctx)
        if not rows:
            return self.result(ctx, 0.0, -1, "", "no planned contact long enough to judge", threshold=0.0)
        worst = max(rows, key=lambda r: r["shortfall"])
        planned = "no planned force in the motion" if worst["planned_force_n"] is None else (
            f"planned {worst['planned_force_n']:.1f} N ({worst['planned_force_bw']:.2f} weights)")  # fmt: skip
        detail = (
            f"{worst['effector']}/{worst['target']} {worst['t_start']:.2f}-{worst['t_end']:.2f} s: touching "
            f"{100 * worst['touch_fraction']:.0f} % of the span (needs {100 * TOUCH_FRACTION:.0f} %), simulated "
            f"{worst['simulated_force_n']:.1f} N, {planned} (needs {100 * FORCE_RATIO:.0f} % when >= "
            f"{100 * LOADED_BW:.0f} % of the weight)"
        )
        where = f"{worst['effector']}/{worst['target']}" if worst["shortfall"] > 0 else ""
        return self.result(ctx, worst["shortfall"], worst["row"], where, detail, threshold=0.0)
