"""The README's command examples, and one run of those that need no bus, shared by every worker of a test run."""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"
HARDWARE = ("/dev/tty", "mockbus")  # a real port, or a command that runs until Ctrl-C
BUS_COMMANDS = ("play",)  # stream to a (here: emulated) bus against the wall clock: tests/test_readme_play.py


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


def run_command(command: list[str], folder: Path, env: dict[str, str] | None = None) -> dict:
    """``keyrobot COMMAND`` as a user types it, in ``folder`` (``env``: added to the environment): its exit code
    and the end of its stderr."""
    result = subprocess.run(
        [sys.executable, "-m", "keyrobot", *command],
        cwd=folder,
        env={**os.environ, **(env or {})},
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    return {"command": shlex.join(command), "code": result.returncode, "stderr": result.stderr[-2000:]}


def pipeline_run(once_per_run: Callable[..., Path | None]) -> tuple[Path, list[dict]]:
    """The README's commands up to the first bus command, run in order in one folder once per test run
    (``once_per_run``); returns the folder and each command's outcome (:func:`run_command`)."""

    def fill(folder: Path) -> None:
        outcomes = []
        for command in readme_commands():
            if command[0] in BUS_COMMANDS:
                break
            # llvmpipe renders the video on one thread: on every core it starved the wall-clock tests beside it
            outcomes.append(run_command(command, folder, {"LP_NUM_THREADS": "1"}))
            if outcomes[-1]["code"] != 0:
                break
        (folder / "outcomes.json").write_text(json.dumps(outcomes))

    folder = once_per_run("readme-pipeline", fill)
    assert folder is not None
    return folder, json.loads((folder / "outcomes.json").read_text())
