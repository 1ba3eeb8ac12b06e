"""Static equilibrium on unilateral frictional contacts, actuation-aware, and the CoM support region.

Shared by planning, retargeting and the dry-run; imports none of them (numpy, daqp, mujoco only).
See ``docs/statics.md``.
"""

from keyrobot.statics.actuation import actuation_terms, gravity_torques, point_jacobians
from keyrobot.statics.config import StaticsConfig, parse_statics_section
from keyrobot.statics.contacts import (
    Contact,
    effective_friction,
    line_contact,
    point_contact,
    pyramid_edges,
    rectangle_contact,
)
from keyrobot.statics.equilibrium import Actuation, BatchResult, Equilibrium, solve_batch, solve_equilibrium
from keyrobot.statics.region import SupportRegion, signed_distance, support_region

__all__ = [
    "Actuation",
    "BatchResult",
    "Contact",
    "Equilibrium",
    "StaticsConfig",
    "SupportRegion",
    "actuation_terms",
    "effective_friction",
    "gravity_torques",
    "line_contact",
    "parse_statics_section",
    "point_contact",
    "point_jacobians",
    "pyramid_edges",
    "rectangle_contact",
    "signed_distance",
    "solve_batch",
    "solve_equilibrium",
    "support_region",
]
