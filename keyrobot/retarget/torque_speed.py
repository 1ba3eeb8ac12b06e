"""Velocity limits from the servos' torque budget: a joint turning fast has less torque left to hold its load.

The MJCF models a servo's back-EMF and gear losses as joint damping (the OP3's 1.084 N m s/rad) and its rotor
and gear train as armature (0.045 kg m^2). The actuator
then has to supply ``damping * v`` to keep the joint turning at ``v``, ``armature * a`` to accelerate it, and the
load (``tau_hold``: gravity and the contact forces of the held pose). The dry-run's torque check sees their sum;
on op3/box_step_up the swing knee, carrying almost nothing, reached 3.17 of the 3.3 N m allowed at 2.4 rad/s,
and in 17 of its 20 seeded variations the torque went past it. The retimer therefore gets, per frame and joint,

    v_j <= (budget_j - |tau_hold_j| - armature_j * a_max_j) / damping_j,

never below ``FLOOR_FRACTION`` of the joint's own limit (a joint already loaded near its budget is the holding
test's to refuse, not the retimer's to freeze).
"""

from __future__ import annotations

import numpy as np

FLOOR_FRACTION = 0.1  # of max_velocity: the slowest a torque budget makes a joint (a quarter let a stance
# knee holding 2.1 N m turn at 0.84 rad/s, whose damping took it to 3.24 of the 3.3 N m on op3/box_step_up)
INERTIA_FRACTION = 0.5  # of armature x max_acceleration reserved (peak accelerations rarely meet peak speeds)
# of the dry-run's max_torque: the robust variants scale gains by up to 1.2 and masses by 1.1
BUDGET_FRACTION = 0.75


def torque_speed_limits(
    max_velocity: np.ndarray,
    max_acceleration: np.ndarray,
    holding: np.ndarray,
    damping: np.ndarray,
    armature: np.ndarray,
    budget: np.ndarray | float,
) -> np.ndarray:
    """(T, J) velocity limits [rad/s]: ``max_velocity`` (T, J) or (J,), lowered where the torque budget
    [N m] (J,) or scalar, less the holding torque ``holding`` (T, J) [N m] and the inertia reserve
    (``armature`` (J,) [kg m^2] x ``max_acceleration`` (J,) [rad/s^2]), leaves less than ``damping`` (J,)
    [N m s/rad] times it; joints without damping keep their limit."""
    holding = np.asarray(holding, float)
    v_max = np.broadcast_to(np.asarray(max_velocity, float), holding.shape)
    a_max = np.broadcast_to(np.asarray(max_acceleration, float), holding.shape)
    damping = np.asarray(damping, float)
    reserve = INERTIA_FRACTION * np.asarray(armature, float) * a_max
    spare = np.asarray(budget, float) - np.abs(holding) - reserve
    allowed = np.where(damping > 0, spare / np.where(damping > 0, damping, 1.0), np.inf)
    return np.minimum(v_max, np.maximum(allowed, FLOOR_FRACTION * v_max))
