"""The CoM as two more columns of the time scaling: its horizontal acceleration bounded so that the ZMP
stays near the CoM's ground projection.

The cart-table model puts the ZMP (the centre of pressure of the feet) ``a h / g`` off the CoM's projection
for a horizontal CoM acceleration ``a`` at height ``h``. The IK keeps the CoM ``com_margin`` inside the
support polygon; a weight shift that starts or stops abruptly (the look-ahead pulls the CoM into the next
support polygon at up to ``com_speed``) spends that margin on the acceleration alone: on op3/box_step_up
the CoM moved 39 mm in 0.2 s before the first lift-off and the dry-run's centre of pressure reached the
sole's edge. Bounding ``a`` to ``g ZMP_SHARE com_margin / h`` in the retiming (never faster, the path
unchanged) keeps the ZMP within ``ZMP_SHARE`` of the margin.
"""

from __future__ import annotations

import numpy as np

from keyrobot.retarget.kinematics import RobotKinematics

ZMP_SHARE = 0.75
"""Share of ``com_margin`` [m] the CoM's acceleration may move the ZMP off the CoM's projection: the IK keeps
the CoM 20 mm inside, the dry-run wants the centre of pressure 5 mm inside, 15 mm are left for dynamics."""
GRAVITY = 9.81


def com_path(kin: RobotKinematics, qpos: np.ndarray) -> np.ndarray:
    """(T, 3) [m] whole-body CoM of each configuration (T, nq)."""
    out = np.empty((qpos.shape[0], 3))
    for t in range(qpos.shape[0]):
        kin.set_qpos(qpos[t])
        out[t] = kin.com()
    return out


def com_acceleration_limit(com_height: np.ndarray, com_margin: float) -> np.ndarray:
    """(T,) [m/s^2] largest horizontal CoM acceleration per frame for a CoM at ``com_height`` (T,) [m]."""
    return GRAVITY * ZMP_SHARE * com_margin / np.maximum(np.asarray(com_height, float), 1e-3)
