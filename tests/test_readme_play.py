"""The README's ``play`` examples (those that need no hardware) on the output of its earlier commands
(tests/readme.py: run once per test run, by whichever worker asks first)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from tests.readme import BUS_COMMANDS, README, pipeline_run, readme_commands, run_command


@pytest.mark.skipif(not README.is_file(), reason="README not beside the tests (installed-only run)")
def test_readme_play_examples_run(once_per_run, tmp_path: Path) -> None:
    folder, outcomes = pipeline_run(once_per_run)
    assert outcomes and all(o["code"] == 0 for o in outcomes), "the README's earlier commands failed: test_readme.py"
    shutil.copytree(folder, tmp_path, dirs_exist_ok=True)  # play writes its log beside the motion
    plays = [command for command in readme_commands() if command[0] in BUS_COMMANDS]
    assert plays
    for command in plays:
        outcome = run_command(command, tmp_path)
        assert outcome["code"] == 0, f"keyrobot {outcome['command']} -> {outcome['code']}\n{outcome['stderr']}"
    assert (tmp_path / "robot_motion.playlog.npz").is_file()
