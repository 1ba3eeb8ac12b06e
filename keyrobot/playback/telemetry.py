"""Per-cycle telemetry of one playback run, its summary, and the ``.playlog.npz`` writer.

Arrays are preallocated for the whole stream (no allocation per cycle). Rows are cycles
that ran, in order; ``slot`` is each row's index on the time axis (a skipped slot after an
overrun has no row). Times are monotonic-clock nanoseconds; positions radians; ``measured``
is NaN in cycles without a position read.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np


@dataclass(frozen=True)
class TelemetrySummary:
    """Figures of one run. Times in ms, rate in Hz, tracking error in rad."""

    cycles: int
    slots: int
    target_rate_hz: float
    achieved_rate_hz: float
    jitter_p50_ms: float
    jitter_p99_ms: float
    jitter_max_ms: float
    late_p99_ms: float
    late_max_ms: float
    overruns: int
    skipped_slots: int
    comm_errors: int  # cycles whose goal write or read failed after the bus's retries
    bus_retries: int  # transactions the bus repeated after a lost or corrupt reply
    lost_packets: int  # transactions that went unanswered or came back corrupt (retried or not)
    clamped_cycles: int
    worst_tracking_error_rad: float
    worst_tracking_joint: str
    last_deadline_error_ms: float
    stop_reason: str
    shed_reads: int = 0  # position reads a cycle that started late left out, to end in time

    def to_dict(self) -> dict[str, Any]:
        """A JSON-friendly dict."""
        return {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(self).items()
        }

    def format(self) -> str:
        """A few human lines."""
        return (
            f"cycles {self.cycles} (of {self.slots} slots, {self.skipped_slots} skipped, {self.overruns} overruns), "
            f"rate {self.achieved_rate_hz:.2f} Hz (target {self.target_rate_hz:g})\n"
            f"period jitter p50 {self.jitter_p50_ms:.3f} ms, p99 {self.jitter_p99_ms:.3f} ms, "
            f"max {self.jitter_max_ms:.3f} ms; comm errors {self.lost_packets} packets lost or corrupt "
            f"({self.bus_retries} retried, {self.comm_errors} cycles failed); "
            f"worst tracking error {self.worst_tracking_error_rad:.3f} rad ({self.worst_tracking_joint or '-'})\n"
            f"stop: {self.stop_reason}"
        )


class Telemetry:
    """Recorder for one stream of at most ``capacity`` cycles of ``joint_names``."""

    def __init__(self, joint_names: tuple[str, ...], capacity: int, rate_hz: float) -> None:
        n, j = int(capacity), len(joint_names)
        self.joint_names = tuple(joint_names)
        self.rate_hz = float(rate_hz)
        self.capacity = n
        self.count = 0
        self.slot = np.zeros(n, np.int64)
        self.deadline_ns = np.zeros(n, np.int64)
        self.woke_ns = np.zeros(n, np.int64)
        self.written_ns = np.zeros(n, np.int64)
        self.commanded = np.full((n, j), np.nan)
        self.measured = np.full((n, j), np.nan)
        self.clamped = np.zeros(n, bool)
        self.comm_error = np.zeros(n, bool)
        self.tracking_error = np.full(n, np.nan)
        self.overruns = 0
        self.skipped_slots = 0
        self.shed_reads = 0
        self.comm_errors = 0
        self.bus_retries = 0  # transactions the bus repeated (and recovered) below the comm-error level
        self.lost_packets = 0  # transactions without a valid reply, as the bus counted them
        self.comm_error_messages: list[str] = []
        self.health_time_ns: list[int] = []
        self.health_temperature: list[np.ndarray] = []
        self.health_voltage: list[np.ndarray] = []
        self.health_error: list[np.ndarray] = []
        self.stop_reason = ""
        self.stop_detail = ""
        self.stop_policy = ""
        self.stop_outcome = ""
        self.extra: dict[str, Any] = {}

    def begin_cycle(self, slot: int, deadline_ns: int, woke_ns: int, skipped: int, late: bool) -> int:
        """Open a row for a cycle; returns its row index."""
        row = self.count
        if row >= self.capacity:
            raise IndexError("telemetry capacity exceeded")
        self.slot[row], self.deadline_ns[row], self.woke_ns[row] = slot, deadline_ns, woke_ns
        self.skipped_slots += skipped
        self.overruns += bool(late)
        self.count = row + 1
        return row

    def record_comm_error(self, row: int, message: str) -> None:
        """Mark a cycle as failed to communicate (the first 100 messages are kept)."""
        if not self.comm_error[row]:
            self.comm_errors += 1
        self.comm_error[row] = True
        if len(self.comm_error_messages) < 100:
            self.comm_error_messages.append(message)

    def record_health(self, now_ns: int, health: Any) -> None:
        """Keep one health reading (hardware error, temperature [deg C], voltage [V] per joint)."""
        self.health_time_ns.append(int(now_ns))
        self.health_error.append(np.asarray(getattr(health, "hardware_error", 0), dtype=np.int64).reshape(-1))
        self.health_temperature.append(
            np.asarray(getattr(health, "temperature_c", np.nan), float).reshape(-1)
        )
        self.health_voltage.append(np.asarray(getattr(health, "voltage_v", np.nan), float).reshape(-1))

    def summary(self) -> TelemetrySummary:
        """The figures of the cycles recorded so far."""
        n = self.count
        period_ms = 1e3 / self.rate_hz
        woke = self.woke_ns[:n]
        slots = self.slot[:n]
        if n >= 2 and woke[-1] > woke[0]:
            achieved = (n - 1) / ((woke[-1] - woke[0]) / 1e9)
            consecutive = np.diff(slots) == 1
            jitter = np.abs(np.diff(woke)[consecutive] / 1e6 - period_ms)
        else:
            achieved, jitter = float("nan"), np.zeros(0)
        late = (woke - self.deadline_ns[:n]) / 1e6
        track = self.tracking_error[:n]
        finite = np.isfinite(track)
        worst, worst_joint = 0.0, ""
        if finite.any():
            worst = float(np.nanmax(track))
            err = np.abs(self.measured[:n] - self._lagged_commanded(n))
            if np.isfinite(err).any():
                worst_joint = self.joint_names[int(np.nanargmax(np.nanmax(err, axis=0)))]

        def pct(a: np.ndarray, q: float) -> float:
            return float(np.percentile(a, q)) if a.size else float("nan")

        return TelemetrySummary(
            cycles=n,
            slots=int(slots[-1] + 1) if n else 0,
            target_rate_hz=self.rate_hz,
            achieved_rate_hz=float(achieved),
            jitter_p50_ms=pct(jitter, 50),
            jitter_p99_ms=pct(jitter, 99),
            jitter_max_ms=float(jitter.max()) if jitter.size else float("nan"),
            late_p99_ms=pct(late, 99),
            late_max_ms=float(late.max()) if late.size else float("nan"),
            overruns=self.overruns,
            skipped_slots=self.skipped_slots,
            comm_errors=self.comm_errors,
            bus_retries=self.bus_retries,
            lost_packets=max(self.lost_packets, self.bus_retries, self.comm_errors),
            clamped_cycles=int(self.clamped[:n].sum()),
            worst_tracking_error_rad=worst,
            worst_tracking_joint=worst_joint,
            last_deadline_error_ms=float(late[-1]) if n else float("nan"),
            stop_reason=self.stop_reason,
            shed_reads=self.shed_reads,
        )

    def _lagged_commanded(self, n: int) -> np.ndarray:
        lagged = np.empty_like(self.commanded[:n])
        if n:
            lagged[0] = self.commanded[0]
            lagged[1:] = self.commanded[: n - 1]
        return lagged

    def save(self, path: str | Path) -> Path:
        """Write the log as ``.npz`` (atomically: a temp file renamed over the target)."""
        path = Path(path)
        n = self.count
        summary = self.summary().to_dict()
        meta = {
            "stop_reason": self.stop_reason,
            "stop_detail": self.stop_detail,
            "stop_policy": self.stop_policy,
            "stop_outcome": self.stop_outcome,
            "comm_error_messages": self.comm_error_messages,
            "summary": summary,
            **self.extra,
        }
        arrays: dict[str, Any] = {
            "joint_names": np.array(self.joint_names),
            "rate_hz": np.float64(self.rate_hz),
            "slot": self.slot[:n],
            "deadline_ns": self.deadline_ns[:n],
            "woke_ns": self.woke_ns[:n],
            "written_ns": self.written_ns[:n],
            "commanded": self.commanded[:n],
            "measured": self.measured[:n],
            "clamped": self.clamped[:n],
            "comm_error": self.comm_error[:n],
            "tracking_error": self.tracking_error[:n],
            "health_time_ns": np.array(self.health_time_ns, np.int64),
            "health_hardware_error": _stack(self.health_error, np.int64),
            "health_temperature_c": _stack(self.health_temperature, float),
            "health_voltage_v": _stack(self.health_voltage, float),
            "stop_reason": np.array(self.stop_reason),
            "meta_json": np.array(json.dumps(meta, default=str)),
        }
        path.parent.mkdir(parents=True, exist_ok=True)
        return write_npz_atomic(path, arrays)


def write_npz_atomic(path: Path, arrays: dict[str, np.ndarray]) -> Path:
    """Write ``arrays`` to ``path`` (.npz) through a temporary file in the same folder and a rename, so a
    reader never sees half a playlog."""
    fd, tmp = tempfile.mkstemp(prefix=path.name, suffix=".tmp.npz", dir=path.parent)
    os.close(fd)
    try:
        np.savez(tmp, **arrays)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def _stack(rows: list[np.ndarray], dtype: Any) -> np.ndarray:
    if not rows or len({r.shape for r in rows}) != 1:
        return np.zeros((len(rows), 0), dtype)
    return np.stack(rows).astype(dtype)


def load_playlog(path: str | Path) -> dict[str, Any]:
    """Read a ``.playlog.npz`` back: arrays plus ``meta`` (the decoded JSON)."""
    with np.load(path, allow_pickle=False) as data:
        out: dict[str, Any] = {k: data[k] for k in data.files}
    out["meta"] = json.loads(str(out.pop("meta_json")))
    out["stop_reason"] = str(out["stop_reason"])
    return out
