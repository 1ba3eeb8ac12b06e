"""Small vector products used in per-frame code, cheaper than numpy's general routines on small arrays."""

from __future__ import annotations

import numpy as np


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (broadcast); a few times faster than ``np.cross`` on small arrays (no axis
    handling), with the same arithmetic."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    parts = (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)
    return np.concatenate([part[..., None] for part in parts], axis=-1)
