"""Synthesis speed: compute time per second of synthesised motion at 100 fps, per shipped scenario.

Planning + interpolation (``keyrobot.planning.synthesize``), one process on one core, CPU time
(``time.process_time``: robust to other load on the machine), best of ``repeats`` runs after one
warm-up. Goal: <= 5 ms per second of motion; the baseline quoted beside it is the ~10 ms per second
reported by the fastest procedural planner known to us.

Usage: ``python benchmarks/bench_synth.py [--quick]``.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from keyrobot.planning.scenario import load_scenario
from keyrobot.planning.synthesize import synthesize
from keyrobot.resources import shipped_scenarios

GOAL_MS_PER_S = 5.0
BASELINE_MS_PER_S = 10.0


@contextlib.contextmanager
def _one_core() -> Iterator[None]:
    """Pin this process to one core for the measurement, and give the others back afterwards
    (the suites after this one run two processes, host and emulator, that need a core each)."""
    try:
        before = os.sched_getaffinity(0)
        os.sched_setaffinity(0, {min(before)})
    except (AttributeError, OSError):  # not Linux, or not allowed: run unpinned
        yield
        return
    try:
        yield
    finally:
        os.sched_setaffinity(0, before)


def run(quick: bool = False) -> dict[str, Any]:
    """Measure every shipped scenario; returns ``{"figures": [...], "scenarios": {...}}``."""
    with _one_core():
        return _measure(quick)


def _measure(quick: bool) -> dict[str, Any]:
    repeats = 1 if quick else 9
    figures, rows = [], {}
    total_cpu, total_motion = 0.0, 0.0
    for name in shipped_scenarios():
        scenario = load_scenario(name)
        result = synthesize(scenario, fps=100.0)  # warm-up (imports, caches)
        best, best_plan, best_interp = float("inf"), 0.0, 0.0
        for _ in range(repeats):
            t0 = time.process_time()
            result = synthesize(scenario, fps=100.0)
            cpu = time.process_time() - t0
            if cpu < best:
                best = cpu
                best_plan, best_interp = result.seconds["planning"], result.seconds["interpolation"]
        duration = result.motion.duration
        ms_per_s = 1000.0 * best / duration
        total_cpu += best
        total_motion += duration
        rows[name] = {
            "cpu_ms": round(1000 * best, 2),
            "motion_s": round(duration, 2),
            "frames": result.motion.num_frames,
            "keyposes": len(result.keyposes),
            "ms_per_s": round(ms_per_s, 3),
            "wall_planning_ms": round(1000 * best_plan, 2),
            "wall_interpolation_ms": round(1000 * best_interp, 2),
        }
        figures.append({
            "name": f"{name}: compute per second of motion (100 fps, 1 core)",
            "value": round(ms_per_s, 2),
            "unit": "ms/s",
            "reference": f"goal <= {GOAL_MS_PER_S:g}; baseline ~{BASELINE_MS_PER_S:g} (fastest procedural planner known)",
        })  # fmt: skip
    figures.append({
        "name": "all shipped scenarios: total compute / total motion",
        "value": round(1000 * total_cpu / total_motion, 2),
        "unit": "ms/s",
        "reference": f"goal <= {GOAL_MS_PER_S:g}; baseline ~{BASELINE_MS_PER_S:g}",
    })  # fmt: skip
    return {"figures": figures, "scenarios": rows, "repeats": repeats}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one timed run per scenario")
    args = parser.parse_args(argv)
    result = run(quick=args.quick)
    print(f"{'scenario':<16} {'key-poses':>9} {'motion s':>9} {'frames':>7} {'cpu ms':>8} {'ms per s':>9}")
    for name, row in result["scenarios"].items():
        print(f"{name:<16} {row['keyposes']:>9} {row['motion_s']:>9.2f} {row['frames']:>7} {row['cpu_ms']:>8.1f} "
              f"{row['ms_per_s']:>9.2f}")  # fmt: skip
    total = result["figures"][-1]["value"]
    print(f"{'total':<16} {'':>9} {'':>9} {'':>7} {'':>8} {total:>9.2f}")
    print(f"goal <= {GOAL_MS_PER_S:g} ms per second of motion; baseline ~{BASELINE_MS_PER_S:g} ms/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
