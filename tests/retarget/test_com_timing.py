"""Weight shifts the servos and the feet can follow: the retimed CoM's acceleration keeps the ZMP near it
(keyrobot/retarget/com_timing.py), a foot about to lift off is unloaded first and a foot that has just landed
is loaded gradually (compliance.support_shares)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from keyrobot.motion import load_motion
from keyrobot.retarget.com_timing import GRAVITY, ZMP_SHARE, com_acceleration_limit
from keyrobot.retarget.compliance import MIN_SHARE, support_shares
from keyrobot.retarget.config import load_retarget_config
from keyrobot.retarget.pipeline import COM_CHECK_SLACK
from keyrobot.robot_config import load_robot_config


def test_the_acceleration_bound_is_the_zmp_share_of_the_margin() -> None:
    bound = com_acceleration_limit(np.array([0.25, 0.5]), 0.02)
    np.testing.assert_allclose(bound * np.array([0.25, 0.5]) / GRAVITY, ZMP_SHARE * 0.02)


def test_a_support_is_unloaded_before_it_lifts_off_and_only_then() -> None:
    times = np.arange(300) * 0.01
    supporting = np.zeros((300, 2), bool)
    supporting[:200, 0] = True  # lifts off after frame 199
    supporting[:, 1] = True  # supports to the end: never unloaded
    share = support_shares(supporting, times, 0.5)
    assert share[199, 0] == pytest.approx(MIN_SHARE)
    assert np.all(share[:149, 0] == 1.0)  # before the 0.5 s ramp
    assert np.all(np.diff(share[140:200, 0]) <= 0)
    assert np.all(share[:, 1] == 1.0)
    # a short stance keeps its load over its first half
    short = np.zeros((300, 1), bool)
    short[:40, 0] = True
    assert np.all(support_shares(short, times, 0.5)[:20, 0] == 1.0)


def test_a_support_that_lands_takes_its_share_over_the_load_ramp_and_the_first_stance_at_once() -> None:
    times = np.arange(300) * 0.01
    supporting = np.zeros((300, 2), bool)
    supporting[100:, 0] = True  # lands at frame 100, supports to the end
    supporting[:, 1] = True  # supports from the start: loaded at once
    share = support_shares(supporting, times, 0.0, load=0.5)
    assert share[100, 0] == pytest.approx(MIN_SHARE)
    assert np.all(np.diff(share[100:151, 0]) >= 0) and np.all(share[150:, 0] == 1.0)
    assert np.all(share[:, 1] == 1.0)
    # a short stance is loaded over its first half only, and unloaded over its second
    short = np.zeros((300, 1), bool)
    short[100:140, 0] = True
    both = support_shares(short, times, 0.5, load=0.5)[:, 0]
    assert both[100] == pytest.approx(MIN_SHARE) and both[139] == pytest.approx(MIN_SHARE)
    assert both[119] == pytest.approx(1.0, abs=1e-2)


def test_the_retimed_step_up_accelerates_its_com_within_the_bound(shipped_pipeline) -> None:
    """Every output frame of op3/box_step_up: the horizontal CoM acceleration (finite differences of the planned
    pose's CoM) stays within the bound. Before, the look-ahead's pull moved
    the CoM 39 mm in 0.2 s ahead of the first lift-off (about 2 m/s^2 against 0.61)."""
    _, robot_path, _ = shipped_pipeline("op3/box_step_up")
    motion = load_motion(robot_path)
    config = load_robot_config("op3")
    model = mujoco.MjModel.from_xml_path(str(config.mjcf_path))
    data = mujoco.MjData(model)
    planned = np.asarray(motion.metadata["sag_compensation"]["planned_joint_positions"])
    qpos = np.hstack([motion.root_position, motion.root_orientation, planned])
    com = np.empty((len(qpos), 3))
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        com[t] = data.subtree_com[1]
    dt = np.diff(motion.times)
    velocity = np.diff(com[:, :2], axis=0) / dt[:, None]
    acceleration = np.abs(np.diff(velocity, axis=0) / dt[1:, None]).max(axis=1)  # per axis, as bounded
    bound = com_acceleration_limit(com[1:-1, 2], load_retarget_config(config).com_margin)
    worst = int(np.argmax(acceleration / bound))
    # the retiming bounds the PCHIP through the IK frames' CoM, then re-times the stretches where the output
    # frames' CoM (of the interpolated poses, measured here) exceeds that bound by more than COM_CHECK_SLACK
    # (pipeline._com_within_bound): they differed by up to 21 %, and by 58 % once a plan on the robot's own body
    # lifted its trailing swing from lift-off (OWN_BODY_SWING_REACH)
    assert acceleration[worst] <= 1.01 * COM_CHECK_SLACK * bound[worst], (
        f"{acceleration[worst]:.2f} m/s^2 at {motion.times[worst + 1]:.2f} s (bound {bound[worst]:.2f})"
    )
