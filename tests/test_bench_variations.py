"""The variation benchmark's screening mode: a scene file varied with a shipped scene's seeds, stopped after
synth (no retarget, no dry-run: a few seconds)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from keyrobot.resources import scenario_path
from tests.scripts import load_script

PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_variations.py"
SCENE = "op3/chair_sit"


@pytest.fixture(scope="module")
def bench():
    return load_script(PATH, "bench_variations")


def test_a_scene_file_is_varied_with_the_shipped_scenes_seeds(bench, tmp_path):
    copy = tmp_path / "chair_sit.toml"
    copy.write_text(scenario_path(SCENE).read_text(encoding="utf-8"), encoding="utf-8")
    shipped = bench.vary(SCENE, bench.scene_rng(bench.SEED, SCENE))
    from_file = bench.vary(SCENE, bench.scene_rng(bench.SEED, SCENE), copy)
    assert from_file == shipped
    other = bench.vary(SCENE, bench.scene_rng(bench.SEED + 1, SCENE), copy)
    assert other[1] != shipped[1]


SHIPPED_FEET = ("at = [0.095, 0.11], yaw_deg = 25 }", "at = [0.095, -0.11], yaw_deg = -25 }")


def _feet(text: str, left: str, right: str) -> str:
    assert text.count(SHIPPED_FEET[0]) == 2 and text.count(SHIPPED_FEET[1]) == 2
    return text.replace(SHIPPED_FEET[0], left).replace(SHIPPED_FEET[1], right)


def test_until_synth_counts_what_synth_refuses(bench, tmp_path):
    text = scenario_path(SCENE).read_text(encoding="utf-8")
    # feet 0.4 m apart: no seated key-pose keeps the ankles in range, for any of the 1 cm foot shifts
    wide = tmp_path / "wide.toml"
    wide.write_text(_feet(text, "at = [0.095, 0.2] }", "at = [0.095, -0.2] }"))
    out = bench.run(count=2, only=[SCENE], files={SCENE: wide}, until="synth", workers=1)
    assert [row["stage"] for row in out["variations"]] == ["synth", "synth"]
    assert not any(row["passed"] for row in out["variations"])
    assert all(row["reason"] for row in out["variations"])
    assert out["scenes"][SCENE]["pass_rate"] == 0.0
    assert "through synth" in out["figures"][0]["name"]


def test_the_shipped_chair_plans_variations_the_straight_stance_did_not(bench, tmp_path):
    """The stance op3/chair_sit had until 2026-12-18 (toes straight, feet 0.18 m apart, a 0.115 m stool): synth
    refused the first of these two variations (an ankle or hip past its range); the shipped stance plans both."""
    text = scenario_path(SCENE).read_text(encoding="utf-8")
    straight = tmp_path / "straight.toml"
    old = _feet(text, "at = [0.092, 0.09] }", "at = [0.092, -0.09] }").replace(
        "seat_height = 0.12,", "seat_height = 0.115,"
    )
    assert "seat_height = 0.115," in old
    straight.write_text(old)
    before = bench.run(count=2, only=[SCENE], files={SCENE: straight}, until="synth", workers=1)
    assert [row["passed"] for row in before["variations"]] == [False, True]
    assert "past its range" in before["variations"][0]["reason"]
    shipped = bench.run(count=2, only=[SCENE], until="synth", workers=1)
    assert [row["passed"] for row in shipped["variations"]] == [True, True]
    assert np.isclose(shipped["scenes"][SCENE]["pass_rate"], 1.0)


def test_an_unknown_stage_is_refused(bench):
    with pytest.raises(ValueError, match="until 'dance' is unknown"):
        bench.run(count=1, only=[SCENE], until="dance", workers=1)
