"""Robot configuration: servo IDs, models, signs, offsets and joint limits, loaded from TOML.

The file format is documented in ``docs/interfaces.md``. Loading validates every
field and rejects unknown keys, missing joints, duplicated IDs and limits that
leave the MJCF model's joint ranges, with a message naming the file, the key and
the allowed range. The MJCF is read as XML (no MuJoCo import), so playback on a
robot's small computer can load a config too.
"""

from __future__ import annotations

import copy
import functools
import math
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from keyrobot.errors import ConfigError
from keyrobot.hashing import sha256_file
from keyrobot.resources import robot_config_path

SCHEMA_VERSION = 1
STANDARD_BAUD_RATES = (9600, 57600, 115200, 1000000, 2000000, 3000000, 4000000, 4500000)
KNOWN_SERVO_MODELS = (
    "XM430-W350",
    "XM540-W270",
    "XL430-W250",
    "XC430-W150",
    "XL330-M288",
    "MX-28",
    "MX-64",
    "MX-106",
    "XL-320",
)
OPTIONAL_SECTIONS = ("retarget", "safety", "playback", "statics")
_TOP_KEYS = {"schema_version", "robot", "bus", "joints", *OPTIONAL_SECTIONS}
_RANGE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class JointConfig:
    """One joint and the servo that drives it. Angles [rad], velocity [rad/s], acceleration [rad/s^2]."""

    name: str
    servo_id: int
    model: str
    sign: int
    offset_ticks: int
    min_position: float
    max_position: float
    max_velocity: float
    max_acceleration: float


@dataclass(frozen=True)
class BusConfig:
    """Servo bus defaults: baud [bit/s], protocol version, return delay [us], bus watchdog [ms] (0 = off)."""

    baud: int = 1000000
    protocol: float = 2.0
    return_delay_us: int = 0
    watchdog_ms: int = 100


@dataclass(frozen=True)
class RobotConfig:
    """A validated robot configuration; arrays are in joint order."""

    name: str
    path: Path
    sha256: str
    mjcf_path: Path
    base_body: str
    joints: tuple[JointConfig, ...]
    bus: BusConfig
    sections: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names in configuration (and MJCF) order."""
        return tuple(j.name for j in self.joints)

    @property
    def servo_ids(self) -> tuple[int, ...]:
        """Servo IDs in joint order."""
        return tuple(j.servo_id for j in self.joints)

    @property
    def lower(self) -> np.ndarray:
        """(J,) minimum positions [rad]."""
        return np.array([j.min_position for j in self.joints])

    @property
    def upper(self) -> np.ndarray:
        """(J,) maximum positions [rad]."""
        return np.array([j.max_position for j in self.joints])

    @property
    def max_velocity(self) -> np.ndarray:
        """(J,) velocity limits [rad/s]."""
        return np.array([j.max_velocity for j in self.joints])

    @property
    def max_acceleration(self) -> np.ndarray:
        """(J,) acceleration limits [rad/s^2]."""
        return np.array([j.max_acceleration for j in self.joints])

    def joint(self, name: str) -> JointConfig:
        """The joint called ``name``; the error lists the names that exist."""
        for joint in self.joints:
            if joint.name == name:
                return joint
        raise ConfigError(f"{self.path}: no joint '{name}'; joints: {', '.join(self.joint_names)}")

    def section(self, name: str) -> dict[str, Any]:
        """An optional table (``retarget``, ``safety``, ``playback``, ``statics``) as a dict; empty when absent."""
        if name not in OPTIONAL_SECTIONS:
            raise ConfigError(f"unknown config section '{name}'; allowed: {', '.join(OPTIONAL_SECTIONS)}")
        return dict(self.sections.get(name, {}))


class _Reader:
    """Typed field access that names the file and key in every error."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def fail(self, key: str, problem: str) -> ConfigError:
        return ConfigError(f"{self.path}: key '{key}': {problem}")

    def check_keys(self, table: dict[str, Any], key: str, allowed: set[str], required: set[str]) -> None:
        unknown = sorted(set(table) - allowed)
        if unknown:
            raise self.fail(
                f"{key}.{unknown[0]}" if key else unknown[0],
                f"unknown key; allowed: {', '.join(sorted(allowed))}",
            )
        missing = sorted(required - set(table))
        if missing:
            raise self.fail(f"{key}.{missing[0]}" if key else missing[0], "is required but missing")

    def table(self, table: dict[str, Any], key: str, name: str) -> dict[str, Any]:
        value = table.get(name, {})
        if not isinstance(value, dict):
            raise self.fail(f"{key}.{name}" if key else name, "must be a table")
        return value

    def integer(self, table: dict[str, Any], key: str, name: str, low: int, high: int) -> int:
        value = table[name]
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise self.fail(f"{key}.{name}", f"is {value!r}, allowed: an integer in {low}..{high}")
        return value

    def number(self, table: dict[str, Any], key: str, name: str, low: float, high: float) -> float:
        value = table[name]
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise self.fail(f"{key}.{name}", f"is {value!r}, allowed: a number in [{low}, {high}]")
        if not low <= value <= high:
            raise self.fail(f"{key}.{name}", f"is {value}, allowed range [{low}, {high}]")
        return float(value)

    def string(
        self, table: dict[str, Any], key: str, name: str, choices: tuple[str, ...] | None = None
    ) -> str:
        value = table[name]
        if not isinstance(value, str) or not value:
            raise self.fail(f"{key}.{name}", f"is {value!r}, must be a non-empty string")
        if choices is not None and value not in choices:
            raise self.fail(f"{key}.{name}", f"is '{value}', allowed: {', '.join(choices)}")
        return value


def mjcf_joint_ranges(mjcf_path: Path) -> dict[str, tuple[float, float] | None]:
    """Hinge/slide joint ranges [rad or m] of an MJCF file, in document order; None where unlimited.

    Resolves ``class``/``childclass`` defaults and the compiler's angle unit, which
    is all the configuration check needs; MuJoCo itself is not imported.
    """
    root = ET.parse(mjcf_path).getroot()
    compiler = root.find("compiler")
    in_degrees = compiler is None or compiler.get("angle", "degree") == "degree"
    defaults: dict[str, dict[str, str]] = {}

    def collect(node: ET.Element, inherited: dict[str, str]) -> None:
        own = dict(inherited)
        joint = node.find("joint")
        if joint is not None:
            own.update(joint.attrib)
        defaults[node.get("class", "main")] = own
        for child in node.findall("default"):
            collect(child, own)

    for top in root.findall("default"):
        collect(top, {})
    ranges: dict[str, tuple[float, float] | None] = {}

    def walk(node: ET.Element, childclass: str) -> None:
        for child in node:
            if child.tag == "joint" and child.get("type", "hinge") in ("hinge", "slide"):
                attrib = dict(defaults.get(child.get("class", childclass), defaults.get("main", {})))
                attrib.update(child.attrib)
                name = attrib.get("name", f"joint{len(ranges)}")
                if "range" not in attrib or attrib.get("limited", "auto") == "false":
                    ranges[name] = None
                    continue
                low, high = (float(v) for v in attrib["range"].split())
                if in_degrees and attrib.get("type", "hinge") == "hinge":
                    low, high = math.radians(low), math.radians(high)
                ranges[name] = (low, high)
            elif child.tag in ("body", "worldbody"):
                walk(child, child.get("childclass", childclass))

    for body in root.findall("worldbody"):
        walk(body, "main")
    return ranges


@functools.lru_cache(maxsize=16)
def _parsed_toml(text: str) -> dict[str, Any]:
    """``tomllib.loads(text)``, kept per text: parsing op3.toml takes 5 ms, 4 % of a 5 s motion's dry-run,
    which loads its config once per run (the text is the key, so an edited file is parsed anew)."""
    return tomllib.loads(text)


def load_robot_config(spec: str | Path = "op3") -> RobotConfig:
    """Load and validate a robot configuration from a path or a shipped name (``op3``)."""
    path = robot_config_path(spec)
    read = _Reader(path)
    try:
        data = copy.deepcopy(_parsed_toml(path.read_text(encoding="utf-8")))  # a copy: callers own their data
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(f"{path}: not valid TOML: {error}") from None
    read.check_keys(data, "", _TOP_KEYS, {"schema_version", "robot", "joints"})
    if data["schema_version"] != SCHEMA_VERSION:
        raise read.fail(
            "schema_version", f"is {data['schema_version']!r}, this keyrobot reads {SCHEMA_VERSION}"
        )

    robot = read.table(data, "", "robot")
    read.check_keys(robot, "robot", {"name", "mjcf", "base_body"}, {"name", "mjcf"})
    name = read.string(robot, "robot", "name")
    mjcf_path = (path.parent / read.string(robot, "robot", "mjcf")).resolve()
    if not mjcf_path.is_file():
        raise read.fail("robot.mjcf", f"file {mjcf_path} does not exist")
    base_body = read.string(robot, "robot", "base_body") if "base_body" in robot else "base"

    bus_table = read.table(data, "", "bus")
    read.check_keys(bus_table, "bus", {"baud", "protocol", "return_delay_us", "watchdog_ms"}, set())
    bus = BusConfig()
    if "baud" in bus_table and bus_table["baud"] not in STANDARD_BAUD_RATES:
        raise read.fail(
            "bus.baud", f"is {bus_table['baud']!r}, allowed: {', '.join(map(str, STANDARD_BAUD_RATES))}"
        )
    if "protocol" in bus_table and bus_table["protocol"] != 2.0:
        raise read.fail("bus.protocol", f"is {bus_table['protocol']!r}, allowed: 2.0 (Protocol 2.0 only)")
    bus = BusConfig(
        baud=int(bus_table.get("baud", bus.baud)),
        protocol=2.0,
        return_delay_us=read.integer(bus_table, "bus", "return_delay_us", 0, 508)
        if "return_delay_us" in bus_table
        else bus.return_delay_us,
        watchdog_ms=read.integer(bus_table, "bus", "watchdog_ms", 0, 2540)
        if "watchdog_ms" in bus_table
        else bus.watchdog_ms,
    )
    if bus.return_delay_us % 2:
        raise read.fail(
            "bus.return_delay_us", f"is {bus.return_delay_us}, allowed: an even number of us (unit 2 us)"
        )
    if bus.watchdog_ms % 20:
        raise read.fail("bus.watchdog_ms", f"is {bus.watchdog_ms}, allowed: a multiple of 20 ms in 0..2540")

    joints = _read_joints(read, read.table(data, "", "joints"), mjcf_joint_ranges(mjcf_path))
    sections = {key: read.table(data, "", key) for key in OPTIONAL_SECTIONS if key in data}
    return RobotConfig(
        name=name,
        path=path.resolve(),
        sha256=sha256_file(path),
        mjcf_path=mjcf_path,
        base_body=base_body,
        joints=joints,
        bus=bus,
        sections=sections,
    )


_JOINT_KEYS = {
    "id",
    "model",
    "sign",
    "offset_ticks",
    "min_position",
    "max_position",
    "max_velocity",
    "max_acceleration",
}


def _read_joints(
    read: _Reader, table: dict[str, Any], model_ranges: dict[str, tuple[float, float] | None]
) -> tuple[JointConfig, ...]:
    model_joints = list(model_ranges)
    missing = [n for n in model_joints if n not in table]
    if missing:
        raise read.fail(f"joints.{missing[0]}", f"is missing; the MJCF has joints: {', '.join(model_joints)}")
    extra = [n for n in table if n not in model_ranges]
    if extra:
        raise read.fail(
            f"joints.{extra[0]}", f"names no joint of the MJCF; it has: {', '.join(model_joints)}"
        )
    seen_ids: dict[int, str] = {}
    joints = []
    for name in model_joints:  # configuration order is the MJCF's joint order
        key = f"joints.{name}"
        entry = read.table(table, "joints", name)
        read.check_keys(entry, key, _JOINT_KEYS, _JOINT_KEYS - {"offset_ticks"})
        servo_id = read.integer(entry, key, "id", 0, 252)
        if servo_id in seen_ids:
            raise read.fail(f"{key}.id", f"is {servo_id}, already used by joint '{seen_ids[servo_id]}'")
        seen_ids[servo_id] = name
        sign = entry["sign"]
        if sign not in (1, -1) or isinstance(sign, bool):
            raise read.fail(f"{key}.sign", f"is {sign!r}, allowed: 1 or -1")
        # an unlimited MJCF joint (MuJoCo Menagerie's OP3 gives no ranges) takes its range from the config,
        # within a position-mode servo's turn; the driver and the dry-run hold the config's range either way
        low_allowed, high_allowed = model_ranges[name] or (-math.pi, math.pi)
        low = read.number(entry, key, "min_position", low_allowed - _RANGE_TOLERANCE, high_allowed)
        high = read.number(entry, key, "max_position", low_allowed, high_allowed + _RANGE_TOLERANCE)
        if low >= high:
            raise read.fail(f"{key}.min_position", f"is {low}, must be below max_position {high}")
        joints.append(
            JointConfig(
                name=name,
                servo_id=servo_id,
                model=read.string(entry, key, "model", KNOWN_SERVO_MODELS),
                sign=int(sign),
                offset_ticks=read.integer(entry, key, "offset_ticks", -2047, 2047)
                if "offset_ticks" in entry
                else 0,
                min_position=low,
                max_position=high,
                max_velocity=read.number(entry, key, "max_velocity", 1e-3, 20.0),
                max_acceleration=read.number(entry, key, "max_acceleration", 1e-3, 1000.0),
            )
        )
    return tuple(joints)
