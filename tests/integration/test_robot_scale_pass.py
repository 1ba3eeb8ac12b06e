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
    "op3/box_step_up": "the nominal run fails planned_support only: after the first lift-off the left sole "
    "hovers within the 5 mm contact lead for ~1.5 s (the IK's left ankle pitch zig-zags by 0.003-0.01 rad from "
    "frame to frame after the stance ends, so the retiming crawls), and the dry-run's unloaded foot touches "
    "57 % of its labelled 0-2.81 s span (75 % needed); robust 0/6: the same in 5 variants, the trailing toe "
    "catches the box's front edge at lift-off (2.3 N, slip 5.9-6.6 mm) in 2, l_knee tracking 0.186 rad (0.18) "
    "in 1, slip 6.3 mm of r_foot on the box top at the end in 1",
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
