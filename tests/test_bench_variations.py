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


def test_until_synth_counts_what_synth_refuses(bench, tmp_path):
    text = scenario_path(SCENE).read_text(encoding="utf-8")
    assert text.count("at = [0.092, 0.09]") == 2 and text.count("at = [0.092, -0.09]") == 2
    # feet 0.4 m apart: no seated key-pose keeps the ankles in range, for any of the 1 cm foot shifts
    wide = tmp_path / "wide.toml"
    wide.write_text(text.replace("[0.092, 0.09]", "[0.092, 0.2]").replace("[0.092, -0.09]", "[0.092, -0.2]"))
    out = bench.run(count=2, only=[SCENE], files={SCENE: wide}, until="synth", workers=1)
    assert [row["stage"] for row in out["variations"]] == ["synth", "synth"]
    assert not any(row["passed"] for row in out["variations"])
    assert all(row["reason"] for row in out["variations"])
    assert out["scenes"][SCENE]["pass_rate"] == 0.0
    assert "through synth" in out["figures"][0]["name"]
    shipped = bench.run(count=2, only=[SCENE], until="synth", workers=1)
    assert [row["passed"] for row in shipped["variations"]] == [False, True]  # a seated joint past its range
    # toes turned out 15 degrees and the feet 18 mm further from the chair (its front legs): synth plans both
    turned = tmp_path / "turned.toml"
    turned.write_text(
        text.replace("at = [0.092, 0.09] }", "at = [0.11, 0.09], yaw_deg = 15 }").replace(
            "at = [0.092, -0.09] }", "at = [0.11, -0.09], yaw_deg = -15 }"
        )
    )
    out = bench.run(count=2, only=[SCENE], files={SCENE: turned}, until="synth", workers=1)
    assert [row["passed"] for row in out["variations"]] == [True, True]
    assert np.isclose(out["scenes"][SCENE]["pass_rate"], 1.0)


def test_an_unknown_stage_is_refused(bench):
    with pytest.raises(ValueError, match="until 'dance' is unknown"):
        bench.run(count=1, only=[SCENE], until="dance", workers=1)
