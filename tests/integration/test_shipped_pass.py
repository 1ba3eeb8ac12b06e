"""Acceptance: the shipped ground scenarios and the robot-scale ground scenes (op3/chair_sit, op3/chair_stand,
op3/box_step_up),
synthesised, retargeted onto the OP3 and dry-run in MuJoCo with every check at the op3.toml thresholds and the default robust sweep (6 variants, 5 must pass), get
the verdict "pass".

Each test runs the whole pipeline from the scenario file: synth -> retarget -> simulate, through the
library calls the CLI uses (synth and retarget by the session fixture ``shipped_pipeline`` of
tests/conftest.py, which the retarget tests share; the dry-run here). A failing
check is named in the assertion with its worst value and threshold.
"""

from __future__ import annotations

import pytest

from keyrobot.safety import dry_run

# scenarios that do not pass yet, with the measured reason (strict: a pass fails the xfail)
NOT_YET: dict[str, str] = {}


def _params(names: list[str]) -> list:
    return [
        pytest.param(n, marks=pytest.mark.xfail(reason=NOT_YET[n], strict=True)) if n in NOT_YET else n
        for n in names
    ]


pytestmark = pytest.mark.slow(seconds=6)


@pytest.mark.parametrize(
    "name",
    _params(
        ["chair_sit", "chair_stand", "box_step_up", "op3/chair_sit", "op3/chair_stand", "op3/box_step_up"]
    ),
)
def test_shipped_scenario_passes_the_dry_run(name: str, shipped_pipeline) -> None:
    _, robot_path, _ = shipped_pipeline(name)
    report = dry_run(robot_path)
    failed = [
        f"{c['name']}: worst {c['worst']:.4g} {c['unit']} (threshold {c['threshold']:.4g}) at "
        f"{c['time']:.2f} s, {c['where']}"
        for c in report["checks"]
        if not c["passed"]
    ]
    robust = report["robust"]
    assert robust["variants"] == 6 and robust["min_pass_rate"] == 0.8  # the default sweep of op3.toml
    failed += [
        f"robust pass rate {robust['pass_rate']:.3f}: " + str([v["failed"] for v in robust["results"]])
    ]
    assert report["verdict"] == "pass", f"{name}: " + "; ".join(failed)
