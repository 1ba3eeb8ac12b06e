"""The allowed range of every numeric option of every subcommand, checked while the arguments are parsed.

One table, so a range is written once and every message has the same shape: ``--rate 1e9 is
outside the allowed range 20..1000 Hz``. :func:`apply` wraps each option's ``type``; a float option
missing from the table still has to be finite (no ``nan``, no ``inf``), and so does the number of a
``KEY=NUMBER`` option (``simulate --set``). A value out of range raises :class:`OptionRangeError`,
which argparse lets through (it is no ``ValueError``), so ``keyrobot.cli.main`` prints it as one
line and returns 2 like every other input error.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from keyrobot.playback.limits import HOLD_LAST_RANGE_S as HOLD_LAST_S
from keyrobot.playback.limits import RATE_RANGE_HZ as RATE_HZ


class OptionRangeError(Exception):
    """An option's value outside its range (deliberately not a ``ValueError``: see the module doc)."""

    def __init__(self, command: str, message: str) -> None:
        super().__init__(message)
        self.command = command


@dataclass(frozen=True)
class Range:
    """``low..high`` in ``unit``; ``low_open``: the low end itself is not allowed; ``choices``: only these
    (``what`` names them)."""

    low: float = -math.inf
    high: float = math.inf
    unit: str = ""
    low_open: bool = False
    choices: tuple[int, ...] = ()
    what: str = ""

    def describe(self) -> str:
        """How the message states the range."""
        unit = f" {self.unit}" if self.unit else ""
        if self.choices:
            return "one of " + ", ".join(str(c) for c in self.choices) + unit
        if self.high == math.inf:
            return f"{'>' if self.low_open else '>='} {self.low:g}{unit}"
        low = f"> {self.low:g} and <= " if self.low_open else f"{self.low:g}.."
        return f"{low}{self.high:g}{unit}"

    def allows(self, value: float) -> bool:
        """True when ``value`` is finite and inside."""
        if not math.isfinite(value):
            return False
        if self.choices:
            return value in self.choices
        above = value > self.low if self.low_open else value >= self.low
        return above and value <= self.high


def _bauds() -> tuple[int, ...]:
    from keyrobot.dynamixel.models import STANDARD_BAUDS

    return tuple(STANDARD_BAUDS)


BAUD = "baud"  # placeholder: the standard Dynamixel rates, looked up when the parser is built

RANGES: dict[tuple[str, str], Range | str] = {
    ("synth", "fps"): Range(10.0, 1000.0, "Hz"),
    ("synth", "height"): Range(1.0, 2.5, "m"),
    ("retarget", "margin"): Range(0.0, 0.5, "rad"),
    ("simulate", "rate"): Range(*RATE_HZ, "Hz"),
    ("simulate", "timestep"): Range(0.0005, 0.005, "s"),  # keyrobot.safety.options.TIMESTEP_RANGE
    ("simulate", "robust"): Range(0, 100),
    ("simulate", "seed"): Range(0, 2**32 - 1),
    ("simulate", "jobs"): Range(1, 256),
    ("play", "baud"): BAUD,
    ("play", "rate"): Range(*RATE_HZ, "Hz"),
    ("play", "min_robust_pass_rate"): Range(0.0, 1.0),
    ("play", "read_every"): Range(1, 1000, "cycles"),
    ("play", "max_comm_failures"): Range(1, 1000, "cycles"),
    ("play", "max_tracking_error"): Range(0.0, math.pi, "rad", low_open=True),
    ("play", "max_temperature"): Range(0.0, 100.0, "deg C", low_open=True),
    ("play", "hold_last"): Range(*HOLD_LAST_S, "s"),
    ("scan", "baud"): BAUD,
    ("scan", "latency_ms"): Range(0.0, 255.0, "ms"),
    ("mockbus", "baud"): BAUD,
}


def _checked(
    convert: Callable[[str], Any], allowed: Range | None, command: str, option: str
) -> Callable[[str], Any]:
    """``convert``, then the range check (``OptionRangeError`` naming the option, value and range)."""

    def parse(text: str) -> Any:
        value = convert(text)
        numbers = [v for v in (value if isinstance(value, tuple) else (value,)) if isinstance(v, int | float)]
        for number in numbers:
            if isinstance(number, bool):
                continue
            if allowed is not None and not allowed.allows(number):
                if allowed.choices:
                    why = f"is not {allowed.what}; use {allowed.describe()}"
                else:
                    why = f"is outside the allowed range {allowed.describe()}"
                raise OptionRangeError(command, f"{option} {text} {why}")
            if allowed is None and not math.isfinite(number):
                raise OptionRangeError(
                    command, f"{option} {text}: the number must be finite (not nan or inf)"
                )
        return value

    parse.__name__ = getattr(convert, "__name__", "value")  # argparse's "invalid float value" uses it
    return parse


def apply(command: str, parser: argparse.ArgumentParser) -> None:
    """Wrap the ``type`` of every numeric option of ``parser`` (subcommand ``command``) with its check."""
    for action in parser._actions:
        convert = action.type
        allowed = RANGES.get((command, action.dest))
        if allowed == BAUD:
            allowed = Range(choices=_bauds(), unit="bit/s", what="a standard Dynamixel rate")
        if callable(convert) and convert is not str and action.option_strings:  # a Path passes through
            option = max(action.option_strings, key=len)
            action.type = _checked(convert, allowed if isinstance(allowed, Range) else None, command, option)


def check_together(args: argparse.Namespace) -> None:
    """The checks that involve two options (``InputError``), run after parsing."""
    from keyrobot.errors import InputError

    if getattr(args, "command", "") == "simulate":
        rate, step = getattr(args, "rate", None), getattr(args, "timestep", None)
        if rate and step and step > 1.0 / rate + 1e-12:
            raise InputError(
                f"--timestep {step:g} s is longer than the command period 1/--rate = {1.0 / rate:g} s: "
                "the dry-run would skip commands the servos receive; use a shorter --timestep or a lower --rate"
            )
