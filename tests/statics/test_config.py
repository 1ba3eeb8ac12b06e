"""The [statics] table: defaults, ranges and messages that name the key."""

from __future__ import annotations

import pytest

from keyrobot.errors import ConfigError
from keyrobot.robot_config import load_robot_config
from keyrobot.statics import StaticsConfig, parse_statics_section


def test_defaults_and_values() -> None:
    assert parse_statics_section({}) == StaticsConfig()
    parsed = parse_statics_section(
        {"holding_torque_fraction": 0.5, "friction_margin": 0.1, "stall_torque": 4.1}
    )
    assert parsed == StaticsConfig(0.5, 0.1, 4.1)


@pytest.mark.parametrize(
    ("table", "message"),
    [
        (
            {"holding_torque_fraction": 1.5},
            "op3.toml: key 'statics.holding_torque_fraction': is 1.5, allowed range [0.05, 1.0]",
        ),
        (
            {"friction_margin": True},
            "op3.toml: key 'statics.friction_margin': is True, allowed: a number in [0.0, 0.9]",
        ),
        (
            {"stall": 4.1},
            "op3.toml: key 'statics.stall': unknown key; allowed: friction_margin, holding_torque_fraction, stall_torque",
        ),
    ],
)
def test_bad_values_name_the_key_and_range(table: dict, message: str) -> None:
    with pytest.raises(ConfigError) as error:
        parse_statics_section(table, "op3.toml")
    assert str(error.value) == message


def test_the_shipped_op3_table_is_valid() -> None:
    config = parse_statics_section(load_robot_config("op3").section("statics"))
    assert config.stall_torque == pytest.approx(4.1)


def test_stall_torque_falls_back_to_the_actuators() -> None:
    import numpy as np

    assert list(StaticsConfig().stall(np.array([5.0, 3.0]))) == [5.0, 3.0]
    assert list(StaticsConfig(stall_torque=4.1).stall(np.array([5.0, 3.0]))) == [4.1, 4.1]
