"""keyrobot.vectors.cross is numpy's cross product over the last axis, broadcasting like it."""

from __future__ import annotations

import numpy as np

from keyrobot.vectors import cross


def test_cross_is_numpys_cross_product_with_broadcasting() -> None:
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(5, 1, 3)), rng.normal(size=(4, 3))
    np.testing.assert_allclose(cross(a, b), np.cross(a, b), rtol=0, atol=1e-15)
    assert cross(a, b).shape == (5, 4, 3)
    np.testing.assert_array_equal(cross(np.eye(3)[0], np.eye(3)[1]), np.eye(3)[2])  # x cross y = z
