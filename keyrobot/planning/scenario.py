"""Scenario files: the character, the scene, the initial pose and a sequence of goal poses.

The schema is documented with a full example in docs/scenarios.md. The loader rejects
unknown keys and out-of-range values with a ``ConfigError`` whose message names the file,
the key (as a dotted path such as ``goals[1].contacts[2].effector``) and the allowed
range or choices.
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from collections.abc import Set as AbstractSet
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from keyrobot.character.skeleton import CONTACT_EFFECTORS
from keyrobot.errors import ConfigError, InputError
from keyrobot.resources import SCENARIOS_DIR, scenario_path
from keyrobot.scene import KINDS, Scene, SceneObject

SCHEMA_VERSION = 1
HEIGHT_RANGE = (1.0, 2.5)


@dataclass(frozen=True)
class PlannerSettings:
    """Planner parameters (all optional in a scenario's ``[planner]`` table; ranges in ``RANGES``).

    alpha: Appendix B tangent gain at the preparation end (source: "a small value" in (0,1)).
    beta_gain [m]: beta = beta_gain / step length, clipped into [beta_min, beta_max] (source:
    "inversely proportional"). balance_margin [m]: the CoM stays this far inside the support
    polygon. speed [m/s]: comfortable peak speed of the moving effector or pelvis.
    joint_speed [rad/s]: comfortable peak joint speed. leg_reach: fraction of thigh+shank the
    hip may be from the ankle. tiptoe_max [rad]: the largest heel lift of the tip-toe pose.
    min_duration / max_duration [s]: bounds of one key-pose interval.
    """

    alpha: float = 0.25
    beta_gain: float = 0.10
    beta_min: float = 0.05
    beta_max: float = 0.95
    balance_margin: float = 0.02
    speed: float = 1.2
    joint_speed: float = 2.0
    leg_reach: float = 0.99
    tiptoe_max: float = 0.6
    min_duration: float = 0.25
    max_duration: float = 3.0


RANGES: dict[str, tuple[float, float]] = {
    "alpha": (0.01, 0.99),
    "beta_gain": (0.0, 1.0),
    "beta_min": (0.01, 0.99),
    "beta_max": (0.01, 0.99),
    "balance_margin": (0.0, 0.10),
    "speed": (0.1, 3.0),
    "joint_speed": (0.2, 10.0),
    "leg_reach": (0.80, 1.0),
    "tiptoe_max": (0.0, 1.0),
    "min_duration": (0.05, 2.0),
    "max_duration": (0.2, 10.0),
}


@dataclass(frozen=True)
class ContactSpec:
    """One requested contact. ``where`` is the dotted key of the entry, used in error messages.

    at: (x, y) [m] world point for the ``ground`` target; offset: (dx, dy) [m] in the target
    object's frame for object targets; yaw: heading [rad] of a foot (None: the pose's facing).
    """

    effector: str
    target: str
    where: str
    at: tuple[float, float] | None = None
    offset: tuple[float, float] = (0.0, 0.0)
    yaw: float | None = None


@dataclass(frozen=True)
class PoseSpec:
    """A pose given by its contacts and the pelvis heading ``facing`` [rad] (world frame: a
    pose written relative to an object's frame, ``frame = "chair"``, is converted on loading)."""

    contacts: tuple[ContactSpec, ...]
    facing: float
    where: str


@dataclass
class Scenario:
    """A loaded, validated scenario."""

    name: str
    path: Path | None
    sha256: str
    height: float
    scene: Scene
    initial: PoseSpec
    goals: tuple[PoseSpec, ...]
    settings: PlannerSettings = field(default_factory=PlannerSettings)
    description: str = ""
    robot: str | None = None
    """``[character] robot``: plan on this robot's own body (a shipped name or a config path) instead of a
    human of ``height``."""


class _Ctx:
    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, problem: str) -> ConfigError:
        return ConfigError(f"{self.source}: {key}: {problem}")

    def table(
        self, data: Any, key: str, allowed: AbstractSet[str], required: AbstractSet[str] = frozenset()
    ) -> dict:
        if not isinstance(data, dict):
            raise self.fail(key, f"must be a table, got {type(data).__name__}")
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise self.fail(f"{key}.{unknown[0]}" if key else unknown[0],
                            f"unknown key; allowed keys: {', '.join(sorted(allowed))}")  # fmt: skip
        for r in sorted(required):
            if r not in data:
                raise self.fail(f"{key}.{r}" if key else r, "missing required key")
        return data

    def number(self, value: Any, key: str, lo: float, hi: float, unit: str = "") -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(key, f"must be a number{f' [{unit}]' if unit else ''}, got {value!r}")
        v = float(value)
        if not (lo <= v <= hi) or not math.isfinite(v):
            raise self.fail(
                key, f"{v:g} is outside the allowed range [{lo:g}, {hi:g}]{f' {unit}' if unit else ''}"
            )
        return v

    def vector(self, value: Any, key: str, n: int, lo: float, hi: float) -> tuple[float, ...]:
        if not isinstance(value, list) or len(value) != n:
            raise self.fail(key, f"must be a list of {n} numbers [m]")
        return tuple(self.number(v, f"{key}[{i}]", lo, hi, "m") for i, v in enumerate(value))


def _settings(ctx: _Ctx, data: Any) -> PlannerSettings:
    data = ctx.table(data, "planner", set(RANGES))
    values = {k: ctx.number(v, f"planner.{k}", *RANGES[k]) for k, v in data.items()}
    s = PlannerSettings(**values)
    if s.beta_min > s.beta_max:
        raise ctx.fail("planner.beta_min", f"must not exceed planner.beta_max ({s.beta_max:g})")
    if s.min_duration > s.max_duration:
        raise ctx.fail("planner.min_duration", f"must not exceed planner.max_duration ({s.max_duration:g})")
    return s


def _objects(ctx: _Ctx, data: Any) -> list[SceneObject]:
    if not isinstance(data, list):
        raise ctx.fail("objects", "must be an array of tables ([[objects]])")
    out = []
    for i, od in enumerate(data):
        key = f"objects[{i}]"
        od = ctx.table(od, key, {"name", "kind", "position", "yaw_deg", "params"}, {"name", "kind"})
        kind = od["kind"]
        if kind not in KINDS or kind == "ground":
            raise ctx.fail(
                f"{key}.kind", f"unknown kind '{kind}'; kinds: {', '.join(k for k in KINDS if k != 'ground')}"
            )
        pos = ctx.vector(od.get("position", [0.0, 0.0, 0.0]), f"{key}.position", 3, -50.0, 50.0)
        yaw = math.radians(ctx.number(od.get("yaw_deg", 0.0), f"{key}.yaw_deg", -360.0, 360.0, "deg"))
        params = od.get("params", {})
        if not isinstance(params, dict):
            raise ctx.fail(f"{key}.params", "must be a table")
        try:
            out.append(KINDS[kind](str(od["name"]), pos, yaw, **params))
        except InputError as error:
            raise ctx.fail(f"{key}.params", str(error)) from None
    return out


def _contact(ctx: _Ctx, data: Any, key: str) -> ContactSpec:
    data = ctx.table(data, key, {"effector", "target", "at", "offset", "yaw_deg"}, {"effector", "target"})
    eff = data["effector"]
    if eff not in CONTACT_EFFECTORS:
        raise ctx.fail(
            f"{key}.effector", f"unknown effector '{eff}'; effectors: {', '.join(CONTACT_EFFECTORS)}"
        )
    target = data["target"]
    if not isinstance(target, str):
        raise ctx.fail(f"{key}.target", "must be a target name string")
    at = None
    if "at" in data:
        at = ctx.vector(data["at"], f"{key}.at", 2, -50.0, 50.0)
    elif target == "ground":
        raise ctx.fail(f"{key}.at", "a contact with 'ground' needs 'at' = [x, y] (world, m)")
    offset = ctx.vector(data.get("offset", [0.0, 0.0]), f"{key}.offset", 2, -0.5, 0.5)
    yaw = None
    if "yaw_deg" in data:
        yaw = math.radians(ctx.number(data["yaw_deg"], f"{key}.yaw_deg", -360.0, 360.0, "deg"))
    return ContactSpec(eff, target, key, _pair(at) if at is not None else None, _pair(offset), yaw)


def _pair(values: Any) -> tuple[float, float]:
    """Two floats (an x, y pair of a checked vector)."""
    return float(values[0]), float(values[1])


def _pose(ctx: _Ctx, data: Any, key: str, scene: Scene) -> PoseSpec:
    data = ctx.table(data, key, {"facing_deg", "contacts", "frame"}, {"contacts"})
    facing = math.radians(ctx.number(data.get("facing_deg", 0.0), f"{key}.facing_deg", -360.0, 360.0, "deg"))
    raw = data["contacts"]
    if not isinstance(raw, list) or not raw:
        raise ctx.fail(f"{key}.contacts", "must be a non-empty array of contact tables")
    contacts = tuple(_contact(ctx, c, f"{key}.contacts[{i}]") for i, c in enumerate(raw))
    if "frame" in data:
        try:
            obj = scene.object(str(data["frame"]))
        except InputError as error:
            raise ctx.fail(f"{key}.frame", str(error)) from None
        facing += obj.yaw
        moved = []
        for c in contacts:
            at = None if c.at is None else _pair(obj.to_world(np.array([c.at[0], c.at[1], 0.0]))[:2])
            yaw = None if c.yaw is None else c.yaw + obj.yaw
            moved.append(ContactSpec(c.effector, c.target, c.where, at, c.offset, yaw))
        contacts = tuple(moved)
    seen: dict[str, str] = {}
    for c in contacts:
        if c.effector in seen:
            raise ctx.fail(
                f"{c.where}.effector",
                f"'{c.effector}' is asked to move twice in one transition (also {seen[c.effector]}); "
                "each contact may be repositioned at most once per transition: split it into two goals",
            )
        seen[c.effector] = c.where
        try:
            scene.target(c.target)
        except InputError as error:
            raise ctx.fail(f"{c.where}.target", str(error)) from None
    return PoseSpec(contacts, facing, key)


def parse_scenario(data: dict[str, Any], source: str = "scenario", name: str = "scenario",
                   path: Path | None = None, sha256: str = "") -> Scenario:  # fmt: skip
    """Validate a parsed TOML document and build the :class:`Scenario`."""
    ctx = _Ctx(source)
    ctx.table(data, "", {"schema_version", "description", "character", "planner", "objects", "initial", "goals"},
              {"schema_version", "initial", "goals"})  # fmt: skip
    if data["schema_version"] != SCHEMA_VERSION:
        raise ctx.fail("schema_version", f"must be {SCHEMA_VERSION}, got {data['schema_version']!r}")
    character = ctx.table(data.get("character", {}), "character", {"height", "robot"})
    if "height" in character and "robot" in character:
        raise ctx.fail("character", "give either 'height' (a human) or 'robot' (the robot's own body), not both")
    height = ctx.number(character.get("height", 1.70), "character.height", *HEIGHT_RANGE, "m")
    robot = character.get("robot")
    if robot is not None and (not isinstance(robot, str) or not robot.strip()):
        raise ctx.fail("character.robot", f"must be a robot config name or path, got {robot!r}")
    settings = _settings(ctx, data.get("planner", {}))
    try:
        scene = Scene(_objects(ctx, data.get("objects", [])))
    except ConfigError:
        raise
    except InputError as error:
        raise ctx.fail("objects", str(error)) from None
    initial = _pose(ctx, data["initial"], "initial", scene)
    goals_raw = data["goals"]
    if not isinstance(goals_raw, list) or not goals_raw:
        raise ctx.fail("goals", "must be a non-empty array of tables ([[goals]])")
    goals = tuple(_pose(ctx, g, f"goals[{i}]", scene) for i, g in enumerate(goals_raw))
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ctx.fail("description", "must be a string")
    return Scenario(name, path, sha256, height, scene, initial, goals, settings, description, robot)


def load_scenario(spec: str | Path) -> Scenario:
    """Load a scenario from a path or a shipped name (``chair_sit``); ConfigError on any problem."""
    path = scenario_path(spec)
    raw = path.read_bytes()
    try:
        name = path.resolve().relative_to(SCENARIOS_DIR.resolve()).with_suffix("").as_posix()
    except ValueError:
        name = path.stem
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise ConfigError(f"{path}: malformed TOML: {error}") from None
    return parse_scenario(data, str(path), name, path, hashlib.sha256(raw).hexdigest())
