"""The README's command examples run as written (those that need no hardware), in order, in a fresh folder."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
HARDWARE = ("/dev/tty", "mockbus")  # a real port, or a command that runs until Ctrl-C


def readme_commands() -> list[list[str]]:
    """Every indented ``keyrobot ...`` line of the README's command section, comments stripped."""
    text = README.read_text(encoding="utf-8")
    section = text[text.index("## The commands") : text.index("## File formats")]
    commands = []
    for line in section.splitlines():
        match = re.match(r"^ {4}keyrobot (.*)$", line)
        if match and not any(marker in line for marker in HARDWARE):
            commands.append(shlex.split(match.group(1), comments=True))
    return commands


def test_readme_lists_the_pipeline() -> None:
    names = [command[0] for command in readme_commands()]
    assert names == ["synth", "retarget", "simulate", "play"]


@pytest.mark.slow(seconds=25)
@pytest.mark.skipif(not README.is_file(), reason="README not beside the tests (installed-only run)")
def test_readme_examples_run(tmp_path: Path) -> None:
    for command in readme_commands():
        result = subprocess.run(
            [sys.executable, "-m", "keyrobot", *command],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=300,
            check=False,
        )
        assert result.returncode == 0, (
            f"keyrobot {shlex.join(command)} -> {result.returncode}\n{result.stderr[-2000:]}"
        )
    for name in (
        "motion.npz",
        "motion.bvh",
        "keyposes.png",
        "robot_motion.npz",
        "report.json",
        "robot_motion.playlog.npz",
    ):
        assert (tmp_path / name).is_file(), name
