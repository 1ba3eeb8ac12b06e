"""Unit tests: support-polygon margins, the scene builder, thresholds, the command stream in simulation."""

from __future__ import annotations

import math

import motions as M  # noqa: N812
import mujoco
import numpy as np
import pytest

from keyrobot.errors import ConfigError, MotionFormatError
from keyrobot.motion import save_motion
from keyrobot.safety import dry_run
from keyrobot.safety.checks.balance import NO_SUPPORT, polygon_margins
from keyrobot.safety.runner import simulate
from keyrobot.safety.scene import FLOOR, build_scene
from keyrobot.safety.thresholds import SPECS, Thresholds, load_thresholds

SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


@pytest.mark.parametrize(
    "query, expected",
    [
        ((0.5, 0.5), 0.5),
        ((0.9, 0.5), 0.1),
        ((1.5, 0.5), -0.5),
        ((2.0, 2.0), -math.sqrt(2)),
        ((0.5, -0.25), -0.25),
    ],
)
def test_polygon_margin_is_the_signed_distance(query, expected):
    margin = polygon_margins(SQUARE[None], np.ones((1, 4), bool), np.array([query]))[0]
    assert margin == pytest.approx(expected, abs=2e-3 * 1.0)
    assert margin >= expected - 1e-12  # the sampled support function never underestimates


def test_polygon_margin_ignores_invalid_points_and_reports_no_support():
    points = np.stack([np.vstack([SQUARE, [[5.0, 5.0]]])] * 2)
    valid = np.array([[True] * 4 + [False], [False] * 5])
    margins = polygon_margins(points, valid, np.array([[0.5, 0.5], [0.5, 0.5]]))
    assert margins[0] == pytest.approx(0.5, abs=2e-3)
    assert margins[1] == NO_SUPPORT


def test_scene_adds_floor_objects_and_sensors(op3):
    scene_meta = {
        "objects": [
            {
                "name": "chair",
                "geoms": [
                    {
                        "name": "chair/seat",
                        "type": "box",
                        "size": [0.1, 0.1, 0.01],
                        "pos": [0.3, 0, 0.1],
                        "friction": 0.6,
                    },
                    {
                        "name": "chair/leg",
                        "type": "cylinder",
                        "size": [0.01, 0.05],
                        "pos": [0.35, 0.05, 0.05],
                    },
                ],
            },
            {"name": "ground", "geoms": []},
        ]
    }
    scene = build_scene(op3, scene_meta, floor_friction=0.7)
    model = scene.model
    assert scene.targets == (FLOOR, "chair")
    seat = model.geom("chair/seat")
    assert seat.type[0] == mujoco.mjtGeom.mjGEOM_BOX and np.allclose(seat.size, [0.1, 0.1, 0.01])
    assert seat.friction[0] == pytest.approx(0.6)
    assert model.geom(FLOOR).friction[0] == pytest.approx(0.7)
    assert model.geom("chair/leg").type[0] == mujoco.mjtGeom.mjGEOM_CYLINDER
    assert len(scene.joint_names) == 20 and len(set(scene.actuator_ids)) == 20
    assert scene.mass == pytest.approx(3.147, abs=0.05)
    assert {"l_foot", "r_foot", "l_hand", "r_hand", "pelvis"} <= set(scene.effector_bodies)
    assert scene.bodies[scene.effector_bodies["l_foot"][0]] == model.body(model.site("l_sole").bodyid[0]).name


@pytest.mark.parametrize(
    "geom, message",
    [
        ({"type": "mesh", "size": [1]}, "allowed: box, capsule, cylinder"),
        ({"type": "box", "size": [0.1, 0.1]}, "needs 3 positive numbers"),
    ],
)
def test_scene_rejects_bad_geoms(op3, geom, message):
    with pytest.raises(MotionFormatError, match=message):
        build_scene(op3, {"objects": [{"name": "x", "geoms": [geom]}]})


def test_thresholds_defaults_table_and_overrides():
    assert Thresholds().max_torque == SPECS["max_torque"].default == 3.3
    loaded = load_thresholds({"max_torque": 3.0, "effector_bodies": {}}, {"slip": 0.05})
    assert loaded.max_torque == 3.0 and loaded.slip == 0.05
    with pytest.raises(ConfigError, match="unknown safety threshold 'torque'; allowed: "):
        load_thresholds({"torque": 1.0})
    with pytest.raises(ConfigError, match=r"'slip' is 5.0 m, allowed range \[0.0, 1.0\]"):
        load_thresholds({}, {"slip": 5.0})


def test_goals_are_held_between_command_instants(op3):
    motion = M.too_fast(op3)
    scene = build_scene(op3, None)
    trace = simulate(scene, motion, op3, rate_hz=125.0, timestep=0.002)
    steps_per_command = 4
    column = op3.joint_names.index("head_pan")
    changes = np.flatnonzero(np.diff(trace.ctrl[:, column]) != 0) + 1
    assert len(changes) > 5
    assert np.all(changes % steps_per_command == 0)  # goals change only on 8 ms command instants
    # settle: whole command periods, then the soft start's rows, one per period as play streams them
    assert trace.settle_rows == 62 and trace.ramp_rows == 64
    assert trace.t[0] == pytest.approx(-(62 + 64) / 125 + 0.002)


def test_command_delay_shifts_the_goals(op3):
    motion = M.too_fast(op3)
    scene = build_scene(op3, None)
    nominal = simulate(scene, motion, op3)
    delayed = simulate(scene, motion, op3, delay_cycles=2)
    assert np.array_equal(delayed.ctrl[8:], nominal.ctrl[:-8])


def test_single_frame_motion_runs(op3, tmp_path):
    motion = M.hold_stand(op3, seconds=0.0)
    assert motion.num_frames == 1
    report = dry_run(save_motion(motion, tmp_path / "one.npz"))
    assert report["verdict"] == "pass"
