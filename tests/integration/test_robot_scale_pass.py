"""Acceptance: the robot-scale scenes (``configs/scenarios/op3/``, planned on the OP3's own body),
synthesised, retargeted and dry-run in MuJoCo with every check at the op3.toml thresholds and the default
robust sweep (6 variants, 5 must pass), get the verdict "pass".

The same shape as test_shipped_pass.py: the whole pipeline from the scenario file through the library calls
the CLI uses (synth and retarget by the session fixture ``shipped_pipeline`` of tests/conftest.py, the
dry-run here). A failing check is named in the assertion with its worst value and threshold.
"""

from __future__ import annotations

import pytest

from keyrobot.safety import dry_run

# scenes that do not pass yet, with the measured reason (strict: a pass fails the xfail)
NOT_YET: dict[str, str] = {
    "op3/box_step_up": "no fall any more (the trailing heel rises once the CoM is over its ball and the box foot; "
    "the step is 0.155 m), but the nominal run fails torque_saturation 3.31 N m (3.3) on l_knee at 2.32 s (the "
    "lead knee folds to 2.1 rad at 2.3 rad/s in the swing and lags 0.14 rad), slip 7.0 mm of l_foot on the "
    "ground at 0.63 s and planned_support (l_foot touches 59 % of its labelled 0-1.71 s span: the swing foot "
    "hovers within 1 mm of the floor for ~0.5 s after lift-off and drags on it as the stance side sags); "
    "robust 0/6, every variant on slip and planned_support",
}


def _params(names: list[str]) -> list:
    return [
        pytest.param(n, marks=pytest.mark.xfail(reason=NOT_YET[n], strict=True)) if n in NOT_YET else n
        for n in names
    ]


pytestmark = pytest.mark.slow(seconds=6)


@pytest.mark.parametrize("name", _params(["op3/box_step_up"]))
def test_robot_scale_scene_passes_the_dry_run(name: str, shipped_pipeline) -> None:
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
    failed.append(f"robust pass rate {robust['pass_rate']:.3f}: " + str([v["failed"] for v in robust["results"]]))
    assert report["verdict"] == "pass", f"{name}: " + "; ".join(failed)
