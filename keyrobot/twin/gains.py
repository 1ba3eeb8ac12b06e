"""How the Position P/I/D Gain registers map onto the MuJoCo position actuator's gains.

Decided (docs/twin.md): the MJCF's actuator kp is the stiffness of the stock P gain (the model's
register default), so ``kp = kp_mjcf * P / P_default``; the OP3's 21.1 N m/rad is P = 800. The D and I
gains take the same N m/rad per unit of the e-manual's controller terms (KPP = P/128, KPD = D/16,
KPI = I/65536) with a 1 ms control period turning ticks per period into seconds. Joint damping,
armature and friction loss stay the MJCF's (the motor and gears, whatever the gains).
"""

from __future__ import annotations

from typing import NamedTuple

CONTROL_PERIOD_S = 0.001  # decided: the derivative and integral terms count per 1 ms servo cycle
_P_DIVISOR, _D_DIVISOR, _I_DIVISOR = 128.0, 16.0, 65536.0  # e-manual: KPP = P/128, KPD = D/16, KPI = I/65536


class ActuatorGains(NamedTuple):
    """Position actuator gains: ``kp`` [N m/rad], ``kv`` [N m s/rad], ``ki`` [N m/(rad s)]."""

    kp: float
    kv: float
    ki: float


def actuator_gains(
    kp_mjcf: float, kv_mjcf: float, p_gain: int, i_gain: int, d_gain: int, p_default: int
) -> ActuatorGains:
    """The actuator gains of raw P/I/D register values, scaled from the MJCF's kp at the stock P gain."""
    per_kpp = kp_mjcf / (p_default / _P_DIVISOR)  # N m/rad per unit of KPP (21.1 / 6.25 = 3.376)
    kp = per_kpp * p_gain / _P_DIVISOR
    kv = kv_mjcf + per_kpp * d_gain / _D_DIVISOR * CONTROL_PERIOD_S
    ki = per_kpp * i_gain / _I_DIVISOR / CONTROL_PERIOD_S
    return ActuatorGains(kp, kv, ki)
