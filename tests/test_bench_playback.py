"""The playback benchmark's strict rule and its rate search (no bus: a fake measurement)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.scripts import load_script

PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_playback.py"


@pytest.fixture(scope="module")
def bench():
    return load_script(PATH, "bench_playback")


def result(rate: float, cycles: int = 3000, late: int = 0, skipped: int = 0, errors: int = 0) -> dict:
    return {"rate_hz": rate, "achieved_hz": rate * cycles / max(cycles + skipped, 1), "cycles": cycles,
            "overruns": late, "skipped_slots": skipped, "comm_errors": errors}  # fmt: skip


def test_sustained_allows_1_percent_late_and_a_tenth_of_a_percent_skipped(bench):
    assert bench.sustained(result(300, late=30, skipped=3))
    assert not bench.sustained(result(300, late=31))  # 73 late of 1,000 used to pass
    assert not bench.sustained(result(300, skipped=4))
    assert not bench.sustained(result(300, errors=1))
    assert not bench.sustained(result(300, cycles=0))


def test_search_finds_the_highest_rate_that_holds(bench):
    tried: list[float] = []

    def fake(rate: float) -> dict:  # holds up to 251 Hz, late beyond
        tried.append(rate)
        return result(rate, late=0 if rate <= 251 else 100)

    top = bench.highest_sustained(fake, 300.0)
    assert top["sustained"] and 245 <= top["rate_hz"] <= 251
    assert tried[0] == 300 and all(r <= 300 for r in tried)
    assert [r["rate_hz"] for r in top["tried"]] == tried


def test_search_that_holds_nothing_says_so(bench):
    top = bench.highest_sustained(lambda rate: result(rate, late=500), 300.0)
    assert not top["sustained"] and len(top["tried"]) == len(bench.SEARCH_FRACTIONS)
    rows = bench.rate_figures(
        "1 Mbps",
        {"highest": top, "wire_limit_hz": 316.0, "back_to_back_hz": 300.0,
         "sdk_sync_read": {"highest": top, "back_to_back_hz": 200.0, "wire_limit_hz": 223.0},
         "sdk_fast_sync_read": {"highest": top, "back_to_back_hz": 250.0, "wire_limit_hz": 316.0}},
    )  # fmt: skip
    assert (
        rows[1]["value"].startswith("none down to") and "no rate tried was sustained" in rows[1]["reference"]
    )
    assert rows[2]["reference"].endswith("n/a")


def test_wire_limit_matches_the_facts_sheet_packet_sizes(bench):
    # 20 servos at 1 Mbps: sync write 114 B + fast sync read 34 + 168 B = 316 B -> 3.16 ms
    assert bench.wire_limit_hz(20, 1_000_000) == pytest.approx(1e6 / 3160)
    assert bench.wire_limit_hz(20, 1_000_000, fast_read=False) == pytest.approx(1e6 / 4480)
    assert bench.wire_limit_hz(20, 1_000_000, return_delay_us=2) == pytest.approx(1 / (3160e-6 + 40e-6))


def test_the_realtime_row_stands_beside_the_normal_priority_search_of_the_same_baud(bench):
    fifo = {"highest": {**result(240.0), "sustained": True, "tried": []}, "back_to_back_hz": 250.0,
            "wire_limit_hz": 316.0}  # fmt: skip
    normal = {"highest": {**result(120.0), "sustained": True, "tried": []}}
    (row,) = bench.realtime_figures("1 Mbps", fifo, normal)
    assert row["value"] == "240" and "96 % of its 250 Hz back-to-back" in row["reference"]
    assert "normal priority in the same run: 120 Hz (2.00x)" in row["reference"]
