"""The README's command examples run as written (those that need no hardware), in order, in a fresh folder.

The commands up to the first ``play`` run here (CPU-bound, beside the other tests); ``play`` itself runs on the
emulated bus in tests/test_readme_play.py, one of the wall-clock modules (tests/conftest.py), on their output."""

from __future__ import annotations

import pytest

from tests.readme import README, pipeline_run, readme_commands


def test_readme_lists_the_pipeline() -> None:
    names = [command[0] for command in readme_commands()]
    assert names == ["synth", "retarget", "simulate", "play"]


@pytest.mark.slow(seconds=18)
@pytest.mark.skipif(not README.is_file(), reason="README not beside the tests (installed-only run)")
def test_readme_examples_run(once_per_run) -> None:
    folder, outcomes = pipeline_run(once_per_run)
    assert [o["command"].split()[0] for o in outcomes] == ["synth", "retarget", "simulate"]
    for outcome in outcomes:
        assert outcome["code"] == 0, f"keyrobot {outcome['command']} -> {outcome['code']}\n{outcome['stderr']}"
    for name in ("motion.npz", "motion.bvh", "keyposes.png", "robot_motion.npz", "report.json", "dry_run.mp4"):
        assert (folder / name).is_file(), name
