"""Scene objects (targets, geoms, dict round trip, scaling) and the documented scenario example."""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from keyrobot.errors import InputError
from keyrobot.planning.scenario import parse_scenario
from keyrobot.planning.synthesize import synthesize
from keyrobot.scene import Bicycle, Box, Chair, Ladder, Scene, scene_from_dict

DOCS = Path(__file__).resolve().parents[2] / "docs"


def _scene() -> Scene:
    return Scene([
        Chair("chair", (-0.3, 0.1, 0.0), 0.3, armrests=1),
        Box("box", (1.0, 0.0, 0.0), 0.0, height=0.3),
        Bicycle("bicycle", (0.0, 2.0, 0.0), np.pi / 2),
        Ladder("ladder", (3.0, 0.0, 0.0), 0.0, rung_count=6, rung_spacing=0.3),
    ])  # fmt: skip


def test_named_targets_with_normals():
    s = _scene()
    for name in ("ground", "chair.seat", "chair.armrest_left", "box.top", "bicycle.saddle",
                 "bicycle.handlebar_left", "bicycle.pedal_right", "ladder.rung[3]"):  # fmt: skip
        t = s.target(name)
        assert np.linalg.norm(t.normal) == pytest.approx(1.0)
    assert s.target("box.top").pos[2] == pytest.approx(0.3)
    assert s.target("ladder.rung[3]").pos[2] == pytest.approx(0.3 + 3 * 0.3)
    assert s.target("chair.seat").pos[2] == pytest.approx(0.45)
    with pytest.raises(InputError, match="unknown object 'sofa'"):
        s.target("sofa.seat")
    with pytest.raises(InputError, match=r"unknown target 'ladder.rung\[9\]'"):
        s.target("ladder.rung[9]")


def test_placement_by_position_and_yaw():
    c = Chair("c", (1.0, 2.0, 0.0), np.pi / 2)
    # The backrest is behind the seat (-x local) -> -y in the world after a 90 deg yaw.
    back = c.targets()["c.backrest"]
    assert back.pos[1] < 2.0 and back.pos[0] == pytest.approx(1.0)
    np.testing.assert_allclose(back.normal, [0.0, 1.0, 0.0], atol=1e-12)


def test_dict_round_trip_and_json():
    s = _scene()
    d = s.to_dict()
    json.dumps(d)
    for obj in d["objects"]:
        for g in obj["geoms"]:
            assert g["type"] in ("box", "capsule", "cylinder")
            assert len(g["size"]) == (3 if g["type"] == "box" else 2)
            assert len(g["quat"]) == 4
    again = scene_from_dict(d)
    assert again.target_names == s.target_names
    for name in s.target_names:
        np.testing.assert_allclose(again.target(name).pos, s.target(name).pos)


def test_scale_about_the_world_origin():
    s = _scene()
    half = s.scale(0.5)
    for name in s.target_names:
        np.testing.assert_allclose(half.target(name).pos, 0.5 * s.target(name).pos, atol=1e-12)
    g0, g1 = s.geoms()[0], half.geoms()[0]
    np.testing.assert_allclose(g1.size, 0.5 * np.asarray(g0.size))
    assert half.object("ladder").params["rung_count"] == 6


def test_penetration_of_points():
    s = Scene([Box("box", (0.0, 0.0, 0.0), 0.0, height=0.2)])
    depth = s.penetration(np.array([[0.0, 0.0, 0.19], [0.0, 0.0, 0.25], [2.0, 0.0, -0.01]]))
    np.testing.assert_allclose(depth, [0.01, 0.0, 0.01], atol=1e-12)


def test_penetration_is_the_deepest_geom_for_every_point():
    """penetration measures the geoms of a type together: the result is, bit for bit, the deepest of the
    geoms one at a time (and of the ground), on scenes with boxes, capsules and cylinders."""
    from keyrobot.scene.scene import _geom_signed

    rng = np.random.default_rng(4)
    for s in (Scene([Ladder("ladder", (0.4, 0.0, 0.0), 0.3)]), Scene([Bicycle("bike", (0.5, 0.2, 0.0), -0.4)]),
              Scene([Chair("chair", (0.3, 0.0, 0.0), 0.5), Box("box", (-0.5, 0.1, 0.0), 0.2)])):  # fmt: skip
        points = rng.uniform([-1.0, -1.0, -0.05], [1.5, 1.0, 2.0], size=(2000, 3))
        expected = np.maximum(-points[:, 2], 0.0)
        for g in s.geoms():
            expected = np.maximum(expected, np.maximum(_geom_signed(g, points), 0.0))
        assert np.array_equal(s.penetration(points), expected)
        assert (s.penetration(points) > 0).any()
        assert np.array_equal(s.penetration(points.reshape(40, 50, 3)), expected.reshape(40, 50))


def test_parameter_ranges_are_checked():
    with pytest.raises(
        InputError, match=r"chair.seat_height = 2 m is outside the allowed range \[0.06, 0.8\]"
    ):
        Chair("chair", seat_height=2.0)
    with pytest.raises(InputError, match="unknown parameter"):
        Box("box", colour=1)


def test_documented_example_loads_and_synthesises():
    text = (DOCS / "scenarios.md").read_text()
    block = re.search(r"```toml\n(.*?)```", text, re.S).group(1)
    scenario = parse_scenario(tomllib.loads(block), "docs/scenarios.md", "doc_example")
    result = synthesize(scenario)
    assert [kp.name for kp in result.keyposes] == ["initial", "preparation", "transit", "touchdown", "goal"]
