"""The slip check's drift measure: the material point of a contact body under its centre of pressure, so a
body rolling on its contact (a sole about its toe, a thigh over a seat edge) does not slip and a sliding one
does, and a torso turning above a seated body moves no contact."""

from __future__ import annotations

import numpy as np

from keyrobot.safety.checks.contacts import _drift_of_material_point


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
