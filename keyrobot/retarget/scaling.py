"""Character-to-robot scale: one factor for the root trajectory, contact targets and scene.

``scale = robot leg length / character leg length``, both measured from the hip centre
to the sole with straight legs (robot: vertical distance between two configured sites at
the model's zero pose; character: ``Dimensions.standing_root_height`` of its skeleton).
Positions scale about the world origin, so the ground stays at z = 0.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from keyrobot.errors import RetargetError

if TYPE_CHECKING:
    from keyrobot.scene import Scene


def leg_length_scale(robot_leg_length: float, character_leg_length: float) -> float:
    """Robot metres per character metre from the two leg lengths [m]."""
    if not (robot_leg_length > 0 and character_leg_length > 0):
        raise RetargetError(
            f"cannot scale by leg length: robot leg {robot_leg_length:.4f} m, character leg "
            f"{character_leg_length:.4f} m (both must be > 0; check retarget.leg_sites)"
        )
    return robot_leg_length / character_leg_length


def rebuild_scene(scene: dict[str, Any]) -> Scene:
    """The :class:`~keyrobot.scene.Scene` of a motion's ``metadata["scene"]`` (geoms and targets recomputed)."""
    from keyrobot.errors import InputError
    from keyrobot.scene import scene_from_dict

    try:
        return scene_from_dict(scene)
    except (InputError, KeyError, TypeError) as error:
        raise RetargetError(f"the motion's metadata 'scene' cannot be rebuilt for scaling: {error}") from None


def scale_scene(scene: dict[str, Any], scale: float, rebuilt: Scene) -> dict[str, Any]:
    """The scene dict (docs/interfaces.md) rebuilt and scaled by ``scale`` about the world origin.

    Uses ``keyrobot.scene``: object positions, length parameters, geoms and targets all
    scale; yaw and normals do not. ``rebuilt``: :func:`rebuild_scene` of ``scene`` (the caller keeps it for
    the scene's targets).
    """
    from keyrobot.errors import InputError

    try:
        scaled = (rebuilt if scale == 1.0 else rebuilt.scale(scale)).to_dict()
    except (InputError, KeyError, TypeError) as error:
        raise RetargetError(f"the motion's metadata 'scene' cannot be rebuilt for scaling: {error}") from None
    scaled["scale"] = float(scene.get("scale", 1.0)) * scale
    return scaled


def scale_positions(p_world: np.ndarray, scale: float) -> np.ndarray:
    """Positions (..., 3) [m] scaled about the world origin."""
    return np.asarray(p_world, dtype=float) * scale
