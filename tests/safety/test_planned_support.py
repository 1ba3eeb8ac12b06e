"""The "planned support is real" check: passes on a stand whose planned forces match, fires on a planned
hand contact that never touches and on a foot the plan loads far more than the simulation does."""

from __future__ import annotations

from dataclasses import replace

import motions as M  # noqa: N812
import numpy as np
import pytest

from keyrobot.safety import DryRunOptions, dry_run
from keyrobot.safety.checks.support import FORCE_RATIO, TOUCH_FRACTION

NOMINAL = DryRunOptions(robust=0)  # the check under test is the nominal run's

WEIGHT = 3.15 * 9.81  # N, about the OP3's


def _with_plan(motion, newtons: dict[str, float], hand: bool = False):
    """``motion`` with a planned force per effector (constant) and, with ``hand``, a planned r_hand on the ground."""
    names, targets = motion.contact_names, motion.contact_targets
    if hand:
        names = (*names, "r_hand")
        targets = np.hstack([targets, np.zeros((motion.num_frames, 1), np.int32)])
    forces = np.tile([newtons.get(n, 0.0) for n in names], (motion.num_frames, 1))
    metadata = {**motion.metadata, "planned_forces": {"effectors": list(names), "newtons": forces.tolist()}}
    return replace(motion, contact_names=names, contact_targets=targets, metadata=metadata)


def _check(report: dict) -> dict:
    return next(c for c in report["checks"] if c["name"] == "planned_support")


def test_a_stand_whose_feet_carry_their_planned_load_passes(saved) -> None:
    path = saved(
        "stand_planned", lambda c: _with_plan(M.hold_stand(c), {"l_foot": WEIGHT / 2, "r_foot": WEIGHT / 2})
    )
    report = dry_run(path, options=NOMINAL)
    check = _check(report)
    assert check["passed"] and check["worst"] == 0.0
    rows = {r["effector"]: r for r in report["planned_support"]}
    assert set(rows) == {"l_foot", "r_foot"}
    for row in rows.values():
        assert row["planned_force_n"] == pytest.approx(WEIGHT / 2, rel=0.01)
        assert row["touch_fraction"] >= TOUCH_FRACTION
        assert row["simulated_force_n"] >= FORCE_RATIO * row["planned_force_n"]


def test_a_planned_hand_contact_that_never_touches_fails_naming_it(saved) -> None:
    path = saved(
        "stand_hand_in_air",
        lambda c: _with_plan(M.hold_stand(c), {"l_foot": WEIGHT / 2, "r_foot": WEIGHT / 2}, hand=True),
    )
    report = dry_run(path, options=NOMINAL)
    check = _check(report)
    assert not check["passed"] and "planned_support" in report["failed"]
    assert check["where"] == "r_hand/ground"
    assert check["worst"] == pytest.approx(1.0)  # touching 0 % of its span (needs 75 %)
    hand = next(r for r in report["planned_support"] if r["effector"] == "r_hand")
    assert hand["touch_fraction"] == 0.0


def test_a_foot_loaded_far_beyond_what_it_carries_fails_naming_it(saved) -> None:
    path = saved(
        "stand_overplanned",
        lambda c: _with_plan(M.hold_stand(c), {"l_foot": 3 * WEIGHT, "r_foot": WEIGHT / 2}),
    )
    check = _check(dry_run(path, options=NOMINAL))
    assert not check["passed"] and check["where"] == "l_foot/ground"
    # about half the weight on the left foot against three planned: 1 - (0.5 / 3) / 0.33 ~ 0.5
    assert 0.3 < check["worst"] < 0.7


def test_support_is_judged_on_the_retarget_stance_not_on_a_label_the_contact_lead_extended(saved) -> None:
    """A hand labelled on the ground (the labels may run longer than the IK's stance by a contact lead) that never
    touches fails; recorded as no stance of the retarget (``ik_stances`` lists only the feet), it is not planned
    support, and the check passes on the feet's stances."""

    def build(c):
        motion = _with_plan(M.hold_stand(c), {"l_foot": WEIGHT / 2, "r_foot": WEIGHT / 2}, hand=True)
        n = motion.num_frames
        stances = [["l_foot", "ground", 0, n], ["r_foot", "ground", 0, n]]
        return replace(motion, metadata={**motion.metadata, "ik_stances": stances})

    report = dry_run(saved("stand_hand_lead_only", build), options=NOMINAL)
    assert _check(report)["passed"], _check(report)
    assert {r["effector"] for r in report["planned_support"]} == {"l_foot", "r_foot"}
