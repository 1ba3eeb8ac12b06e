"""The dry-run checks, one small class each; ``ALL_CHECKS`` is the order of the report."""

from keyrobot.safety.checks.balance import Balance, ContactLoad
from keyrobot.safety.checks.base import Check, CheckResult
from keyrobot.safety.checks.contacts import (
    GroundContact,
    Impact,
    Penetration,
    SelfCollision,
    Slip,
    UnplannedContact,
)
from keyrobot.safety.checks.fall import FallHeight, FallTilt
from keyrobot.safety.checks.joints import JointLimits, JointVelocity, SimulatedJointLimits, Tracking
from keyrobot.safety.checks.support import PlannedSupport
from keyrobot.safety.checks.torque import TorqueSaturation, TorqueThermal

ALL_CHECKS: tuple[type[Check], ...] = (
    JointLimits,
    SimulatedJointLimits,
    JointVelocity,
    TorqueSaturation,
    TorqueThermal,
    SelfCollision,
    UnplannedContact,
    Penetration,
    FallTilt,
    FallHeight,
    GroundContact,
    Balance,
    ContactLoad,
    Tracking,
    Slip,
    Impact,
    PlannedSupport,
)

__all__ = ["ALL_CHECKS", "Check", "CheckResult"]
