"""The ``[retarget]`` table of a robot configuration: mapping, weights and margins, validated.

The mapping is data, not code: which robot site follows which character effector,
which robot joint is driven (as a posture prior) by which character joint, and how
strongly each task pulls. A second robot only needs its own table. Example::

    [retarget]
    scale = "leg_length"          # or a number (robot metres per character metre)
    leg_sites = ["pelvis", "l_sole"]
    joint_margin = 0.05           # rad kept from every joint limit
    com_margin = 0.01             # m the CoM stays inside the support polygon

    [retarget.root]               # the character root (hip-centre midpoint) -> a robot site, pose task
    site = "pelvis"

    [retarget.effectors.l_foot]
    site = "l_sole"
    orientation = true
    support_patch = [0.0635, 0.039]   # half length, half width [m] in the site frame

    [retarget.joints.l_knee]
    source = "l_knee"
    sign = 1.0
    offset = 0.0

Site and joint names are checked against the MJCF in :func:`validate_against_model`,
so a missing one is reported with the names that exist.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from keyrobot.errors import ConfigError
from keyrobot.joint_mapping import mapping_for_axis
from keyrobot.robot_body import EFFECTOR_SITES, RobotBody, robot_body
from keyrobot.robot_config import RobotConfig

SEAT_EFFECTOR = "pelvis"
"""The effector whose contacts are the seat's (the planner's buttocks, the robot's pelvis and thighs)."""

_TOP_KEYS = {
    "scale",
    "leg_sites",
    "joint_margin",
    "com_margin",
    "single_support_margin",
    "seat_approach_margin",
    "com_speed",
    "com_weight",
    "support_lookahead",
    "collision_distance",
    "stance_clearance",
    "swing_clearance",
    "own_body_swing_clearance",
    "toe_clearance",
    "crouch_fade",
    "collision_activation",
    "neutral_keyframe",
    "iterations",
    "first_frame_iterations",
    "posture_weight",
    "damping",
    "max_step",
    "contact_ramp",
    "ik_velocity_factor",
    "scene_collisions",
    "floor_collisions",
    "sag_compensation",
    "sag_smoothing",
    "root",
    "effectors",
    "joints",
    "sites",
}
REMOVED_GRASP_KEY = (
    "was removed: balance now holds on every frame, with hands as push-only contacts of the "
    "static-equilibrium test (docs/statics.md); delete the key"
)
_EFFECTOR_KEYS = {
    "site",
    "orientation",
    "weight",
    "orientation_weight",
    "contact_weight",
    "support_patch",
    "match_width",
    "forward_offset",
    "contact_lead",
    "match_forward",
}
_JOINT_KEYS = {"source", "sign", "offset", "weight"}
# The effectors a robot gets when its [retarget] table lists none: weights and switches are choices
# (the OP3's, which suit a small servo humanoid); their sites and support patches come from its body.
DEFAULT_EFFECTORS: dict[str, dict[str, Any]] = {
    "l_foot": {"orientation": True, "weight": 30.0, "contact_weight": 1000.0, "match_width": True},
    "r_foot": {"orientation": True, "weight": 30.0, "contact_weight": 1000.0, "match_width": True},
    "l_hand": {"weight": 0.3, "contact_weight": 10.0},
    "r_hand": {"weight": 0.3, "contact_weight": 10.0},
    "pelvis": {"weight": 0.0, "contact_weight": 300.0},
}


@dataclass(frozen=True)
class EffectorMap:
    """One character effector followed by one robot site.

    weight: task weight when free [1/m]; contact_weight: when the effector is in contact;
    orientation_weight [1/rad] (0 = position only). support_patch: (half length, half width) [m]
    of the rectangle that supports the robot around the site (empty = never supports).
    support_polygon: (M, 2) vertices [m] of the support patch in the site frame, counter-clockwise (the
    convex hull of the sole's or seat's lowest faces when derived; the rectangle's corners otherwise).
    match_width: shift the target sideways (in the root's heading frame) by the difference
    between the robot's and the scaled character's neutral lateral offsets (stance width).
    forward_offset: shift the target forward (in the root's heading frame) by this much [m].
    match_forward: shift the target forward by the difference between the robot's and the scaled
    character's neutral forward offsets of the effector from the root (derived for the seat point:
    the robot's pelvis then sits where the character's root is).
    bodies: robot bodies whose contacts count for this effector (derived from the robot's body).
    contact_lead: a contact on a scene object starts as soon as one of the effector's bodies comes
    within this distance of the object [m] (0 = the character's contact times).
    """

    effector: str
    site: str
    orientation: bool = False
    weight: float = 1.0
    orientation_weight: float = 0.3
    contact_weight: float = 30.0
    support_patch: tuple[float, ...] = ()
    match_width: bool = False
    forward_offset: float = 0.0
    contact_lead: float = 0.0
    support_polygon: tuple[tuple[float, float], ...] = ()
    match_forward: bool = False
    bodies: tuple[str, ...] = ()

    @property
    def support_points(self) -> tuple[tuple[float, float], ...]:
        """(M, 2) support polygon vertices in the site frame [m]; empty when the effector never supports."""
        if self.support_polygon:
            return self.support_polygon
        if not self.support_patch:
            return ()
        hx, hy = self.support_patch
        return ((hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy))


@dataclass(frozen=True)
class ExtraSite:
    """A site the retargeting adds to the model: on ``body`` at ``pos`` (3,) [m] in the body frame,
    turned by ``quat`` (4,) w-first; ``derived``: measured from the robot's body, not configured."""

    name: str
    body: str
    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    derived: bool = False


@dataclass(frozen=True)
class JointMap:
    """Robot joint posture prior: ``q_robot = sign * q_character[source] + offset`` [rad]."""

    joint: str
    source: str | None
    sign: float = 1.0
    offset: float = 0.0
    weight: float = 1.0


@dataclass(frozen=True)
class RetargetConfig:
    """The validated ``[retarget]`` table. Lengths [m], angles [rad], rates [m/s]."""

    scale: float | None = None  # None = from leg length
    leg_sites: tuple[str, str] = ("pelvis", "l_sole")
    joint_margin: float = 0.05
    com_margin: float = 0.01
    single_support_margin: float = 0.0  # m: the CoM margin on a single support (one foot), if larger
    # m: the CoM margin over the feet while a seat lands; None = com_margin
    seat_approach_margin: float | None = None
    com_speed: float = 0.25
    com_weight: float = 10.0
    support_lookahead: float = 0.5
    collision_distance: float = 0.003
    crouch_fade: float = 0.0  # m of root drop below standing over which the stand crouch fades out; 0 = never
    stance_clearance: float = -1.0  # m kept between a plane stance's sole patch and scene geoms; < 0 = off
    swing_clearance: float = -1.0  # m a swing sole passes over scene geoms (box edges); < 0 = off
    # m the same on a motion planned on the robot's own body (its planner cleared the robot's own foot);
    # None = swing_clearance
    own_body_swing_clearance: float | None = None
    toe_clearance: float = 0.0  # m of stance clearance added in front of the toe
    collision_activation: float = 0.015
    # the MJCF keyframe of the neutral posture; None: "stand" when the MJCF has it, else the posture the joint
    # mapping gives the character's neutral pose (every mapped joint at its offset; MuJoCo Menagerie's OP3 has
    # no keyframes)
    neutral_keyframe: str | None = None
    iterations: int = 3
    first_frame_iterations: int = 60
    posture_weight: float = 0.15
    damping: float = 1e-3
    max_step: float = 0.25
    contact_ramp: float = 0.25
    ik_velocity_factor: float = 1.0
    root_height_offset: float | None = None  # None = from the neutral keyframe
    scene_collisions: bool = False  # robot-vs-scene rows in the IK (experimental)
    floor_collisions: bool = False  # robot-vs-floor rows in the IK (swing toes and heels stay above z = 0)
    sag_compensation: bool = (
        False  # command q_plan + tau/kp: pre-compensate the position servos' sag under load
    )
    sag_smoothing: float = 0.2  # s: full width of the Hann window smoothing the holding torques
    # the motion was planned on this robot's body: contacts are kept exactly where planned
    own_body: bool = False
    root_site: str = "pelvis"
    root_weight: float = 3.0
    root_horizontal_weight: float = 3.0
    root_orientation_weight: float = 0.5
    effectors: tuple[EffectorMap, ...] = ()
    # the effectors whose site or support patch the table overrides, as measured on the robot's body: a motion
    # planned on that body (own_body) is held on the geometry the planner used
    measured_effectors: tuple[EffectorMap, ...] = ()
    joints: tuple[JointMap, ...] = field(default_factory=tuple)
    extra_sites: tuple[ExtraSite, ...] = ()

    def effector(self, name: str) -> EffectorMap | None:
        """The mapping of effector ``name``, or None when the robot has no such effector."""
        for item in self.effectors:
            if item.effector == name:
                return item
        return None


def _fail(source: str, key: str, problem: str) -> ConfigError:
    return ConfigError(f"{source}: key 'retarget.{key}': {problem}")


def _number(table: dict[str, Any], key: str, name: str, low: float, high: float, source: str) -> float:
    value = table[name]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise _fail(source, f"{key}{name}", f"is {value!r}, allowed: a number in [{low}, {high}]")
    if not low <= value <= high:
        raise _fail(source, f"{key}{name}", f"is {value}, allowed range [{low}, {high}]")
    return float(value)


def _string(table: dict[str, Any], key: str, name: str, source: str) -> str:
    value = table[name]
    if not isinstance(value, str) or not value:
        raise _fail(source, f"{key}{name}", f"is {value!r}, must be a non-empty string")
    return value


def _check_keys(table: Any, key: str, allowed: set[str], source: str) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise _fail(source, key.rstrip("."), "must be a table")
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise _fail(source, f"{key}{unknown[0]}", f"unknown key; allowed: {', '.join(sorted(allowed))}")
    return table


def load_retarget_config(robot: RobotConfig) -> RetargetConfig:
    """The robot's ``[retarget]`` table with every geometric value it leaves out derived from its MJCF
    (:func:`keyrobot.robot_body.robot_body`): sites, support patches, seat offset, contact bodies."""
    body = robot_body(robot)
    table = robot.section("retarget")
    config = parse_retarget_section(table, str(robot.path), body)
    _check_new_robot_settings(table, config, body, str(robot.path))
    return config


def _check_new_robot_settings(
    table: dict[str, Any], config: RetargetConfig, body: RobotBody, source: str
) -> None:
    """Name what the MJCF cannot say and a robot's config must: the joint mapping of every limb joint."""
    limb_joints = [j for part in (*body.legs.values(), *body.arms.values()) for j in part.joints]
    mapped = {item.joint for item in config.joints if item.source is not None}
    missing = [j for j in limb_joints if j not in mapped]
    if "joints" not in table:
        raise _fail(
            source,
            "joints",
            "is missing: a robot's config must map its limb joints to the character's, one line each, e.g. "
            f'{limb_joints[0]} = {{ source = "l_hip_rot", sign = 1.0, offset = 0.0 }} (sign -1 where the MJCF '
            "axis is mirrored); everything geometric (sites, support patches, seat, leg length) comes from the MJCF",
        )
    unknown = any(item.joint not in body.joints for item in config.joints)
    if missing and not unknown:  # a misspelt joint is named by validate_against_model instead
        raise _fail(
            source,
            f"joints.{missing[0]}",
            f"is missing: every leg and arm joint needs a source character joint; unmapped: {', '.join(missing)}",
        )


def _derived_effector(
    name: str, item: dict[str, Any], body: RobotBody, explicit: set[str], site_names: dict[str, str] | None = None
) -> None:
    """Fill ``item`` (one effector) with what follows from the robot's body where the table is silent;
    ``site_names`` renames derived sites (a configured site of the same name shadows them)."""
    conventional = EFFECTOR_SITES.get(name)
    derived_site = body.sites[conventional].name if conventional else None
    if derived_site is not None and site_names:
        derived_site = site_names.get(derived_site, derived_site)
    if "site" not in explicit and derived_site is not None:
        item["site"] = derived_site
    item.setdefault("bodies", body.contact_bodies(name))
    on_derived_site = derived_site is not None and item.get("site") == derived_site
    if "support_patch" not in explicit and on_derived_site:
        if name in ("l_foot", "r_foot"):
            sole = body.legs[name[0]].sole
            item["support_patch"] = (sole.half_length, sole.half_width)
            item["support_polygon"] = tuple((float(x), float(y)) for x, y in sole.polygon)
        elif name == "pelvis":
            item["support_patch"] = (body.seat.half_length, body.seat.half_width)
            item["support_polygon"] = tuple((float(x), float(y)) for x, y in body.seat.patch)
    if name == "pelvis" and "match_forward" not in explicit and on_derived_site:
        item["match_forward"] = True


def parse_retarget_section(
    table: dict[str, Any], source: str = "robot config", body: RobotBody | None = None
) -> RetargetConfig:
    """Validate a ``[retarget]`` table (as a dict) into a :class:`RetargetConfig`.

    With the robot's ``body``, what the table leaves out and the body determines is derived: the
    effectors' sites (``l_sole``, ``r_sole``, ``l_hand``, ``r_hand``, ``sit``; added to the model where
    the MJCF lacks them), the feet's and the seat's support patches, the seat point's forward offset
    (``match_forward``), the contact bodies, the root site and ``leg_sites``; with no
    ``[retarget.effectors]`` table, the five effectors of ``DEFAULT_EFFECTORS``.
    Raises ``ConfigError`` naming the key, the bad value and what is allowed.
    """
    if "grasp_disables_balance" in table:
        raise _fail(source, "grasp_disables_balance", REMOVED_GRASP_KEY)
    _check_keys(table, "", _TOP_KEYS, source)
    defaults = RetargetConfig()
    values: dict[str, Any] = {}
    if "scale" in table:
        scale = table["scale"]
        if scale != "leg_length":
            values["scale"] = _number(table, "", "scale", 1e-3, 100.0, source)
    if "leg_sites" in table:
        sites = table["leg_sites"]
        if not (isinstance(sites, list) and len(sites) == 2 and all(isinstance(s, str) and s for s in sites)):
            raise _fail(source, "leg_sites", f"is {sites!r}, allowed: two site names [upper, lower]")
        values["leg_sites"] = (sites[0], sites[1])
    bounds = {
        "joint_margin": (0.0, 0.5),
        "com_margin": (0.0, 0.1),
        "single_support_margin": (0.0, 0.1),
        "seat_approach_margin": (0.0, 0.1),
        "com_speed": (1e-3, 10.0),
        "com_weight": (0.0, 1e4),
        "support_lookahead": (0.0, 5.0),
        "collision_distance": (0.0, 0.05),
        "stance_clearance": (-1.0, 0.1),
        "swing_clearance": (-1.0, 0.1),
        "own_body_swing_clearance": (-1.0, 0.1),
        "toe_clearance": (0.0, 0.1),
        "crouch_fade": (0.0, 1.0),
        "collision_activation": (1e-4, 0.2),
        "posture_weight": (0.0, 100.0),
        "damping": (1e-8, 1.0),
        "max_step": (1e-3, 3.0),
        "contact_ramp": (0.0, 2.0),
        "ik_velocity_factor": (0.01, 100.0),
        "sag_smoothing": (0.0, 2.0),
    }
    for name, (low, high) in bounds.items():
        if name in table:
            values[name] = _number(table, "", name, low, high, source)
    for name in ("iterations", "first_frame_iterations"):
        if name in table:
            value = table[name]
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 500:
                raise _fail(source, name, f"is {value!r}, allowed: an integer in 1..500")
            values[name] = value
    for flag in ("scene_collisions", "floor_collisions", "sag_compensation"):
        if flag in table:
            if not isinstance(table[flag], bool):
                raise _fail(source, flag, f"is {table[flag]!r}, allowed: true or false")
            values[flag] = table[flag]
    if "neutral_keyframe" in table:
        values["neutral_keyframe"] = _string(table, "", "neutral_keyframe", source)
    if "root" in table:
        root = _check_keys(
            table["root"],
            "root.",
            {"site", "weight", "horizontal_weight", "orientation_weight", "height_offset"},
            source,
        )
        if "height_offset" in root:
            values["root_height_offset"] = _number(root, "root.", "height_offset", -1.0, 1.0, source)
        if "site" in root:
            values["root_site"] = _string(root, "root.", "site", source)
        if "weight" in root:
            values["root_weight"] = _number(root, "root.", "weight", 0.0, 1e4, source)
        if "horizontal_weight" in root:
            values["root_horizontal_weight"] = _number(root, "root.", "horizontal_weight", 0.0, 1e4, source)
        if "orientation_weight" in root:
            values["root_orientation_weight"] = _number(root, "root.", "orientation_weight", 0.0, 1e4, source)
    effectors, measured = [], []
    configured_sites = set(table.get("sites", {})) if isinstance(table.get("sites", {}), dict) else set()
    shadowed = {
        site.name: f"{site.name}_measured"
        for site in (body.sites.values() if body is not None else ())
        if not site.in_mjcf and site.name in configured_sites
    }
    effector_tables = table.get("effectors", {})
    if body is not None and "effectors" not in table:
        effector_tables = DEFAULT_EFFECTORS
    for name, entry in _check_keys(effector_tables, "effectors.", set(effector_tables), source).items():
        key = f"effectors.{name}."
        _check_keys(entry, key, _EFFECTOR_KEYS, source)
        if "site" not in entry and name not in EFFECTOR_SITES:
            derivable = ", ".join(EFFECTOR_SITES)
            raise _fail(
                source, f"{key}site", f"is required but missing (derived from the MJCF only for {derivable})"
            )
        # without the body, a standard effector gets its conventional site name (the body may rename it)
        item: dict[str, Any] = {"effector": name, "site": EFFECTOR_SITES.get(name, "")}
        if "site" in entry:
            item["site"] = _string(entry, key, "site", source)
        for flag in ("orientation", "match_width", "match_forward"):
            if flag in entry:
                if not isinstance(entry[flag], bool):
                    raise _fail(source, f"{key}{flag}", f"is {entry[flag]!r}, allowed: true or false")
                item[flag] = entry[flag]
        for wname in ("weight", "orientation_weight", "contact_weight"):
            if wname in entry:
                item[wname] = _number(entry, key, wname, 0.0, 1e4, source)
        if "forward_offset" in entry:
            item["forward_offset"] = _number(entry, key, "forward_offset", -0.5, 0.5, source)
        if "contact_lead" in entry:
            item["contact_lead"] = _number(entry, key, "contact_lead", 0.0, 0.05, source)
        if "support_patch" in entry:
            patch = entry["support_patch"]
            ok = isinstance(patch, list) and len(patch) == 2
            ok = ok and all(
                not isinstance(v, bool) and isinstance(v, int | float) and 0 < v < 1 for v in patch
            )
            if not ok:
                raise _fail(
                    source,
                    f"{key}support_patch",
                    f"is {patch!r}, allowed: [half_length, half_width] in (0, 1) m",
                )
            item["support_patch"] = (float(patch[0]), float(patch[1]))
        if body is not None:
            _derived_effector(name, item, body, set(entry))
            geometric = {"site", "support_patch", "match_forward", "forward_offset"}
            if geometric & set(entry):
                measured_item = {k: v for k, v in item.items() if k not in geometric | {"support_polygon"}}
                _derived_effector(name, measured_item, body, set(entry) - geometric, shadowed)
                measured.append(EffectorMap(**measured_item))
        effectors.append(EffectorMap(**item))
    values["effectors"] = tuple(effectors)
    values["measured_effectors"] = tuple(measured)
    joints = []
    for name, entry in _check_keys(
        table.get("joints", {}), "joints.", set(table.get("joints", {})), source
    ).items():
        key = f"joints.{name}."
        _check_keys(entry, key, _JOINT_KEYS, source)
        item = {"joint": name, "source": _string(entry, key, "source", source) if "source" in entry else None}
        if "sign" in entry:
            item["sign"] = _number(entry, key, "sign", -10.0, 10.0, source)
        if "offset" in entry:
            item["offset"] = _number(entry, key, "offset", -2 * math.pi, 2 * math.pi, source)
        if "weight" in entry:
            item["weight"] = _number(entry, key, "weight", 0.0, 1e3, source)
        if body is not None and item["source"] is not None and name in body.joints:
            item["sign"], item["offset"] = mapping_for_axis(
                body.joints[name].axis_base, item["source"], item.get("sign", 1.0), item.get("offset", 0.0)
            )
        joints.append(JointMap(**item))
    values["joints"] = tuple(joints)
    sites = []
    for name, entry in _check_keys(
        table.get("sites", {}), "sites.", set(table.get("sites", {})), source
    ).items():
        key = f"sites.{name}."
        _check_keys(entry, key, {"body", "pos"}, source)
        if "body" not in entry or "pos" not in entry:
            raise _fail(source, f"{key}{'body' if 'body' not in entry else 'pos'}", "is required but missing")
        pos = entry["pos"]
        if not (
            isinstance(pos, list)
            and len(pos) == 3
            and all(isinstance(v, int | float) and not isinstance(v, bool) for v in pos)
        ):
            raise _fail(source, f"{key}pos", f"is {pos!r}, allowed: [x, y, z] in metres")
        sites.append(
            ExtraSite(
                name, _string(entry, key, "body", source), (float(pos[0]), float(pos[1]), float(pos[2]))
            )
        )
    if body is not None:
        configured = {site.name for site in sites}
        sites += [
            ExtraSite(shadowed.get(site.name, site.name), site.body, site.pos, site.quat, derived=True)
            for site in body.sites.values()
            if not site.in_mjcf and (site.name not in configured or site.name in shadowed)
        ]
        if "site" not in table.get("root", {}):
            values["root_site"] = body.sites["pelvis"].name
        if "leg_sites" not in table:
            values["leg_sites"] = (body.sites["pelvis"].name, body.sites["l_sole"].name)
    values["extra_sites"] = tuple(sites)
    config = RetargetConfig(**{**defaults.__dict__, **values})
    if not config.effectors:
        raise _fail(source, "effectors", "is empty: map at least the feet (l_foot, r_foot) to robot sites")
    return config


def validate_against_model(
    config: RetargetConfig,
    site_names: tuple[str, ...],
    joint_names: tuple[str, ...],
    keyframe_names: tuple[str, ...],
    source: str = "robot config",
) -> None:
    """Raise ``ConfigError`` when the table names a site, joint or keyframe the MJCF does not have."""
    sites = ", ".join(site_names) or "none"
    used = [("root.site", config.root_site)]
    used += [(f"leg_sites[{i}]", s) for i, s in enumerate(config.leg_sites)]
    used += [(f"effectors.{e.effector}.site", e.site) for e in config.effectors]
    for key, site in used:
        if site not in site_names:
            raise _fail(source, key, f"names site '{site}', which the MJCF does not have; sites: {sites}")
    for item in config.joints:
        if item.joint not in joint_names:
            raise _fail(
                source,
                f"joints.{item.joint}",
                f"names joint '{item.joint}', which the robot does not have; joints: {', '.join(joint_names)}",
            )
    if config.neutral_keyframe is not None and config.neutral_keyframe not in keyframe_names:
        raise _fail(
            source,
            "neutral_keyframe",
            f"names keyframe '{config.neutral_keyframe}', which the MJCF does not have; "
            f"keyframes: {', '.join(keyframe_names) or 'none'} (add a keyframe of the robot standing with its "
            "knees a little bent, or name one)",
        )
