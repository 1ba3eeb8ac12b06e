"""The robot-scale scenes the twin plays (tests/twin/test_play_twin.py) pass their dry-run with its robust sweep.

Synth, retarget and the dry-run are CPU-bound: they run here, beside the wall-clock tests, once per test run
(the ``twin_scene`` fixture, tests/twin/conftest.py); the twin's plays then use this very motion and report."""

from __future__ import annotations

import pytest


@pytest.mark.slow(seconds=8)
@pytest.mark.parametrize("name", ["op3/chair_sit", "op3/chair_stand", "op3/box_step_up"])
def test_the_scenes_the_twin_plays_pass_their_dry_run(name, twin_scene) -> None:
    _, report = twin_scene(name)
    assert report["verdict"] == "pass", [c["name"] for c in report["checks"] if not c["passed"]]
    assert report["robust"]["passed"] and report["robust"]["variants"] >= 6
