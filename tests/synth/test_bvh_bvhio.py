"""The BVH export read back by an independent parser (bvhio) reproduces our forward kinematics.

Blender and MotionBuilder cannot run here; bvhio applies the declared channel order and offsets the
way a DCC tool does, so agreement to a micrometre at every joint checks hierarchy, offsets,
rotation order, units and the z-up -> Y-up mapping in one go.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from keyrobot.character import Skeleton
from keyrobot.character.bvh import write_bvh
from keyrobot.planning.scenario import load_scenario
from keyrobot.planning.synthesize import synthesize

bvhio = pytest.importorskip("bvhio")


@pytest.mark.parametrize("scenario", ["chair_sit", "box_step_up", "op3/bicycle_mount"])  # op3: a hip composed yaw, roll, pitch
def test_bvhio_world_positions_match_forward_kinematics(tmp_path: Path, scenario: str) -> None:
    motion = synthesize(load_scenario(scenario)).motion
    skeleton = Skeleton.from_metadata(motion.metadata["character"])
    path = tmp_path / "m.bvh"
    write_bvh(
        path, skeleton, motion.joint_positions, motion.root_position, motion.root_orientation, 1 / motion.fps
    )
    transforms = skeleton.forward_kinematics(
        motion.joint_positions, motion.root_position, motion.root_orientation
    )

    bvh = bvhio.readAsBvh(str(path))
    assert bvh.FrameCount == motion.num_frames
    assert bvh.FrameTime == pytest.approx(1 / motion.fps)
    root = bvhio.readAsHierarchy(str(path))
    names = [joint.Name for joint, _, _ in root.layout()]
    assert set(names) == set(transforms.names)
    worst = 0.0
    for frame in np.linspace(0, motion.num_frames - 1, 7).astype(int):
        root.loadPose(int(frame))
        for joint, _, _ in root.layout():
            ours = transforms.positions[frame, transforms.names.index(joint.Name)]
            ours_y_up = np.array(
                [ours[1], ours[2], ours[0]]
            )  # keyrobot (x fwd, y left, z up) -> BVH (X, Y up, Z)
            worst = max(worst, float(np.linalg.norm(np.array(joint.PositionWorld) - ours_y_up)))
    assert worst < 1e-5
