"""The check interface: one small class per check, each returning a ``CheckResult``."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Literal, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from keyrobot.safety.context import Context


_EPS = 1e-9  # round-off allowance in comparisons with a threshold


class CheckResult(NamedTuple):
    """The outcome of one check, as written into the report.

    ``worst`` is the most critical value over the run (a maximum, or a minimum for
    margins), at motion time ``time`` [s] (negative: before the motion starts),
    nearest motion ``frame``, on body/joint ``where``.
    """

    name: str
    passed: bool
    threshold: float
    unit: str
    worst: float
    time: float
    frame: int
    where: str
    detail: str
    origin: str

    def utilisation(self) -> float:
        """How close to failing: 1.0 at the threshold, > 1 when failed (margins are inverted)."""
        if self.name == "balance":
            if self.worst <= 0:
                return 1.0 + abs(self.worst) / max(abs(self.threshold), 1e-3)
            return max(self.threshold, 1e-3) / self.worst
        if self.name == "contact_load":  # the share of the weight missing, against the share allowed missing
            return max(0.0, 1.0 - self.worst) / max(1.0 - self.threshold, 1e-6)
        if self.threshold > 0:
            return self.worst / self.threshold
        return 0.0 if self.worst <= 0 else 1.0 + self.worst


class Check(ABC):
    """A check: a name, a unit, the threshold key it reads and whether smaller or larger is worse."""

    name: str = ""
    unit: str = ""
    threshold_key: str = ""
    direction: Literal["max", "min"] = "max"

    @abstractmethod
    def evaluate(self, ctx: Context) -> CheckResult:
        """Compute the check over the recorded run."""

    def result(
        self,
        ctx: Context,
        worst: float,
        row: int,
        where: str,
        detail: str = "",
        threshold: float | None = None,
    ) -> CheckResult:
        """Build the result for the worst ``row`` (a physics step index, -1 when nothing happened)."""
        from keyrobot.safety.thresholds import SPECS

        limit = float(getattr(ctx.thresholds, self.threshold_key) if threshold is None else threshold)
        worst = float(worst)
        if self.direction == "max" and worst <= 0.0:  # nothing happened: no time or place to name
            row, where = -1, ""
        passed = worst >= limit - _EPS if self.direction == "min" else worst <= limit + _EPS
        time = float(ctx.trace.t[row]) if row >= 0 else 0.0
        return CheckResult(
            name=self.name,
            passed=bool(passed and np.isfinite(worst)),
            threshold=round(limit, 9),
            unit=self.unit,
            worst=round(worst, 9) if np.isfinite(worst) else worst,
            time=round(time, 6),
            frame=ctx.frame_of(time) if row >= 0 else 0,
            where=where,
            detail=detail,
            origin=SPECS[self.threshold_key].origin if self.threshold_key in SPECS else "",
        )


def argmax2(values: np.ndarray) -> tuple[int, int, float]:
    """(row, column, value) of the maximum of an (N, M) array; (-1, -1, 0.0) when empty."""
    if values.size == 0:
        return -1, -1, 0.0
    row, col = np.unravel_index(int(np.argmax(values)), values.shape)
    return int(row), int(col), float(values[row, col])
