"""Appendix A and B rules against hand-computed numbers."""

from __future__ import annotations

import numpy as np
import pytest

from keyrobot.character import knee_angle
from keyrobot.planning.rules import (
    ankle_from_ball,
    arc_length,
    beta_for_step,
    bezier,
    bezier_control,
    bezier_extreme,
    max_pelvis_height,
    pelvis_height,
    swing_ratio,
    swing_tangents,
)


def test_max_pelvis_height_pythagoras():
    # Hip 0.3 m ahead of the ankle horizontally, reach 0.5 m: sqrt(0.25 - 0.09) = 0.4 above the ankle.
    y = max_pelvis_height(np.array([0.3, 0.0]), np.array([0.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.1]), 0.5)
    assert y == pytest.approx(0.5)
    # A hip centre 0.05 m below the root raises the allowed root height by 0.05.
    y = max_pelvis_height(np.array([0.3, 0.0]), np.array([0.0, 0.0, -0.05]), np.array([0.0, 0.0, 0.1]), 0.5)
    assert y == pytest.approx(0.55)
    # Out of reach horizontally: no height works.
    assert max_pelvis_height(np.array([0.6, 0.0]), np.zeros(3), np.zeros(3), 0.5) == -np.inf


def test_pelvis_height_min_and_max_cases():
    # y_bar = max(previous, goal); the result is min(y_bar, y_LF, y_RF).
    assert pelvis_height(0.80, 0.90, [1.0, 0.95]) == pytest.approx(0.90)  # goal height binds
    assert pelvis_height(0.92, 0.50, [1.0, 0.95]) == pytest.approx(0.92)  # previous height binds
    assert pelvis_height(0.92, 0.90, [0.85, 0.95]) == pytest.approx(0.85)  # left foot binds
    assert pelvis_height(0.92, 0.90, [0.95, 0.70]) == pytest.approx(0.70)  # right foot binds


def test_tiptoe_raises_the_ankle_about_the_ball():
    # Ball at the origin, foot along +x, ankle 0.1 behind and 0.06 above the ball when flat.
    flat = ankle_from_ball(np.zeros(3), 0.0, 0.0, 0.1, 0.06)
    np.testing.assert_allclose(flat, [-0.1, 0.0, 0.06], atol=1e-12)
    lift = np.radians(30)
    up = ankle_from_ball(np.zeros(3), 0.0, lift, 0.1, 0.06)
    # Rotating (-0.1, 0, 0.06) by 30 deg heel-up about the ball's y axis.
    c, s = np.cos(lift), np.sin(lift)
    np.testing.assert_allclose(up, [-0.1 * c + 0.06 * s, 0.0, 0.1 * s + 0.06 * c], atol=1e-12)
    # The toe (tip-toe) limit is then higher than the heel one for a hip above and behind the ball.
    y_heel = max_pelvis_height(np.array([-0.1, 0.0]), np.zeros(3), flat, 0.8)
    y_toe = max_pelvis_height(np.array([-0.1, 0.0]), np.zeros(3), up, 0.8)
    assert y_toe > y_heel


def test_bezier_tangents_of_equation_9():
    foot_prep, hip_prep = np.array([0.0, 0.1, 0.0]), np.array([0.1, 0.1, 0.9])
    foot_td, hip_td = np.array([0.4, 0.1, 0.0]), np.array([0.3, 0.1, 0.9])
    v0, v1 = swing_tangents(foot_prep, hip_prep, foot_td, hip_td, alpha=0.2, beta=0.5)
    np.testing.assert_allclose(v0, [0.02, 0.0, 0.18])
    np.testing.assert_allclose(v1, [0.5 * -0.1 + 0.2 * -0.4, 0.0, 0.45])
    P = bezier_control(foot_prep, foot_td, v0, v1)
    np.testing.assert_allclose(P[1], [0.02, 0.1, 0.18])
    np.testing.assert_allclose(P[2], [0.27, 0.1, 0.45])


def test_beta_inverse_to_step_length_and_clipped():
    assert beta_for_step(0.4, 0.1, 0.05, 0.95) == pytest.approx(0.25)
    assert beta_for_step(0.2, 0.1, 0.05, 0.95) == pytest.approx(0.5)
    assert beta_for_step(0.05, 0.1, 0.05, 0.95) == pytest.approx(0.95)
    assert beta_for_step(10.0, 0.1, 0.05, 0.95) == pytest.approx(0.05)


def test_extreme_point_is_the_highest_point():
    # Symmetric arch: z control values 0, 1, 1, 0 -> z(s) = 3 s (1 - s); maximum 0.75 at s = 0.5.
    P = np.array([[0.0, 0, 0], [0.0, 0, 1], [1.0, 0, 1], [1.0, 0, 0]])
    s = bezier_extreme(P)
    assert s == pytest.approx(0.5)
    assert bezier(P, s)[2] == pytest.approx(0.75)
    # Asymmetric: z = 0, 0.9, 0.3, 0 -> dz/ds = 0 at s = (2 - sqrt(6) / 3 ... solve numerically by hand:
    P = np.array([[0.0, 0, 0], [0.0, 0, 0.9], [1.0, 0, 0.3], [1.0, 0, 0]])
    a, b, c = 0.9, -0.6, -0.3  # z1-z0, z2-z1, z3-z2
    roots = np.roots([a - 2 * b + c, 2 * (b - a), a])
    s_hand = float(roots[(roots > 0) & (roots < 1)][0])
    assert bezier_extreme(P) == pytest.approx(s_hand)
    ss = np.linspace(0, 1, 10001)
    assert bezier(P, s_hand)[2] == pytest.approx(bezier(P, ss)[:, 2].max(), abs=1e-8)


def test_t_sw_is_the_arc_length_ratio():
    # A straight, evenly parameterised curve: arc length = chord, ratio = s.
    P = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0], [3.0, 0, 0]])
    assert arc_length(P) == pytest.approx(3.0)
    assert swing_ratio(P, 0.25) == pytest.approx(0.25)
    # The symmetric arch: the extreme point halves the arc by symmetry.
    P = np.array([[0.0, 0, 0], [0.0, 0, 1], [1.0, 0, 1], [1.0, 0, 0]])
    assert swing_ratio(P, bezier_extreme(P)) == pytest.approx(0.5)


def test_knee_angle_three_lengths():
    assert knee_angle(0.42, 0.42, 0.84) == pytest.approx(0.0)
    # Thigh 0.4, shank 0.4, hip-ankle 0.4 * sqrt(2): a right angle at the knee.
    assert knee_angle(0.4, 0.4, 0.4 * np.sqrt(2)) == pytest.approx(np.pi / 2)


def test_closed_form_roots_are_those_of_np_roots() -> None:
    """bezier_extreme's quadratic roots in (0, 1), in closed form, are the real roots np.roots reports (near a
    double root, where rounding decides between a real pair and a complex one, it asks np.roots itself)."""
    from keyrobot.planning.rules import _real_roots

    rng = np.random.default_rng(7)
    for k in range(3000):
        a2, a1, a0 = rng.normal(size=3) * rng.choice([1.0, 1e-3, 1e-8], 3)
        if k % 5 == 0:  # a (nearly) double root
            a1 = float(np.sign(a1) * 2 * np.sqrt(abs(a2 * a0)) * (1 + rng.normal() * 1e-9)) * (a2 * a0 > 0) or a1
        if k % 7 == 0:
            a0 = 0.0
        expected = sorted(float(r.real) for r in np.roots([a2, a1, a0]) if abs(r.imag) < 1e-12 and 1e-9 < r.real < 1 - 1e-9)
        found = sorted(r for r in _real_roots(a2, a1, a0) if 1e-9 < r < 1 - 1e-9)
        assert len(found) == len(expected)
        np.testing.assert_allclose(found, expected, rtol=0, atol=1e-12)


def test_swing_parameter_curve_is_scipys_cubic_hermite() -> None:
    """The swing parameter's cubic Hermite (written out) gives scipy's CubicHermiteSpline values, inside the
    key times and extrapolated past them."""
    from scipy.interpolate import CubicHermiteSpline

    from keyrobot.planning.interpolate import _hermite

    rng = np.random.default_rng(3)
    for _ in range(200):
        x = np.cumsum(rng.uniform(0.05, 2.0, 3))
        y, slopes = [0.0, rng.uniform(0.1, 0.9), 1.0], [0.0, rng.uniform(0.0, 3.0), 0.0]
        t = np.concatenate([np.linspace(x[0] - 0.1, x[2] + 0.1, 57), x])
        np.testing.assert_allclose(_hermite(list(x), y, slopes, t), CubicHermiteSpline(x, y, slopes)(t), rtol=0, atol=1e-15)
    with pytest.raises(ValueError):
        _hermite([0.0, 1.0, 1.0], [0.0, 0.5, 1.0], [0.0, 1.0, 0.0], np.zeros(1))


def test_unwrapping_only_the_columns_that_jump_is_np_unwrap() -> None:
    """The interpolation unwraps only the joint columns that step by pi or more: the same array as np.unwrap."""
    from keyrobot.planning.interpolate import _unwrap_columns

    rng = np.random.default_rng(5)
    for _ in range(50):
        q = np.angle(np.exp(1j * np.cumsum(rng.normal(size=(300, 7)) * rng.choice([0.1, 1.0, 3.0], 7), axis=0)))
        q[:, 2] = np.pi * np.sign(rng.normal(size=300))  # steps of exactly 2 pi
        q[:, 4] = 0.1 * rng.normal(size=300)  # never jumps
        np.testing.assert_array_equal(_unwrap_columns(q), np.unwrap(q, axis=0))
    with_nan = np.zeros((5, 2))
    with_nan[2, 1] = np.nan
    np.testing.assert_array_equal(_unwrap_columns(with_nan), np.unwrap(with_nan, axis=0))
