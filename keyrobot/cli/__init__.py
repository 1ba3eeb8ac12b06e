"""The ``keyrobot`` command: parses arguments, calls one stage, prints the result.

Each subcommand lives in its own module under ``keyrobot.cli`` and exposes
``register(subparsers)``; this module only assembles them and turns keyrobot
errors into one clear line and an exit code.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import NoReturn

from keyrobot import __version__
from keyrobot.errors import KeyrobotError

_SUBCOMMANDS = ("synth", "retarget", "simulate", "play", "scan", "mockbus", "demo")


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (exit 2), like every other keyrobot error."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every subcommand registered, numeric options range-checked."""
    from importlib import import_module

    from keyrobot.cli.ranges import apply

    parser = _Parser(
        prog="keyrobot",
        description="Synthesise multi-contact motions, retarget them onto a servo humanoid, "
        "dry-run them in MuJoCo and play them on Dynamixel servos.",
    )
    parser.add_argument("--version", action="version", version=f"keyrobot {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    subparsers.required = True
    for name in _SUBCOMMANDS:
        import_module(f"keyrobot.cli.{name}_cmd").register(subparsers)
        apply(name, subparsers.choices[name])
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``keyrobot`` console script; returns the exit code."""
    from keyrobot.cli.outputs import check_outputs
    from keyrobot.cli.ranges import OptionRangeError, check_together

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except OptionRangeError as error:
        print(f"keyrobot {error.command}: error: {error}", file=sys.stderr)
        return 2
    try:
        check_together(args)
        check_outputs(args)
        return int(args.func(args) or 0)
    except KeyrobotError as error:
        print(f"keyrobot {args.command}: error: {error}", file=sys.stderr)
        return error.exit_code
    except KeyboardInterrupt:
        print(f"keyrobot {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
