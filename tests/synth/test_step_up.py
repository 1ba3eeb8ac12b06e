"""Stepping up onto a box on the OP3's own body: the weight shifts before the trailing heel rises, and the
swing feet stay low over a low box (keyrobot/planning/planner.py, ``_weight_shift`` and ``_pitch_cover``)."""

from __future__ import annotations

import numpy as np

from keyrobot.character.rotations import quat_to_matrix
from keyrobot.planning.balance import margin
from keyrobot.planning.support import support_polygon

HEEL_UP = 0.02
"""[rad] a foot pitched more than this (heel up) stands on its ball only."""


def _foot_pitch_and_com(syn, side: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Heel lift (T,) [rad], ankle positions (T, 3) and CoM (T, 3) [m] of a synthesised motion."""
    sk, tr = syn.skeleton, syn.trajectory
    R_root = quat_to_matrix(tr.quat)
    tf = sk.forward_kinematics(tr.q, tr.root, R_root)
    si = sk.segment_index(f"{side}_foot")
    R_foot = tf.rotations[:, si]
    pitch = np.arctan2(-R_foot[:, 2, 0], R_foot[:, 0, 0])  # about the foot's y axis: + lifts the heel
    return pitch, tf.positions[:, si], sk.center_of_mass(tr.q, tr.root, R_root)


def test_the_trailing_heel_rises_only_once_the_com_is_over_its_ball_and_the_box_foot(synthesized) -> None:
    """Between the lead foot's touchdown on the box and the trailing foot's lift-off both feet stand; on
    every frame on which the trailing heel is up, the CoM is inside the polygon of the trailing ball and
    the box foot (what carries the robot then). Interpolating the heel lift and the weight shift together
    raised the heel with the CoM 44 mm behind the ball: the dry-run fell backwards."""
    syn = synthesized("op3/box_step_up")
    names = [kp.name for kp in syn.keyposes]
    first_td = names.index("touchdown")
    second_prep = names.index("preparation", first_td)
    td, prep = syn.keyposes[first_td], syn.keyposes[second_prep]
    lead, trailing = td.effector, prep.effector
    # the scene is symmetric: which foot leads is the planner's choice (it has been either)
    assert {lead, trailing} == {"l_foot", "r_foot"}
    assert prep.lifts[trailing] > 0.1  # the trailing foot does rise on its ball
    pitch, _, com = _foot_pitch_and_com(syn, trailing[0])
    frames = np.arange(round(td.time * syn.motion.fps), round(prep.time * syn.motion.fps) + 1)
    lifted = frames[pitch[frames] > HEEL_UP]
    assert len(lifted) > 10
    contacts = [td.contacts[lead], td.contacts[trailing]]
    worst = min(
        float(margin(support_polygon(contacts, syn.skeleton, {trailing: float(pitch[f])}), com[f, :2]))
        for f in lifted
    )
    assert worst >= 0.0, f"the CoM is {-1e3 * worst:.1f} mm outside the ball-and-box-foot polygon"


def test_the_lead_foot_stays_low_over_a_low_box(synthesized) -> None:
    """The lead foot's ankle clears the 0.04 m box without rising more than 0.05 m above its landing
    height (a constant +/-0.3 rad pitch allowance at the very ends of the swing lifted it 0.12 m more)."""
    syn = synthesized("op3/box_step_up")
    td = next(kp for kp in syn.keyposes if kp.name == "touchdown")
    lead = td.effector
    _, ankle, _ = _foot_pitch_and_com(syn, lead[0])
    landing = float(ankle[round(td.time * syn.motion.fps), 2])
    peak = float(ankle[: round(td.time * syn.motion.fps) + 1, 2].max())
    assert peak - landing < 0.05, f"the {lead} ankle rises {1e3 * (peak - landing):.0f} mm above its landing"
