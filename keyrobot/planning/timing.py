"""Key-pose timing: each interval lasts as long as its largest movement needs at a comfortable speed.

A minimum-jerk movement of amplitude D and duration T peaks at 1.875 D / T (Flash and
Hogan, J. Neurosci. 5(7), 1985); we choose T so that this peak equals the comfortable
speed: ``T = 1.875 D / v``, for the effectors (metres, ``speed``) and for the joints
(radians, ``joint_speed``), then clip into ``[min_duration, max_duration]``. Times are
rounded to the output frame grid so every key-pose falls on a frame.

A weight shift is also slow enough to stay quasi-static (ours): a minimum-jerk CoM shift of D over T
peaks at an acceleration of 5.77 D / T^2, which moves the centre of pressure (the ZMP of a CoM at height
h, cart-table model: a h / g) off the CoM's projection by 5.77 D h / (g T^2). Where only feet support
(the model has no seat or hand to take moments), T keeps that within
ZMP_SHARE of ``balance_margin``, so the margin the plan keeps is not eaten by the shift itself: the OP3's
first weight shift on op3/box_step_up (27 mm at 0.25 m) was given the 0.25 s minimum, which asks for
63 mm of ZMP offset; it now takes 0.51 s (15 mm).
"""

from __future__ import annotations

import numpy as np

from keyrobot.character.skeleton import Skeleton
from keyrobot.planning.keyposes import KeyPose
from keyrobot.planning.rules import arc_length
from keyrobot.planning.scenario import PlannerSettings

MIN_JERK_PEAK = 1.875
MIN_JERK_PEAK_ACCELERATION = 10.0 / np.sqrt(3.0)
"""Peak |acceleration| of a unit minimum-jerk movement of unit duration (5.77)."""
GRAVITY = 9.81
ZMP_SHARE = 0.75
"""Share of ``balance_margin`` [m] a weight shift may move the ZMP off the CoM's projection (the rest of the
margin is the quasi-static one; the dry-run asks the centre of pressure to stay 5 mm of the 20 mm inside)."""
_TRACKED = ("l_foot", "r_foot", "l_hand", "r_hand", "pelvis", "head")
FEET = ("l_foot", "r_foot")


def assign_times(keyposes: list[KeyPose], skeleton: Skeleton, settings: PlannerSettings, fps: float) -> None:
    """Set ``time`` [s] on every key-pose in place (the first at 0, each on the 1/fps grid)."""
    q = np.stack([kp.q for kp in keyposes])
    roots = np.stack([kp.root for kp in keyposes])
    R = np.stack([kp.R_root for kp in keyposes])
    fr = skeleton.effector_frames(q, roots, R, names=_TRACKED)
    pts = np.stack([fr[n].position for n in _TRACKED], axis=1)  # (K, E, 3)
    keyposes[0].time = 0.0
    frame = 0
    for k in range(1, len(keyposes)):
        a, b = keyposes[k - 1], keyposes[k]
        dist = float(np.max(np.linalg.norm(pts[k] - pts[k - 1], axis=1)))
        if b.name == "transit" and b.curve is not None:
            dist = max(dist, arc_length(b.curve, b.s_ext))
        elif a.name == "transit" and a.curve is not None:
            dist = max(dist, arc_length(a.curve, 1.0) - arc_length(a.curve, a.s_ext))
        dq = float(np.max(np.abs(q[k] - q[k - 1])))
        T = MIN_JERK_PEAK * max(dist / settings.speed, dq / settings.joint_speed)
        if all(e in FEET for e in (*a.support, *b.support)):  # a seat or a hand takes moments the ZMP bound ignores
            T = max(T, weight_shift_duration(a.com, b.com, settings.balance_margin))
        T = float(np.clip(T, settings.min_duration, settings.max_duration))
        frame += max(1, round(T * fps))
        b.time = frame / fps


def weight_shift_duration(com_a: np.ndarray, com_b: np.ndarray, balance_margin: float) -> float:
    """Shortest duration [s] of a minimum-jerk CoM shift from ``com_a`` to ``com_b`` (3,) [m] whose ZMP stays
    within ZMP_SHARE x ``balance_margin`` [m] of the CoM's projection (0 when the margin is 0)."""
    allowed = ZMP_SHARE * balance_margin
    if allowed <= 0:
        return 0.0
    shift = float(np.linalg.norm(np.asarray(com_b[:2]) - np.asarray(com_a[:2])))
    height = 0.5 * float(com_a[2] + com_b[2])
    return float(np.sqrt(MIN_JERK_PEAK_ACCELERATION * shift * height / (GRAVITY * allowed)))
