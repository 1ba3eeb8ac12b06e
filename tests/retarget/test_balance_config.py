"""grasp_disables_balance is gone: an old config that still sets it gets one clear message."""

from __future__ import annotations

import pytest

from keyrobot.errors import ConfigError
from keyrobot.retarget.config import RetargetConfig, load_retarget_config, parse_retarget_section
from keyrobot.robot_config import load_robot_config


@pytest.mark.parametrize("value", [True, False])
def test_an_old_config_with_grasp_disables_balance_is_told_to_delete_it(value: bool) -> None:
    table = {**load_robot_config("op3").section("retarget"), "grasp_disables_balance": value}
    with pytest.raises(ConfigError) as error:
        parse_retarget_section(table, "old.toml")
    assert str(error.value) == (
        "old.toml: key 'retarget.grasp_disables_balance': was removed: balance now holds on every frame, with "
        "hands as push-only contacts of the static-equilibrium test (docs/statics.md); delete the key"
    )


def test_the_shipped_config_has_no_grasp_exemption() -> None:
    config = load_retarget_config(load_robot_config("op3"))
    assert isinstance(config, RetargetConfig) and not hasattr(config, "grasp_disables_balance")
