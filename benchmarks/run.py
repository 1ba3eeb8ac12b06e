"""Run every benchmark behind the README's performance table; print a table and write JSON.

Usage: ``python benchmarks/run.py [--quick] [--only synth,retarget,...] [--out results.json]``.
Each ``benchmarks/bench_<name>.py`` exposes ``run(quick: bool) -> dict`` whose ``figures`` list holds
``{"name", "value", "unit", "reference"}`` rows: the measured value and the baseline or limit beside it.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import sys
import time
from pathlib import Path
from types import ModuleType
from typing import Any

HERE = Path(__file__).resolve().parent
SUITES = ("synth", "retarget", "retime", "simulate", "dynamixel", "playback", "twin")


def machine() -> dict[str, Any]:
    """What the figures were measured on."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "os": platform.platform(),
        "python_loop_ms": round(python_speed_ms(), 2),
    }


def python_speed_ms() -> float:
    """A fixed pure-Python loop's best time of five [ms]: compares machines (and one machine across days)."""
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        sum(i * i for i in range(200_000))
        best = min(best, time.perf_counter() - t0)
    return 1e3 * best


def cpu_ticks(stat: str | None = None) -> list[int] | None:
    """The machine's cumulative CPU ticks from ``/proc/stat`` (user, nice, system, idle, iowait, irq,
    softirq, steal, ...), or None where there is no such file."""
    try:
        text = Path("/proc/stat").read_text() if stat is None else stat
    except OSError:
        return None
    fields = text.splitlines()[0].split()
    if not fields or fields[0] != "cpu":
        return None
    return [int(v) for v in fields[1:9]]


def stolen_fraction(before: list[int] | None, after: list[int] | None) -> float | None:
    """Share of the machine's CPU time the hypervisor gave to others between two :func:`cpu_ticks`
    readings (steal): on a shared VM the timing figures of a suite are only as good as this is small."""
    if before is None or after is None:
        return None
    delta = [b - a for a, b in zip(before, after, strict=True)]
    total = sum(delta)
    return delta[7] / total if total > 0 else 0.0


def load_suite(name: str) -> ModuleType:
    """Import ``bench_<name>.py`` from this folder without making benchmarks a package."""
    path = HERE / f"bench_{name}.py"
    spec = importlib.util.spec_from_file_location(f"bench_{name}", path)
    if spec is None or spec.loader is None or not path.is_file():
        raise FileNotFoundError(path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _affinity() -> set[int] | None:
    try:
        return set(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return None


def _set_affinity(cores: set[int] | None) -> None:
    if cores is not None and _affinity() != cores:
        os.sched_setaffinity(0, cores)


def format_table(results: dict[str, Any]) -> str:
    """The figures as a Markdown table (the README's performance table is pasted from this)."""
    lines = ["| stage | figure | value | reference |", "|---|---|---|---|"]
    for suite, result in results["suites"].items():
        if "error" in result:
            lines.append(f"| {suite} | (failed) | {result['error']} | |")
            continue
        for figure in result.get("figures", []):
            value = figure["value"]
            shown = (
                (f"{value:,.0f}" if abs(value) >= 100 else f"{value:.3g}")
                if isinstance(value, float)
                else str(value)
            )
            lines.append(
                f"| {suite} | {figure['name']} | {shown} {figure.get('unit', '')} | {figure.get('reference', '')} |"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter runs (a smoke test of the suite)")
    parser.add_argument(
        "--only", default=",".join(SUITES), help=f"comma-separated subset of {', '.join(SUITES)}"
    )
    parser.add_argument("--out", type=Path, default=HERE / "results" / "latest.json", help="JSON output path")
    args = parser.parse_args(argv)
    chosen = [s.strip() for s in args.only.split(",") if s.strip()]
    unknown = sorted(set(chosen) - set(SUITES))
    if unknown:
        parser.error(f"unknown suite(s) {', '.join(unknown)}; choose from {', '.join(SUITES)}")
    results: dict[str, Any] = {"machine": machine(), "quick": args.quick, "suites": {}}
    started = time.perf_counter()
    cores = _affinity()
    for name in chosen:
        print(f"[bench] {name} ...", file=sys.stderr, flush=True)
        _set_affinity(cores)  # every suite starts on every core this run had (a suite may pin itself)
        t0, ticks = time.perf_counter(), cpu_ticks()
        try:
            result = load_suite(name).run(quick=args.quick)
        except Exception as error:  # a failing suite must not hide the others' figures
            result = {"error": f"{type(error).__name__}: {error}"}
        result["seconds"] = round(time.perf_counter() - t0, 2)
        stolen = stolen_fraction(ticks, cpu_ticks())
        if stolen is not None and "figures" in result:
            result["stolen_cpu_fraction"] = round(stolen, 4)
            result["figures"].append(
                {"name": "CPU time stolen by the hypervisor during this suite", "value": 100 * stolen, "unit": "%",
                 "reference": "steal in /proc/stat; above a few % the timing figures of the suite are the host's, not ours"}
            )  # fmt: skip
        results["suites"][name] = result
    results["seconds"] = round(time.perf_counter() - started, 2)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2))
    m = results["machine"]
    print(
        f"Machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, reference loop {m['python_loop_ms']} ms"
    )
    print(format_table(results))
    print(f"(total {results['seconds']} s; JSON in {args.out})")
    return 1 if any("error" in r for r in results["suites"].values()) else 0


if __name__ == "__main__":
    sys.exit(main())
