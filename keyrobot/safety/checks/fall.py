"""Fall checks: torso tilt and base height against the motion's planned root pose."""

from __future__ import annotations

import mujoco
import numpy as np

from keyrobot.character.rotations import quat_to_matrix
from keyrobot.safety.checks.base import Check, CheckResult
from keyrobot.safety.context import Context


def _z_axis(quat: np.ndarray) -> np.ndarray:
    """(N, 3) body z axis in the world of (N, 4) w-first quaternions."""
    return quat_to_matrix(quat)[:, :, 2]


def _root_adr(ctx: Context) -> int:
    model = ctx.scene.model
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, ctx.scene.base_body)
    return int(model.jnt_qposadr[model.body_jntadr[base]])


class FallTilt(Check):
    """Angle between the simulated and the planned torso z axes (yaw ignored)."""

    name, unit, threshold_key = "fall_tilt", "rad", "tilt_error"

    def evaluate(self, ctx: Context) -> CheckResult:
        adr = _root_adr(ctx)
        sim = _z_axis(ctx.trace.qpos[:, adr + 3 : adr + 7])
        plan = _z_axis(ctx.motion.root_orientation[ctx.frames])
        cosine = np.clip(np.einsum("ij,ij->i", sim / np.linalg.norm(sim, axis=1)[:, None], plan), -1.0, 1.0)
        error = np.arccos(cosine)
        row = int(np.argmax(error))
        return self.result(ctx, float(error[row]), row, ctx.scene.base_body, "torso tilt away from the plan")


class FallHeight(Check):
    """Drop of the base below its planned height (plan + the resting offset of the first frame);
    not applied during the soft start from ``stand``, whose base height is not planned."""

    name, unit, threshold_key = "fall_height", "m", "height_drop"

    def evaluate(self, ctx: Context) -> CheckResult:
        adr = _root_adr(ctx)
        plan = ctx.motion.root_position[ctx.frames, 2] + ctx.trace.z_offset
        drop = plan - ctx.trace.qpos[:, adr + 2]
        if ctx.trace.start == "stand":
            drop[ctx.trace.t < ctx.trace.soft_start[1]] = 0.0
        row = int(np.argmax(drop))
        return self.result(
            ctx, max(float(drop[row]), 0.0), row, ctx.scene.base_body, "base below its planned height"
        )
