"""Where the twin's robot starts: the dry-run's own scene and start states, stated by name.

``stand``: the MJCF's ``stand`` key frame resting on the floor (at the motion's start place when a
motion is given); ``first_frame``: the motion's first frame resting on the floor, and on a seat when
the motion starts seated; ``seated``: the same, refused unless the first frame rests on a scene object.
The scene and the placement are ``keyrobot.safety``'s (``build_scene``, ``initial_qpos``), so the twin
stands where the dry-run stood.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from keyrobot.errors import InputError
from keyrobot.motion import Motion, load_motion
from keyrobot.robot_config import RobotConfig
from keyrobot.safety.runner import initial_qpos, rest_on_floor
from keyrobot.safety.scene import Scene, build_scene
from keyrobot.safety.thresholds import load_thresholds

STARTS = ("stand", "first_frame", "seated")


def twin_scene(config: RobotConfig, motion: Motion | None) -> Scene:
    """The dry-run's scene for ``motion`` (its objects, the dry-run's floor friction), or the floor alone."""
    thresholds = load_thresholds(config.section("safety"), {}, str(config.path))
    scene = motion.metadata.get("scene") if motion is not None else None
    return build_scene(config, scene, thresholds.floor_friction)


def load_scene_motion(path: str | Path | None) -> Motion | None:
    """The motion named by ``--scene`` (a robot motion), or None."""
    return None if path is None else load_motion(Path(path), kind="robot")


def starts_seated(motion: Motion) -> bool:
    """True when the motion's first frame rests an effector on a scene object other than the ground."""
    targets = np.asarray(motion.contact_targets)[0]
    return any(t >= 0 and motion.target_names[t] != "ground" for t in targets)


def start_qpos(scene: Scene, motion: Motion | None, start: str) -> np.ndarray:
    """The initial ``qpos`` of the twin for a start name (``STARTS``)."""
    if start not in STARTS:
        raise InputError(f"--start {start!r} is unknown; allowed: {', '.join(STARTS)}")
    if motion is None:
        if start != "stand":
            raise InputError(f"--start {start} needs --scene MOTION.npz (the motion gives the pose)")
        if scene.stand_qpos is None:
            raise InputError(
                "--start stand needs a 'stand' keyframe in the robot MJCF or a [retarget.joints] mapping"
            )
        data = mujoco.MjData(scene.model)
        return rest_on_floor(scene, data, scene.stand_qpos.copy(), True).qpos
    if start == "seated" and not starts_seated(motion):
        raise InputError(
            "--start seated: the scene motion's first frame rests on no scene object (no seat); "
            "use --start stand or first_frame"
        )
    return initial_qpos(scene, motion, "stand" if start == "stand" else "first_frame").qpos
