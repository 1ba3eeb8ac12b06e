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


def test_a_plan_on_the_robots_body_is_held_on_the_measured_seat_not_the_configured_one():
    """op3.toml overrides the seat (sit site, support strip) for scaled-human plans; the planner of an own-body plan
    seats the measured strip (robot_body.Seat), and so must the retargeting."""
    import numpy as np

    from keyrobot.retarget.config import load_retarget_config
    from keyrobot.robot_body import robot_body
    from keyrobot.robot_config import load_robot_config

    robot = load_robot_config("op3")
    config, seat = load_retarget_config(robot), robot_body(robot).seat
    assert config.effector("pelvis").site == "sit"  # the configured override, for scaled humans
    own = own_body_config(config).effector("pelvis")
    assert own.site == "sit_measured"
    assert own.support_patch == (seat.half_length, seat.half_width)
    np.testing.assert_allclose(own.support_polygon, seat.patch)
    site = next(s for s in config.extra_sites if s.name == "sit_measured")
    np.testing.assert_allclose(site.pos, seat.point)
    # the weights and contact settings stay the configured ones
    assert own.contact_weight == config.effector("pelvis").contact_weight
    assert own.orientation and not own.match_forward and own.forward_offset == 0.0
