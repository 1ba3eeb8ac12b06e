"""Skeleton, forward kinematics, effector frames, centre of mass, limb IK."""

from __future__ import annotations

import numpy as np
import pytest

from keyrobot.character import EFFECTOR_NAMES, Skeleton, knee_angle, leg_ik_pose, planar_limb_ik
from keyrobot.character.rotations import (
    euler_to_matrix,
    matrix_to_euler,
    matrix_to_quat,
    quat_slerp,
    quat_to_matrix,
    rot_y,
)
from keyrobot.errors import InputError


def _stand(sk: Skeleton, T: int = 1):
    q = sk.neutral(T)
    p = np.tile([0.0, 0.0, sk.dims.standing_root_height], (T, 1))
    quat = np.tile([1.0, 0, 0, 0], (T, 1))
    return q, p, quat


def test_proportions_follow_winter_ratios():
    sk = Skeleton.from_height(1.70)
    fr = sk.effector_frames(*_stand(sk))
    assert fr["l_hip"].position[0, 2] == pytest.approx(0.530 * 1.70)
    assert fr["l_knee"].position[0, 2] == pytest.approx(0.285 * 1.70)
    assert fr["l_shoulder"].position[0, 2] == pytest.approx(0.818 * 1.70)
    assert fr["l_heel"].position[0, 2] == pytest.approx(0.0, abs=1e-12)
    tip = fr["l_toe_tip"].position[0, 0] - fr["l_heel"].position[0, 0]
    assert tip == pytest.approx(0.152 * 1.70)
    upper = (
        fr["l_shoulder"].position[0]
        - sk.forward_kinematics(*_stand(sk)).positions[0, sk.segment_index("l_forearm")]
    )
    assert np.linalg.norm(upper) == pytest.approx(0.186 * 1.70)


def test_joint_names_and_metadata_round_trip():
    sk = Skeleton.from_height(1.62)
    assert len(sk.joint_names) == len(set(sk.joint_names)) == 35
    for name in (
        "l_hip_flex",
        "l_hip_abd",
        "l_hip_rot",
        "l_knee",
        "l_ank_flex",
        "l_toe",
        "neck_rot",
        "r_elbow",
    ):
        assert name in sk.joint_names
    again = Skeleton.from_metadata({"height": 1.62})
    assert again.joint_names == sk.joint_names
    assert again.dims == sk.dims
    assert np.all(sk.lower < sk.upper)


def test_bad_height_rejected():
    with pytest.raises(InputError, match="height"):
        Skeleton.from_height(0.3)


def test_center_of_mass_height_and_mass_sum():
    sk = Skeleton.from_height(1.80)
    com = sk.center_of_mass(*_stand(sk))
    assert 0.54 * 1.80 < com[0, 2] < 0.58 * 1.80
    assert abs(com[0, 1]) < 1e-12
    assert sum(s.mass_fraction for s in sk.segments) == pytest.approx(1.0)


def test_fk_vectorised_matches_frame_by_frame():
    sk = Skeleton.from_height(1.70)
    rng = np.random.default_rng(1)
    T = 7
    q = rng.uniform(-1, 1, (T, len(sk.joint_names)))
    p = rng.normal(size=(T, 3))
    quat = rng.normal(size=(T, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    batch = sk.forward_kinematics(q, p, quat)
    for t in range(T):
        one = sk.forward_kinematics(q[t : t + 1], p[t : t + 1], quat[t : t + 1])
        np.testing.assert_allclose(one.positions[0], batch.positions[t], atol=1e-12)
    # A knee flexion of +90 deg swings the shank backwards (-x).
    q = sk.neutral(1)
    q[0, sk.joint_index("l_knee")] = np.pi / 2
    tf = sk.forward_kinematics(q, [[0, 0, 1.0]], [[1, 0, 0, 0]])
    ankle = tf.positions[0, sk.segment_index("l_foot")] - tf.positions[0, sk.segment_index("l_shank")]
    np.testing.assert_allclose(ankle, [-sk.dims.shank, 0, 0], atol=1e-12)


def test_effector_frames_cover_the_documented_names():
    sk = Skeleton.from_height(1.70)
    fr = sk.effector_frames(*_stand(sk, 3))
    assert set(fr) == set(EFFECTOR_NAMES)
    for f in fr.values():
        assert f.position.shape == (3, 3) and f.rotation.shape == (3, 3, 3)
    with pytest.raises(InputError, match="l_foot"):
        sk.effector_frames(*_stand(sk), names=["left_foot"])


def test_knee_angle_from_three_lengths_hand_computed():
    # 3-4-5 triangle: the interior angle is 90 deg, so the flexion is 90 deg.
    assert knee_angle(3.0, 4.0, 5.0) == pytest.approx(np.pi / 2)
    assert knee_angle(0.4, 0.4, 0.8) == pytest.approx(0.0)
    # Equilateral: interior 60 deg, flexion 120 deg.
    assert knee_angle(0.4, 0.4, 0.4) == pytest.approx(2 * np.pi / 3)


def test_leg_ik_reaches_a_random_foot_pose():
    sk = Skeleton.from_height(1.70)
    rng = np.random.default_rng(2)
    T = 40
    q = rng.uniform(-0.5, 0.5, (T, len(sk.joint_names)))
    q[:, sk.joint_index("l_knee")] = rng.uniform(0.1, 2.0, T)
    p = rng.normal(size=(T, 3))
    quat = rng.normal(size=(T, 4))
    tf = sk.forward_kinematics(q, p, quat / np.linalg.norm(quat, axis=1, keepdims=True))
    i = sk.segment_index
    sol = leg_ik_pose(tf.rotations[:, 0], tf.positions[:, i("l_thigh")], tf.positions[:, i("l_foot")],
                      tf.rotations[:, i("l_foot")], sk.dims.thigh, sk.dims.shank)  # fmt: skip
    np.testing.assert_allclose(sol.angles[:, 3], q[:, sk.joint_index("l_knee")], atol=1e-9)
    q2 = q.copy()
    q2[:, sk.joint_index("l_hip_flex") : sk.joint_index("l_hip_flex") + 6] = sol.angles
    tf2 = sk.forward_kinematics(q2, p, quat / np.linalg.norm(quat, axis=1, keepdims=True))
    np.testing.assert_allclose(tf2.positions[:, i("l_foot")], tf.positions[:, i("l_foot")], atol=1e-9)
    np.testing.assert_allclose(tf2.rotations[:, i("l_foot")], tf.rotations[:, i("l_foot")], atol=1e-9)


def test_planar_arm_ik_reaches_and_bends_toward_the_pole():
    sk = Skeleton.from_height(1.70)
    d = sk.dims
    q, p, quat = _stand(sk)
    tf = sk.forward_kinematics(q, p, quat)
    i = sk.segment_index
    target = tf.positions[:, i("l_upperarm")] + np.array([[0.35, 0.05, -0.2]])
    pole = np.array([[-1.0, 0.3, -0.5]])
    sol = planar_limb_ik(tf.rotations[:, i("thorax")], tf.positions[:, i("l_upperarm")], target,
                         d.upper_arm, d.forearm + d.palm, pole, -1.0)  # fmt: skip
    q[:, sk.dof_slice("l_upperarm")] = sol.angles[:, :3]
    q[:, sk.dof_slice("l_forearm")] = sol.angles[:, 3:]
    fr = sk.effector_frames(q, p, quat, names=["l_hand"])
    np.testing.assert_allclose(fr["l_hand"].position, target, atol=1e-9)
    assert sol.angles[0, 3] < 0  # elbow flexion is negative about +y
    elbow = sk.forward_kinematics(q, p, quat).positions[0, i("l_forearm")]
    assert elbow[0] < tf.positions[0, i("l_upperarm"), 0] + 0.35  # elbow stays behind the hand


def test_quat_to_matrix_is_scipys_arithmetic():
    """quat_to_matrix reproduces scipy's Rotation.from_quat(...).as_matrix() bit for bit (the planner's
    outputs were computed with it), normalising first and refusing a zero quaternion as it does."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(11)
    q = rng.normal(size=(5000, 4))
    expected = Rotation.from_quat(q, scalar_first=True).as_matrix()
    assert np.array_equal(quat_to_matrix(q), expected)
    assert np.array_equal(quat_to_matrix(q[0]), expected[0])
    with pytest.raises(ValueError):
        quat_to_matrix(np.zeros(4))


def test_matrix_to_quat_of_rotations_is_scipys_arithmetic():
    """matrix_to_quat(orthonormal=True) reproduces scipy's from_matrix(assume_valid=True).as_quat(canonical=True)
    bit for bit, signs of zero included, on random rotations and the half turns where the branch changes."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(12)
    R = euler_to_matrix(rng.uniform(-4, 4, (5000, 3)), "zyx")
    turns = [euler_to_matrix(np.array(a, float), "zyx") for a in
             ([0, 0, 0], [np.pi, 0, 0], [0, np.pi, 0], [0, 0, np.pi], [np.pi / 2, 0, 0], [0, 0, -np.pi / 2])]  # fmt: skip
    R = np.concatenate([R, np.stack(turns), rot_y(np.linspace(-np.pi, np.pi, 401))])
    expected = Rotation.from_matrix(R, assume_valid=True).as_quat(canonical=True, scalar_first=True)
    got = matrix_to_quat(R, orthonormal=True)
    assert np.array_equal(got, expected) and np.array_equal(np.signbit(got), np.signbit(expected))
    assert np.array_equal(matrix_to_quat(R[7], orthonormal=True), expected[7])


def test_rotation_helpers_round_trip():
    rng = np.random.default_rng(3)
    for order in ("yxz", "xyz", "zxy", "yx", "y"):
        a = rng.uniform(-1.2, 1.2, (20, len(order)))
        np.testing.assert_allclose(matrix_to_euler(euler_to_matrix(a, order), order), a, atol=1e-12)
    R = euler_to_matrix(rng.uniform(-3, 3, (20, 3)), "zyx")
    np.testing.assert_allclose(quat_to_matrix(matrix_to_quat(R)), R, atol=1e-12)
    q0, q1 = matrix_to_quat(rot_y(0.0)), matrix_to_quat(rot_y(1.0))
    np.testing.assert_allclose(quat_to_matrix(quat_slerp(q0, q1, 0.25)), rot_y(0.25), atol=1e-12)
