"""own_body_config: the corrections a scaled human needs are dropped, the own-body swing clearance applies."""

from __future__ import annotations

from dataclasses import replace

from keyrobot.retarget.config import RetargetConfig
from keyrobot.retarget.pipeline import own_body_config


def test_the_own_body_swing_clearance_replaces_the_scaled_one():
    config = replace(RetargetConfig(), swing_clearance=0.02, own_body_swing_clearance=0.01)
    own = own_body_config(config)
    assert own.swing_clearance == 0.01 and own.own_body and own.scale == 1.0
    assert own_body_config(replace(config, own_body_swing_clearance=None)).swing_clearance == 0.02
