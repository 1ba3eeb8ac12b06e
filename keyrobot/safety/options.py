"""Options of a dry-run; importing this module does not import MuJoCo (the CLI parser and the gate use it)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

from keyrobot.errors import InputError

STARTS = ("first_frame", "stand")
DEFAULT_RATE_HZ = 125.0
# The physics step the dry-run is validated at; the playback gate refuses a report made at another.
DEFAULT_TIMESTEP = 0.002
TIMESTEP_RANGE = (0.0005, 0.005)
RATE_RANGE = (10.0, 1000.0)


@dataclass(frozen=True)
class DryRunOptions:
    """How to run: streaming rate [Hz], physics step [s], start procedure, threshold overrides, robustness.

    ``robust`` None runs the robot config's ``[safety] robust_variants``; 0 runs none (the report then
    carries no robust run, and ``play`` refuses it unless told ``--min-robust-pass-rate 0``).
    """

    rate_hz: float = DEFAULT_RATE_HZ
    timestep: float = DEFAULT_TIMESTEP
    start: str = "first_frame"
    thresholds: dict[str, float] = field(default_factory=dict)
    robust: int | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        _in_range("rate_hz (--rate)", self.rate_hz, RATE_RANGE, "Hz")
        _in_range("timestep (--timestep)", self.timestep, TIMESTEP_RANGE, "s")
        if self.start not in STARTS:
            raise InputError(f"start '{self.start}' is unknown; allowed: {', '.join(STARTS)}")
        if self.robust is not None and (
            isinstance(self.robust, bool) or not isinstance(self.robust, int) or not 0 <= self.robust <= 100
        ):
            raise InputError(f"robust (--robust) is {self.robust!r}, allowed: an integer in [0, 100]")

    def settings(self) -> dict[str, Any]:
        """The ``settings`` block of the report."""
        out = asdict(self)
        out.pop("robust"), out.pop("seed")
        return out


def _in_range(name: str, value: Any, bounds: tuple[float, float], unit: str) -> None:
    low, high = bounds
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not (math.isfinite(value) and low <= value <= high)
    ):
        raise InputError(f"{name} is {value!r}, allowed range [{low:g}, {high:g}] {unit}")
