"""Thresholds of the dry-run checks: defaults, the robot config's ``[safety]`` table, command-line overrides.

Every number has a documented origin (``docs/safety.md``); the table below keeps
the unit, the allowed range, the safe direction and a one-line origin next to each
default, so the report can say where a threshold came from and the playback gate can
tell a loosened report from a tightened one. Unknown keys and out-of-range values raise
``ConfigError`` naming the key and the allowed range. No MuJoCo here: the gate imports it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Literal, NamedTuple

from keyrobot.errors import ConfigError

Direction = Literal["max", "min", "exact"]

# XM430-W350 at 12 V (datasheet) and the identified position gain of the model (docs/safety.md).
STALL_TORQUE_NM = 4.1
POSITION_KP = 21.1


class Spec(NamedTuple):
    """Default value, unit, allowed range, safe direction and origin of one threshold.

    ``direction`` says which way is stricter: ``max`` (a limit on a worst value: smaller is stricter),
    ``min`` (a margin or a count: larger is stricter), ``exact`` (a setting of the run that must equal
    the robot config's).
    """

    default: float
    unit: str
    low: float
    high: float
    direction: Direction
    origin: str


SPECS: dict[str, Spec] = {
    "joint_limit_tolerance": Spec(
        0.05, "rad", 0.0, 0.5, "max", "servo compliance: kp 21.1 N m/rad deflects 0.047 rad under 1 N m"
    ),
    "velocity_fraction": Spec(
        1.0, "", 0.1, 2.0, "max", "config max_velocity is already a fraction of no-load speed"
    ),
    "max_torque": Spec(
        3.3, "N m", 0.1, 50.0, "max", "80 % of the XM430-W350 stall torque (4.1 N m at 12 V, datasheet)"
    ),
    "continuous_torque": Spec(
        1.5, "N m", 0.05, 50.0, "max", "decided: ~37 % of stall, I^2 heating ~13 % of stall (XM430-W350)"
    ),
    "self_collision_force": Spec(
        0.0, "N", 0.0, 100.0, "max", "any force-producing self contact is a collision"
    ),
    "unplanned_contact_force": Spec(
        1.0, "N", 0.0, 100.0, "max", "decided: ~3 % of the OP3's weight, a graze"
    ),
    "contact_time_tolerance": Spec(
        0.15, "s", 0.0, 2.0, "max", "decided: touchdown/lift-off timing slack around planned contact changes"
    ),
    "penetration": Spec(
        0.005, "m", 0.0, 0.1, "max", "decided: 20x the static foot penetration of the soft contact (0.25 mm)"
    ),
    "tilt_error": Spec(0.35, "rad", 0.01, 3.2, "max", "decided: 20 deg torso tilt beyond the plan is a fall"),
    "height_drop": Spec(0.06, "m", 0.001, 1.0, "max", "decided: ~25 % of the OP3 base height (0.26 m)"),
    "ground_contact_force": Spec(0.0, "N", 0.0, 100.0, "max", "a non-effector body on the floor is a fall"),
    "balance_margin": Spec(0.005, "m", -0.1, 0.1, "min", "decided: 5 mm inside the support polygon edge"),
    "contact_load_fraction": Spec(
        0.9,
        "",
        0.0,
        1.0,
        "min",
        "placeholder multi-contact criterion: planned contacts carry >= 90 % of the vertical contact force",
    ),
    "tracking_error": Spec(
        0.18,
        "rad",
        0.001,
        3.0,
        "max",
        "max_torque / kp (3.3 / 21.1 = 0.156 rad) + 0.02 rad allowance (gain scatter, encoder, delay)",
    ),
    "slip": Spec(
        0.005, "m", 0.0, 1.0, "max", "decided: 5 mm drift of a planned contact (retarget plans < 2 mm)"
    ),
    "impact_force_bw": Spec(
        2.5, "body weights", 0.1, 100.0, "max", "decided: peak contact force in robot weights"
    ),
    "settle_time": Spec(
        0.5, "s", 0.0, 10.0, "exact", "time to settle at the start pose before the soft start"
    ),
    "tail_time": Spec(0.5, "s", 0.0, 10.0, "min", "hold of the last frame after the motion"),
    "floor_friction": Spec(1.0, "", 0.05, 3.0, "exact", "rubber foot on a hard floor (~1.0)"),
    "robust_variants": Spec(6, "variants", 0, 100, "min", "decided: 6 seeded perturbations of the model"),
    "min_robust_pass_rate": Spec(
        0.8, "", 0.0, 1.0, "min", "decided: at least 5 of the 6 perturbed variants pass"
    ),
    "start_pose_tolerance": Spec(
        0.1,
        "rad",
        0.001,
        0.5,
        "max",
        "decided: the measured pose may differ from the simulated start pose by this much per joint",
    ),
}

# The report's checks whose threshold is a key's value as such (impact is in N, joint_limits is 0).
CHECK_THRESHOLD_KEYS = {
    "joint_limits_sim": "joint_limit_tolerance",
    "joint_velocity": "velocity_fraction",
    "torque_saturation": "max_torque",
    "torque_thermal": "continuous_torque",
    "self_collision": "self_collision_force",
    "unplanned_contact": "unplanned_contact_force",
    "penetration": "penetration",
    "fall_tilt": "tilt_error",
    "fall_height": "height_drop",
    "ground_contact": "ground_contact_force",
    "balance": "balance_margin",
    "contact_load": "contact_load_fraction",
    "tracking": "tracking_error",
    "slip": "slip",
}

# Keys that count, not measure: whole numbers only.
INTEGER_KEYS = {"robust_variants"}


@dataclass(frozen=True)
class Thresholds:
    """Every threshold of the dry-run; see ``SPECS`` for units, ranges, directions and origins."""

    joint_limit_tolerance: float = SPECS["joint_limit_tolerance"].default
    velocity_fraction: float = SPECS["velocity_fraction"].default
    max_torque: float = SPECS["max_torque"].default
    continuous_torque: float = SPECS["continuous_torque"].default
    self_collision_force: float = SPECS["self_collision_force"].default
    unplanned_contact_force: float = SPECS["unplanned_contact_force"].default
    contact_time_tolerance: float = SPECS["contact_time_tolerance"].default
    penetration: float = SPECS["penetration"].default
    tilt_error: float = SPECS["tilt_error"].default
    height_drop: float = SPECS["height_drop"].default
    ground_contact_force: float = SPECS["ground_contact_force"].default
    balance_margin: float = SPECS["balance_margin"].default
    contact_load_fraction: float = SPECS["contact_load_fraction"].default
    tracking_error: float = SPECS["tracking_error"].default
    slip: float = SPECS["slip"].default
    impact_force_bw: float = SPECS["impact_force_bw"].default
    settle_time: float = SPECS["settle_time"].default
    tail_time: float = SPECS["tail_time"].default
    floor_friction: float = SPECS["floor_friction"].default
    robust_variants: float = SPECS["robust_variants"].default
    min_robust_pass_rate: float = SPECS["min_robust_pass_rate"].default
    start_pose_tolerance: float = SPECS["start_pose_tolerance"].default

    def with_overrides(self, overrides: dict[str, Any], source: str) -> Thresholds:
        """A copy with ``overrides`` applied after validation; ``source`` names the origin in errors."""
        return replace(self, **{key: validated(key, value, source) for key, value in overrides.items()})

    def as_dict(self) -> dict[str, float]:
        """Every threshold by name (the report's ``thresholds`` block)."""
        return asdict(self)


# Keys of the [safety] table that are not numeric thresholds (validated by the scene builder).
TABLE_KEYS = {"effector_bodies"}


def validated(key: str, value: Any, source: str) -> float:
    """``value`` as a float after checking ``key`` is known and ``value`` is a finite number in range."""
    if key not in SPECS:
        raise ConfigError(f"{source}: unknown safety threshold '{key}'; allowed: {', '.join(sorted(SPECS))}")
    spec = SPECS[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{source}: safety threshold '{key}' is {value!r}, allowed: a number")
    if not spec.low <= value <= spec.high:
        raise ConfigError(
            f"{source}: safety threshold '{key}' is {value} {spec.unit}, allowed range [{spec.low}, {spec.high}]"
        )
    if key in INTEGER_KEYS and value != int(value):
        raise ConfigError(f"{source}: safety threshold '{key}' is {value}, allowed: a whole number")
    return float(value)


def load_thresholds(
    section: dict[str, Any], overrides: dict[str, Any] | None = None, source: str = ""
) -> Thresholds:
    """Thresholds from a robot config's ``[safety]`` table, then ``overrides`` (command line) on top."""
    return config_thresholds(section, source).with_overrides(dict(overrides or {}), "command line")


def config_thresholds(section: dict[str, Any], source: str = "") -> Thresholds:
    """The thresholds a robot config's ``[safety]`` table sets (defaults for the keys it leaves out)."""
    numeric = {k: v for k, v in section.items() if k not in TABLE_KEYS}
    return Thresholds().with_overrides(numeric, f"{source} [safety]" if source else "[safety]")


def looser_than(key: str, value: float, reference: float, tolerance: float = 1e-9) -> bool:
    """True when ``value`` of threshold ``key`` is less strict than ``reference`` (its safe direction)."""
    direction = SPECS[key].direction
    if direction == "max":
        return value > reference + tolerance
    if direction == "min":
        return value < reference - tolerance
    return abs(value - reference) > tolerance


def threshold_names() -> tuple[str, ...]:
    """Names of every threshold, in declaration order."""
    return tuple(f.name for f in fields(Thresholds))
