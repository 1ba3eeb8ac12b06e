"""The dry-run starts the robot in the pose its load gives (the retarget's plan), on its planned stance, and
commands the first frame's (sag-compensated) goals from there."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from keyrobot.motion import load_motion
from keyrobot.robot_config import load_robot_config
from keyrobot.safety.runner import _first_frame_qpos, expected_first_pose, initial_qpos
from keyrobot.safety.scene import build_scene


@pytest.fixture(scope="module")
def chair_sit(shipped_pipeline):
    _, robot_path, _ = shipped_pipeline("op3/chair_sit")
    motion = load_motion(robot_path, kind="robot")
    config = load_robot_config("op3")
    return motion, build_scene(config, motion.metadata.get("scene"), 0.8)


def _soles(scene, qpos: np.ndarray) -> np.ndarray:
    data = mujoco.MjData(scene.model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(scene.model, data)
    ids = [mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_SITE, s) for s in ("l_sole", "r_sole")]
    return np.array([data.site_xpos[i][:2] for i in ids])


def _pose_qpos(scene, motion, joints: np.ndarray) -> np.ndarray:
    order = [motion.joint_names.index(n) for n in scene.joint_names]
    return _first_frame_qpos(scene, joints[order], motion.root_position[0], motion.root_orientation[0])


def test_the_robot_starts_on_its_planned_stance_in_the_loaded_pose(chair_sit):
    motion, scene = chair_sit
    assert motion.metadata["sag_compensation"]["planned_joint_positions"]
    start = initial_qpos(scene, motion, "first_frame")
    planned = _soles(scene, _pose_qpos(scene, motion, expected_first_pose(motion)))
    commanded = _soles(scene, _pose_qpos(scene, motion, motion.joint_positions[0]))
    placed = _soles(scene, start.qpos)
    # the placement only moves the base vertically: the soles are where the plan has them
    assert np.abs(placed - planned).max() < 5e-4
    # the pre-bent commanded pose reaches elsewhere (what the start used to be: 7.3 mm narrower)
    assert np.abs(commanded - planned).max() > 3e-3
    # the servos are commanded the first frame's goals, not the pose they are placed in
    order = [motion.joint_names.index(n) for n in scene.joint_names]
    np.testing.assert_allclose(start.pose, motion.joint_positions[0, order])


def test_without_sag_compensation_the_goals_are_the_pose(chair_sit):
    motion, _ = chair_sit
    first = motion.joint_positions[0]
    metadata = {k: v for k, v in motion.metadata.items() if k != "sag_compensation"}
    np.testing.assert_array_equal(expected_first_pose(dataclasses.replace(motion, metadata=metadata)), first)
    broken = {**metadata, "sag_compensation": {"planned_joint_positions": [[float("nan")] * len(first)]}}
    np.testing.assert_array_equal(expected_first_pose(dataclasses.replace(motion, metadata=broken)), first)
