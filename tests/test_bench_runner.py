"""The benchmark runner's machine readings: CPU steal from /proc/stat and the Python speed reference."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.scripts import load_script

PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "run.py"


@pytest.fixture(scope="module")
def runner():
    return load_script(PATH, "bench_run")


def test_stolen_fraction_is_steal_over_all_ticks_between_two_readings(runner):
    before = runner.cpu_ticks("cpu  100 0 50 800 10 0 5 35 0 0\ncpu0 1 2 3\n")
    after = runner.cpu_ticks("cpu  160 0 70 900 10 0 5 95 0 0\ncpu0 1 2 3\n")
    assert before == [100, 0, 50, 800, 10, 0, 5, 35]
    # 60 user + 20 system + 100 idle + 60 steal = 240 ticks, 60 of them stolen
    assert runner.stolen_fraction(before, after) == pytest.approx(0.25)
    assert runner.stolen_fraction(before, before) == 0.0
    assert runner.stolen_fraction(None, after) is None


def test_cpu_ticks_refuses_text_that_is_not_proc_stat(runner):
    assert runner.cpu_ticks("intr 1 2 3\n") is None


def test_python_speed_reference_is_a_positive_time(runner):
    assert 0.0 < runner.python_speed_ms() < 10_000.0
