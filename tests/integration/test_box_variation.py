"""A seeded variation of op3/box_step_up (index 10 of ``benchmarks/bench_variations.py``: the box 12 mm
ahead and 12 mm to the right, turned 1.8 degrees, 44 mm high; the right foot starts 9 mm further back) whose
trailing foot needs a heel lift past a human's tip-toe limit: the ankle rule lifts a rigid robot sole up to
``RIGID_HEEL_LIFT_MAX`` (keyrobot/planning/keyposes.py). With the tip-toe limit (0.6 rad) the robot fell back
off its trailing foot in the nominal dry-run."""

from __future__ import annotations

from pathlib import Path

import pytest

from keyrobot.motion import load_motion, save_motion
from keyrobot.planning.keyposes import RIGID_HEEL_LIFT_MAX
from keyrobot.planning.scenario import parse_scenario
from keyrobot.planning.synthesize import synthesize
from keyrobot.retarget import RetargetOptions, retarget
from keyrobot.robot_config import load_robot_config
from keyrobot.safety import dry_run
from keyrobot.safety.options import DryRunOptions

pytestmark = pytest.mark.slow(seconds=8)

BOX = {"name": "box", "kind": "box", "position": [0.0121, -0.0121, 0.0], "yaw_deg": 1.77,
       "params": {"height": 0.0443, "depth": 0.2, "width": 0.24}}  # fmt: skip
START = [
    {"effector": "l_foot", "target": "ground", "at": [-0.1835, 0.0466]},
    {"effector": "r_foot", "target": "ground", "at": [-0.1893, -0.0540]},
]
ON_BOX = [
    {"effector": "l_foot", "target": "box.top", "offset": [-0.025, 0.045]},
    {"effector": "r_foot", "target": "box.top", "offset": [-0.025, -0.045]},
]
VARIATION = {
    "schema_version": 1,
    "description": "op3/box_step_up, seeded variation 10",
    "character": {"robot": "op3"},
    "objects": [BOX],
    "initial": {"frame": "box", "facing_deg": 0.0, "contacts": START},
    "goals": [{"frame": "box", "facing_deg": 0.0, "contacts": ON_BOX}],
}


def test_a_trailing_robot_heel_lifts_past_the_tiptoe_limit_and_the_step_up_holds(tmp_path: Path) -> None:
    synthesis = synthesize(parse_scenario(VARIATION, "variation 10", "op3_box_step_up"))
    names = [kp.name for kp in synthesis.keyposes]
    prep = synthesis.keyposes[names.index("preparation", names.index("touchdown"))]
    lift = prep.lifts[prep.effector]
    tiptoe = synthesis.scenario.settings.tiptoe_max
    assert tiptoe + 0.05 < lift <= RIGID_HEEL_LIFT_MAX + 1e-9, f"trailing heel lift {lift:.3f} rad"

    character = save_motion(synthesis.motion, tmp_path / "motion.npz")
    robot = load_robot_config("op3")
    motion, _ = retarget(load_motion(character), robot, RetargetOptions(input_path=character))
    report = dry_run(save_motion(motion, tmp_path / "robot.npz"), robot, DryRunOptions(robust=0))
    failed = [
        f"{c['name']} {c['worst']:.4g} at {c['time']:.2f} s" for c in report["checks"] if not c["passed"]
    ]
    assert report["verdict"] == "pass", "; ".join(failed)
