"""Velocity limits from the torque budget: the MJCF's joint damping costs torque at speed."""

from __future__ import annotations

import numpy as np
import pytest

from keyrobot.retarget.torque_speed import (
    BUDGET_FRACTION,
    FLOOR_FRACTION,
    INERTIA_FRACTION,
    torque_speed_limits,
)

V_MAX, A_MAX, DAMPING, ARMATURE, BUDGET = 3.37, 20.0, 1.084, 0.045, 2.475


def limits(holding: list[float], damping: float = DAMPING) -> np.ndarray:
    return torque_speed_limits(
        np.full(len(holding), V_MAX),
        np.full(len(holding), A_MAX),
        np.array([holding]),
        np.full(len(holding), damping),
        np.full(len(holding), ARMATURE),
        BUDGET,
    )[0]


def test_an_unloaded_joint_may_turn_as_fast_as_the_budget_less_its_inertia_reserve_allows() -> None:
    expected = (BUDGET - INERTIA_FRACTION * ARMATURE * A_MAX) / DAMPING
    assert limits([0.0])[0] == pytest.approx(expected)
    assert expected < V_MAX  # the OP3's damping binds below its 3.37 rad/s


def test_a_load_takes_its_share_and_the_floor_keeps_a_loaded_joint_moving() -> None:
    free, half, full = limits([0.0, 1.0, -3.0])
    assert half == pytest.approx(free - 1.0 / DAMPING)
    assert full == pytest.approx(FLOOR_FRACTION * V_MAX)  # the sign of the load does not matter


def test_an_undamped_joint_keeps_its_own_limit() -> None:
    assert limits([0.0, 2.0], damping=0.0).tolist() == [V_MAX, V_MAX]


def test_the_op3_swing_knee_of_box_step_up_stays_under_the_torque_speed_limit(shipped_pipeline) -> None:
    """Before, the swing knee reached 2.4 rad/s (its own limit is 3.37): 3.17 of 3.3 N m in the dry-run."""
    from keyrobot.motion import load_motion

    _, robot_path, _ = shipped_pipeline("op3/box_step_up")
    motion = load_motion(robot_path)
    planned = np.asarray(motion.metadata["sag_compensation"]["planned_joint_positions"])
    unloaded = (BUDGET_FRACTION * 3.3 - INERTIA_FRACTION * ARMATURE * A_MAX) / DAMPING
    for name in ("l_knee", "r_knee"):
        q = planned[:, motion.joint_names.index(name)]
        speed = np.abs(np.diff(q)) * motion.fps
        assert speed.max() <= 1.01 * unloaded, (name, float(speed.max()))
