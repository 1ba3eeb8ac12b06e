"""The shipped scenarios, synthesised with the synth library and retargeted onto the OP3.

Measured independently of the retarget report (fresh MuJoCo model, scipy hull). Where the
OP3 cannot follow a scenario, the test is an xfail whose reason says why, and a separate
test checks that the report names the contact, the miss and the cause.
"""

from __future__ import annotations

import numpy as np
import pytest

from keyrobot.robot_config import RobotConfig
from keyrobot.scene import scene_from_dict
from tests.retarget.support import com_margins, measure, quasi_static_mask, stance_runs

SCENARIOS = ("chair_sit", "chair_stand", "box_step_up", "bicycle_mount", "ladder_climb")
FEET = {"l_foot": "l_sole", "r_foot": "r_sole"}
SUPPORTS = {
    "l_foot": ("l_sole", 0.0635, 0.039),
    "r_foot": ("r_sole", 0.0635, 0.039),
    "pelvis": ("sit", 0.03, 0.05),
}
MARGIN = 0.05
SLIDE_LIMITATIONS = {
    "bicycle_mount": "the OP3 cannot mount the scaled bicycle: the handlebars are ~0.3 m out of reach and the "
    "saddle 5 cm off; the stance rows become infeasible and the feet are dragged",
}


# ``shipped`` (tests/retarget/conftest.py) is synthesised and retargeted once per run (tests/conftest.py)
pytestmark = pytest.mark.slow(seconds=12)


@pytest.fixture(scope="module")
def measured(shipped: dict, op3: RobotConfig) -> dict:
    return {name: measure(robot_motion, op3) for name, (_, robot_motion, _) in shipped.items()}


@pytest.mark.parametrize("name", SCENARIOS)
def test_every_frame_inside_position_velocity_acceleration_limits(
    name: str, measured: dict, op3: RobotConfig
) -> None:
    m = measured[name]
    assert m.limit_margin.min() >= MARGIN - 1e-9
    assert np.all(np.abs(m.velocity) <= op3.max_velocity)
    assert np.all(np.abs(m.acceleration) <= op3.max_acceleration)


@pytest.mark.parametrize("name", SCENARIOS)
def test_no_self_collision(name: str, measured: dict) -> None:
    assert measured[name].self_penetration <= 0.0


@pytest.mark.parametrize(
    "name",
    [
        pytest.param(n, marks=pytest.mark.xfail(reason=SLIDE_LIMITATIONS[n], strict=True))
        if n in SLIDE_LIMITATIONS
        else n
        for n in SCENARIOS
    ],
)
def test_supporting_feet_slide_less_than_2_mm(name: str, shipped: dict, measured: dict) -> None:
    _, robot_motion, _ = shipped[name]
    for effector, site in FEET.items():
        for start, end in stance_runs(robot_motion, effector):
            p = measured[name].sites[site][start:end]
            assert np.linalg.norm(p - p[0], axis=1).max() < 0.002, (
                effector,
                float(robot_motion.times[start]),
            )


@pytest.mark.parametrize("name", SCENARIOS)
def test_contacts_hit_within_5_mm_or_the_report_says_why(name: str, shipped: dict) -> None:
    _, _, report = shipped[name]
    assert report["contacts"]
    for contact in report["contacts"]:
        if contact["position_error_mm"] <= 5.0:
            assert contact["reached"] and contact["reason"] is None
        else:
            assert not contact["reached"]
            assert contact["reason"].startswith(f"misses by {contact['position_error_mm']:.1f} mm at t = ")
            assert any(
                word in contact["reason"] for word in ("reach", "limit", "collision", "balance", "precedence")
            )


@pytest.mark.parametrize("name", ("chair_sit", "chair_stand", "box_step_up"))
def test_com_inside_support_polygon_by_the_margin_in_quasi_static_frames(
    name: str, shipped: dict, measured: dict
) -> None:
    _, robot_motion, _ = shipped[name]
    mask = quasi_static_mask(robot_motion)
    assert mask.sum() > 50
    margins = com_margins(robot_motion, measured[name], SUPPORTS)[mask]
    assert not np.isnan(margins).any()
    assert margins.min() >= 0.01


@pytest.mark.parametrize("name", ("chair_sit", "box_step_up"))
def test_scene_is_scaled_and_carried(name: str, shipped: dict) -> None:
    character, robot_motion, report = shipped[name]
    scale = robot_motion.metadata["robot"]["scale"]
    assert scale == pytest.approx(report["scale"])
    original = scene_from_dict(character.metadata["scene"])
    scaled = robot_motion.metadata["scene"]
    for target, entry in original.targets.items():
        if target == "ground":
            continue
        found = [o["targets"][target] for o in scaled["objects"] if target in o.get("targets", {})]
        assert found and np.allclose(found[0]["pos"], scale * np.asarray(entry.pos))
    retimed = [k["time"] for k in robot_motion.metadata["keyposes"]]
    assert retimed == sorted(retimed) and retimed[-1] <= robot_motion.times[-1] + 1e-9
    assert len(robot_motion.metadata["quasi_static"]) == len(character.metadata["quasi_static"])
