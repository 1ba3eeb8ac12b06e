"""The slip check's drift measure: the material point of a contact body under its centre of pressure, so a
body rolling on its contact (a sole about its toe, a thigh over a seat edge) does not slip and a sliding one
does, and a torso turning above a seated body moves no contact."""

from __future__ import annotations

import motions as M  # noqa: N812
import numpy as np

from keyrobot.safety.checks.contacts import Slip, _drift_of_material_point
from keyrobot.safety.context import Context
from keyrobot.safety.runner import simulate
from keyrobot.safety.scene import build_scene
from keyrobot.safety.thresholds import load_thresholds


def dragged_foot(config, roll: float = 0.3):
    """Swing the right leg out (hip roll, the ankle keeping the sole flat) while the plan keeps the right foot
    on the ground and the left sole fixed: the planned right-foot contact is dragged sideways."""
    _, start, goal = M._posed(config, r_hip_roll=-roll, r_ank_roll=roll)
    return M.feet_fixed_motion(config, M._blend(start, goal, 1.5, hold=0.5))


def _about_y(angles: np.ndarray) -> np.ndarray:
    c, s = np.cos(angles), np.sin(angles)
    rot = np.zeros((len(angles), 3, 3))
    rot[:, 0, 0], rot[:, 0, 2], rot[:, 1, 1], rot[:, 2, 0], rot[:, 2, 2] = c, s, 1.0, -s, c
    return rot


def test_a_cylinder_rolling_on_the_floor_does_not_slip():
    radius, angles = 0.02, np.linspace(0.0, 1.0, 200)  # rolls 20 mm along +x
    pos = np.column_stack([radius * angles, np.zeros_like(angles), np.full_like(angles, radius)])
    cop = pos - [0.0, 0.0, radius]  # the contact point right under the axis
    drift = _drift_of_material_point(pos, _about_y(angles), cop, np.ones(len(angles), bool))
    assert drift.max() < 1e-4  # the 20 mm the axis travelled are rolling, not slip


def test_a_sliding_body_slips_by_its_travel():
    n = 100
    pos = np.column_stack([np.linspace(0.0, 0.008, n), np.zeros(n), np.full(n, 0.02)])
    cop = pos - [0.0, 0.0, 0.02]
    drift = _drift_of_material_point(pos, _about_y(np.zeros(n)), cop, np.ones(n, bool))
    assert abs(drift[-1] - 0.008) < 1e-9


def test_a_body_turning_about_its_contact_point_does_not_slip_while_a_far_point_swings():
    """A point fixed on the turning body 60 mm above its axis swings ~13 mm when it turns 0.14 rad about its
    resting contact (a torso straightening above thighs on a seat: what a torso-fixed seat site counted as
    slip); the contact's material point stays."""
    angles = np.linspace(0.0, 0.14, 100)
    contact = np.array([0.05, 0.0, 0.125])
    rot = _about_y(angles)
    lever = np.array([0.0, 0.0, -0.03])
    pos = contact - np.einsum("nij,j->ni", rot, lever)  # keeps the contact point fixed in the world
    far = pos + np.einsum("nij,j->ni", rot, [0.0, 0.0, 0.06])
    assert np.linalg.norm(far[-1, :2] - far[0, :2]) > 0.01
    drift = _drift_of_material_point(pos, rot, np.tile(contact, (len(angles), 1)), np.ones(len(angles), bool))
    assert drift.max() < 1e-6


def test_a_foot_dragged_on_a_slippery_floor_fires_slip(op3):
    """The slip check firing on a real slide: the right leg swung out while the plan keeps its foot on the
    floor, on a floor (and soles) of friction 0.15. With the soles' friction 1.0 the same drag tips the robot
    over its left foot instead (balance fails, the sole holds): the dry-run's contacts do not creep."""
    motion = dragged_foot(op3)
    thresholds = load_thresholds(op3.section("safety"), None, str(op3.path))
    results = {}
    for friction in (1.0, 0.15):
        scene = build_scene(op3, motion.metadata.get("scene"))
        scene.model.geom_friction[:, 0] = friction
        trace = simulate(scene, motion, op3, settle=thresholds.settle_time, tail=thresholds.tail_time)
        results[friction] = Slip().evaluate(Context(trace, scene, motion, op3, thresholds))
    slippery, normal = results[0.15], results[1.0]
    assert not slippery.passed and slippery.where == "r_foot/ground" and slippery.worst > 0.005
    assert normal.worst < 0.005
