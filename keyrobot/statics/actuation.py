"""The joint-space terms of the actuation-aware test from a MuJoCo model at one configuration.

``tau = g(q) - sum_p J_p(q)^T f_p`` (MuJoCo: ``M qacc + qfrc_bias = qfrc_actuator + J^T f``, at rest).
g(q) is ``mj_rne`` at zero velocity and acceleration; the point Jacobians one ``mj_jac`` per point.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from keyrobot.statics.contacts import Contact
from keyrobot.statics.equilibrium import Actuation


def gravity_torques(model: mujoco.MjModel, data: mujoco.MjData, dofs: np.ndarray) -> np.ndarray:
    """(J,) g(q) at ``dofs`` [N m]: the generalised gravity forces at the positions in ``data``.

    ``data`` must hold kinematics and CoM positions (``mj_kinematics`` + ``mj_comPos``); its
    velocities are taken as zero (restored afterwards)."""
    saved = data.qvel.copy()
    data.qvel[:] = 0.0
    out = np.zeros(model.nv)
    mujoco.mj_rne(model, data, 0, out)
    data.qvel[:] = saved
    return out[dofs]


def point_jacobians(
    model: mujoco.MjModel, data: mujoco.MjData, points: np.ndarray, bodies: np.ndarray, dofs: np.ndarray
) -> np.ndarray:
    """(P, 3, J) translational Jacobians of world points (P, 3) fixed to ``bodies`` (P,), columns ``dofs``
    (a point on no body, -1, gets zeros). One ``mj_jac`` per point: faster here than shifting body Jacobians."""
    full = np.zeros((len(points), 3, model.nv))
    for i, body in enumerate(bodies):
        if body >= 0:
            mujoco.mj_jac(model, data, full[i], None, points[i], int(body))
    return full[:, :, dofs]


def actuation_terms(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    contacts: Sequence[Contact],
    dofs: np.ndarray,
    stall: np.ndarray,
    holding_fraction: float,
    names: tuple[str, ...],
) -> Actuation:
    """The ``Actuation`` of ``contacts`` at the configuration in ``data`` (kinematics and CoM done):
    torques limited to ``holding_fraction`` of ``stall`` (J,) [N m]."""
    points = np.vstack([c.points for c in contacts]) if contacts else np.zeros((0, 3))
    bodies = (
        np.concatenate([np.full(len(c.points), c.body) for c in contacts]) if contacts else np.zeros(0, int)
    )
    stall = np.asarray(stall, float)
    return Actuation(
        gravity_torques(model, data, dofs),
        point_jacobians(model, data, points, bodies, dofs),
        holding_fraction * stall,
        stall,
        names,
    )
