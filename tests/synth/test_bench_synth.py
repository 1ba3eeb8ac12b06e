"""The synth benchmark pins itself to one core and gives the others back (the benchmark runner's
later suites, host and emulator processes, need two)."""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import pytest


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="CPU affinity is Linux-only")
def test_bench_synth_quick_runs_and_restores_the_cpu_affinity():
    path = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_synth.py"
    spec = importlib.util.spec_from_file_location("bench_synth", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    before = os.sched_getaffinity(0)
    result = module.run(quick=True)
    assert os.sched_getaffinity(0) == before
    assert all(row["ms_per_s"] > 0 for row in result["scenarios"].values())
