"""Acceptance of the OP3's hand-and-object scenes (issue 13): ``op3/bicycle_mount`` and ``op3/ladder_climb``.

The bicycle runs the whole pipeline from its scenario file (synth -> retarget -> dry-run, the library calls the
CLI makes); what holds is asserted, what does not is a strict xfail whose reason is the measured one. The ladder
runs synth and its structure (rungs climbed, limbs moved, final rung) is asserted on the plan; its retarget
(5500 frames, 58 s on the two-core VM; it stops on 9 misses) is not part of the suite, see docs/scenarios.md.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from keyrobot.errors import PlanningError
from keyrobot.motion import load_motion
from keyrobot.planning.scenario import load_scenario, parse_scenario
from keyrobot.planning.synthesize import synthesize
from keyrobot.resources import scenario_path
from keyrobot.retarget.misses import contact_misses
from keyrobot.safety import dry_run

pytestmark = pytest.mark.slow(seconds=25)

BICYCLE_DRY_RUN = (
    "dry-run (nominal, robust 0) fails: the saddle (50 mm wide) is narrower than the thighs' contact lines (70 mm "
    "apart), so the seated thighs rest on its edges 2.5 mm above where the plan puts them; the robot sits 20 mm ahead "
    "of its plan (the thighs rub the saddle's edges from the first frame, 0.6 mm away standing astride), the feet "
    "lose the floor (planned 8.5 N each), the right foot reaches its pedal early (r_knee saturates at 4.6 s) and "
    "the left ankle hits the bicycle (106 N at 7.8 s); it does not fall"
)


@pytest.fixture(scope="module")
def bicycle(shipped_pipeline) -> dict:
    """op3/bicycle_mount through synth and retarget (saved as the CLI does): robot motion, report, path.

    From ``shipped_pipeline`` (tests/conftest.py: those calls, once per run), which
    tests/retarget/test_acceptance.py shares: the retarget was run twice per suite before."""
    _, robot_path, report = shipped_pipeline("op3/bicycle_mount")
    return {"robot_motion": load_motion(robot_path), "report": report, "robot_path": robot_path}


def test_bicycle_retarget_keeps_every_contact_within_10_mm(bicycle: dict) -> None:
    report = bicycle["report"]
    assert contact_misses(report) == []
    assert max(c["position_error_mm"] for c in report["contacts"]) <= 10.0


def test_bicycle_ends_seated_with_soles_on_pedals_and_forearms_on_handlebars_in_the_plan(bicycle: dict) -> None:
    motion = bicycle["robot_motion"]
    last = {name: motion.target_names[int(i)] if i >= 0 else None
            for name, i in zip(motion.contact_names, motion.contact_targets[-1], strict=True)}  # fmt: skip
    assert last == {
        "l_foot": "bicycle.pedal_left", "r_foot": "bicycle.pedal_right", "l_hand": "bicycle.handlebar_left",
        "r_hand": "bicycle.handlebar_right", "pelvis": "bicycle.saddle",
    }  # fmt: skip


@pytest.mark.xfail(reason=BICYCLE_DRY_RUN, strict=True)
def test_bicycle_passes_the_dry_run(bicycle: dict) -> None:
    from keyrobot.safety.options import DryRunOptions

    report = dry_run(bicycle["robot_path"], options=DryRunOptions(robust=0))
    failed = [c["name"] for c in report["checks"] if not c["passed"]]
    assert report["verdict"] == "pass", failed


def test_the_old_bicycle_fails_synth_naming_the_rear_pedal_and_the_ankle() -> None:
    """Level 35 mm cranks under the saddle: the flat sole on the rear pedal needs the ankle past its range."""
    import tomllib

    path = scenario_path("op3/bicycle_mount")
    data = tomllib.loads(Path(path).read_text())
    data["objects"][0]["params"].update(saddle_setback=0.0, crank_length=0.035, crank_angle=0.0, pedal_offset=0.05)
    scenario = parse_scenario(data, str(path), "op3/bicycle_mount", None, "0")
    with pytest.raises(PlanningError, match=r"^l_foot: bicycle\.pedal_left needs l_ank_flex = -1\.\d\d rad at the goal "
                       r"key-pose, past its range \[-0\.69, 0\.77\] rad by 0\.[1-9]\d rad \(a flat sole"):  # fmt: skip
        synthesize(scenario)


@pytest.fixture(scope="module")
def ladder():
    return synthesize(load_scenario("op3/ladder_climb"))


def _rung(target: str) -> int:
    match = re.fullmatch(r"ladder\.rung\[(\d+)\]", target)
    return int(match.group(1)) if match else -1


def test_ladder_climbs_four_rungs_moving_each_limb_up_four_times(ladder) -> None:
    moves = {e: 0 for e in ("l_foot", "r_foot", "l_hand", "r_hand")}
    for kp in ladder.keyposes:
        if kp.name == "touchdown" and kp.effector in moves:
            before = next(p for p in ladder.keyposes if p.transition == kp.transition and p.name == "preparation"
                          and p.effector == kp.effector)  # fmt: skip
            assert _rung(kp.contacts[kp.effector].target) > _rung(before.contacts[kp.effector].target)
            moves[kp.effector] += 1
    assert min(moves.values()) >= 4, moves
    first, last = ladder.keyposes[0].contacts, ladder.keyposes[-1].contacts
    climbed = _rung(last["l_foot"].target) - _rung(first["l_foot"].target)
    assert climbed >= 4
    assert min(_rung(last["l_foot"].target), _rung(last["r_foot"].target)) >= 3


def test_ladder_keeps_the_flat_soles_inside_the_ankle_range(ladder) -> None:
    sk, m = ladder.skeleton, ladder.motion
    for side in "lr":
        j = sk.joint_index(f"{side}_ank_flex")
        on_rung = np.array([t is not None and t.startswith("ladder.") for t in m.contact_target_of(f"{side}_foot")])
        q = m.joint_positions[on_rung, m.joint_index(f"{side}_ank_flex")]
        assert q.min() >= sk.lower[j] - 0.02 and q.max() <= sk.upper[j] + 0.02
