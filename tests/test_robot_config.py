"""The robot configuration loader: a valid file loads, every rejection path names file, key and range."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from keyrobot.errors import ConfigError, InputError
from keyrobot.robot_config import load_robot_config, mjcf_joint_ranges

MJCF = """
<mujoco model="tiny">
  <compiler angle="{angle}"/>
  <default>
    <default class="tiny">
      <joint limited="true" range="-1 1"/>
      <default class="wide"><joint range="-2 2"/></default>
    </default>
  </default>
  <worldbody>
    <body name="base" childclass="tiny">
      <freejoint/>
      <geom type="sphere" size="0.1"/>
      <body name="a_link"><joint name="a" axis="0 1 0"/><geom type="sphere" size="0.05"/>
        <body name="b_link"><joint name="b" class="wide" axis="0 1 0"/><geom type="sphere" size="0.05"/></body>
      </body>
      <body name="c_link"><joint name="c" axis="1 0 0" range="-0.5 0.25"/><geom type="sphere" size="0.05"/></body>
    </body>
  </worldbody>
</mujoco>
"""

JOINT = """
[joints.{name}]
id = {id}
model = "XM430-W350"
sign = {sign}
offset_ticks = 0
min_position = {low}
max_position = {high}
max_velocity = 3.0
max_acceleration = 20.0
"""

HEADER = """schema_version = 1

[robot]
name = "tiny"
mjcf = "tiny.xml"
base_body = "base"

[bus]
baud = 1000000
protocol = 2.0
return_delay_us = 0
watchdog_ms = 100
"""


def write_config(
    folder: Path, header: str = HEADER, joints: str | None = None, angle: str = "radian"
) -> Path:
    (folder / "tiny.xml").write_text(MJCF.format(angle=angle))
    if joints is None:
        joints = (
            JOINT.format(name="a", id=1, sign=1, low=-0.9, high=0.9)
            + JOINT.format(name="b", id=2, sign=-1, low=-1.5, high=1.5)
            + JOINT.format(name="c", id=3, sign=1, low=-0.5, high=0.25)
        )
    path = folder / "tiny.toml"
    path.write_text(header + joints)
    return path


def test_valid_config_loads(tmp_path: Path) -> None:
    config = load_robot_config(write_config(tmp_path))
    assert config.name == "tiny" and config.base_body == "base"
    assert config.joint_names == ("a", "b", "c")
    assert config.servo_ids == (1, 2, 3)
    np.testing.assert_allclose(config.lower, [-0.9, -1.5, -0.5])
    np.testing.assert_allclose(config.upper, [0.9, 1.5, 0.25])
    assert config.joint("b").sign == -1
    assert config.bus.baud == 1000000 and config.bus.watchdog_ms == 100
    assert len(config.sha256) == 64
    assert config.section("safety") == {}
    with pytest.raises(ConfigError, match="no joint 'z'; joints: a, b, c"):
        config.joint("z")


def test_mjcf_ranges_resolve_classes_and_units(tmp_path: Path) -> None:
    write_config(tmp_path)
    ranges = mjcf_joint_ranges(tmp_path / "tiny.xml")
    assert ranges == {"a": (-1.0, 1.0), "b": (-2.0, 2.0), "c": (-0.5, 0.25)}
    (tmp_path / "deg.xml").write_text(MJCF.format(angle="degree"))
    degrees = mjcf_joint_ranges(tmp_path / "deg.xml")
    assert degrees["b"] == pytest.approx((-math.radians(2), math.radians(2)))


def _replace(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


JOINTS_OK = (
    JOINT.format(name="a", id=1, sign=1, low=-0.9, high=0.9)
    + JOINT.format(name="b", id=2, sign=-1, low=-1.5, high=1.5)
    + JOINT.format(name="c", id=3, sign=1, low=-0.5, high=0.25)
)


@pytest.mark.parametrize(
    ("header", "joints", "message"),
    [
        ("colour = 1\n" + HEADER, JOINTS_OK, "key 'colour': unknown key"),
        (
            _replace(HEADER, "schema_version = 1", "schema_version = 7"),
            JOINTS_OK,
            "key 'schema_version': is 7",
        ),
        (
            _replace(HEADER, "baud = 1000000", "baud = 12345"),
            JOINTS_OK,
            r"key 'bus.baud': is 12345, allowed: 9600",
        ),
        (_replace(HEADER, "protocol = 2.0", "protocol = 1.0"), JOINTS_OK, "key 'bus.protocol'"),
        (
            _replace(HEADER, "watchdog_ms = 100", "watchdog_ms = 30"),
            JOINTS_OK,
            "key 'bus.watchdog_ms': is 30",
        ),
        (
            _replace(HEADER, "return_delay_us = 0", "return_delay_us = 3"),
            JOINTS_OK,
            "key 'bus.return_delay_us'",
        ),
        (
            _replace(HEADER, 'mjcf = "tiny.xml"', 'mjcf = "nope.xml"'),
            JOINTS_OK,
            "key 'robot.mjcf': file .* not exist",
        ),
        (
            HEADER,
            JOINTS_OK.replace("[joints.c]", "[joints.d]"),
            "key 'joints.c': is missing; the MJCF has joints: a, b, c",
        ),
        (
            HEADER,
            JOINTS_OK + JOINT.format(name="z", id=9, sign=1, low=0, high=1),
            "key 'joints.z': names no joint",
        ),
        (HEADER, JOINTS_OK.replace("id = 3", "id = 1"), "key 'joints.c.id': is 1, already used by joint 'a'"),
        (
            HEADER,
            JOINTS_OK.replace("id = 3", "id = 253"),
            r"key 'joints.c.id': is 253, allowed: an integer in 0..252",
        ),
        (HEADER, JOINTS_OK.replace("sign = -1", "sign = 0"), "key 'joints.b.sign': is 0, allowed: 1 or -1"),
        (
            HEADER,
            JOINTS_OK.replace("max_position = 0.25", "max_position = 0.3"),
            r"key 'joints.c.max_position': is 0.3",
        ),
        (
            HEADER,
            JOINTS_OK.replace("min_position = -1.5", "min_position = -2.5"),
            "joints.b.min_position': is -2.5",
        ),
        (
            HEADER,
            JOINTS_OK.replace("max_position = 0.9", "max_position = -0.95"),
            "joints.a.min_position': is -0.9",
        ),
        (
            HEADER,
            JOINTS_OK.replace('model = "XM430-W350"', 'model = "XQ999"', 1),
            "joints.a.model': is 'XQ999'",
        ),
        (
            HEADER,
            JOINTS_OK.replace("max_velocity = 3.0", "max_velocity = -1", 1),
            "joints.a.max_velocity': is -1",
        ),
        (
            HEADER,
            JOINTS_OK.replace("max_acceleration = 20.0\n", "", 1),
            "joints.a.max_acceleration': is required",
        ),
        (
            HEADER,
            JOINTS_OK.replace("sign = 1", "sign = 1\nspeed = 2", 1),
            "key 'joints.a.speed': unknown key",
        ),
        (
            HEADER,
            JOINTS_OK.replace("offset_ticks = 0", "offset_ticks = 5000", 1),
            "joints.a.offset_ticks': is 5000",
        ),
    ],
)
def test_rejections(tmp_path: Path, header: str, joints: str, message: str) -> None:
    path = write_config(tmp_path, header=header, joints=joints)
    with pytest.raises(ConfigError, match=message) as caught:
        load_robot_config(path)
    assert str(path) in str(caught.value)


def test_malformed_toml(tmp_path: Path) -> None:
    path = write_config(tmp_path, header=HEADER + "[[[", joints="")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_robot_config(path)


def test_an_unlimited_model_joint_takes_the_configs_range_within_a_turn(tmp_path: Path) -> None:
    """MuJoCo Menagerie's OP3 gives its joints no range: the config's range is the one held, up to +/- pi."""
    unlimited = MJCF.format(angle="radian").replace('<joint limited="true" range="-1 1"/>', "")
    for high, accepted in ((0.9, True), (3.5, False)):
        path = write_config(
            tmp_path, joints=JOINTS_OK.replace("max_position = 0.9", f"max_position = {high}", 1)
        )
        (tmp_path / "tiny.xml").write_text(unlimited)
        if accepted:
            assert load_robot_config(path).joints[0].max_position == high
        else:
            with pytest.raises(ConfigError, match=r"joints\.a\.max_position"):
                load_robot_config(path)


def test_unknown_robot_name_lists_shipped() -> None:
    with pytest.raises(InputError, match="robot config 'nosuchrobot' not found"):
        load_robot_config("nosuchrobot")
