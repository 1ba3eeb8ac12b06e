"""The seat-approach CoM margin: which frames the feet may hold the CoM by the smaller margin."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np

from keyrobot.retarget.balance import approach_frames
from keyrobot.retarget.config import RetargetConfig
from keyrobot.retarget.pipeline import seat_approach_margins


def test_approach_frames_are_the_window_before_each_touchdown():
    times = np.arange(10) * 0.1
    contact = np.array([0, 0, 0, 0, 1, 1, 0, 0, 1, 1], bool)
    got = approach_frames(contact, times, 0.2)
    assert np.flatnonzero(got).tolist() == [2, 3, 6, 7]
    assert not approach_frames(np.zeros(10, bool), times, 5.0).any()
    assert approach_frames(contact, times, 0.0).sum() == 0


def _seat_effectors():
    return [SimpleNamespace(mapping=SimpleNamespace(effector=name)) for name in ("l_foot", "pelvis")]


def test_the_margin_is_relaxed_while_landing_and_seated_but_not_before_standing_up():
    config = replace(RetargetConfig(), com_margin=0.02, seat_approach_margin=0.01, support_lookahead=0.2)
    times = np.arange(14) * 0.1
    seat = np.array([0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1, 0, 0, 0], bool)
    supporting = np.column_stack([np.ones(14, bool), seat])
    margin = seat_approach_margins(config, _seat_effectors(), supporting, times)
    relaxed = np.flatnonzero(margin < 0.02).tolist()
    # the approach (frames 3, 4), seated after landing (5-8), not the last 0.2 s before standing up (9, 10)
    assert relaxed == [3, 4, 5, 6, 7, 8]


def test_a_motion_that_starts_seated_keeps_the_full_margin_until_it_stands():
    config = replace(RetargetConfig(), com_margin=0.02, seat_approach_margin=0.01, support_lookahead=0.2)
    times = np.arange(10) * 0.1
    seat = np.array([1, 1, 1, 1, 1, 1, 0, 0, 0, 0], bool)
    supporting = np.column_stack([np.ones(10, bool), seat])
    margin = seat_approach_margins(config, _seat_effectors(), supporting, times)
    assert np.all(margin == 0.02)


def test_no_relaxation_without_the_setting_or_a_seat():
    times = np.arange(6) * 0.1
    supporting = np.column_stack([np.ones(6, bool), np.array([0, 0, 1, 1, 1, 1], bool)])
    assert seat_approach_margins(RetargetConfig(), _seat_effectors(), supporting, times) is None
    config = replace(RetargetConfig(), com_margin=0.02, seat_approach_margin=0.01)
    feet = [SimpleNamespace(mapping=SimpleNamespace(effector="l_foot"))]
    assert seat_approach_margins(config, feet, supporting[:, :1], times) is None
