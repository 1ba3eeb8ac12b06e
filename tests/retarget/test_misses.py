"""A contact the robot misses by more than 10 mm stops the pipeline at `keyrobot retarget`."""

from __future__ import annotations

import json

import pytest

from keyrobot import cli
from keyrobot.motion import load_motion, save_motion
from keyrobot.retarget.misses import MISS_TOLERANCE, contact_misses
from tests.retarget.support import squat_motion


def _contact(effector: str, error_mm: float, reason: str | None = None) -> dict:
    return {"effector": effector, "target": "bicycle.handlebar_left", "t_start": 1.0, "t_end": 2.5,
            "position_error_mm": error_mm, "sliding_mm": 0.0, "reason": reason}  # fmt: skip


def test_misses_name_the_contact_and_the_shortfall() -> None:
    report = {"contacts": [
        _contact("l_foot", 0.4),
        _contact("l_hand", 38.2, "misses by 38.2 mm at t = 2.00 s: out of reach: 0.27 m from the shoulder"),
        _contact("r_hand", 1e3 * MISS_TOLERANCE),
    ]}  # fmt: skip
    lines = contact_misses(report)
    assert lines == ["l_hand: bicycle.handlebar_left missed by 38 mm (t = 1.00-2.50 s): out of reach: 0.27 m "
                     "from the shoulder"]  # fmt: skip
    assert contact_misses(report, tolerance=0.0005) != lines  # a tighter tolerance counts the foot too


@pytest.fixture
def missing_retarget(monkeypatch: pytest.MonkeyPatch):
    """`retarget` answering a real robot motion with a report that misses a hand by 38 mm."""
    import keyrobot.retarget as retarget_module

    real = retarget_module.retarget

    def fake(motion, robot, options=None):
        robot_motion, report = real(motion, robot, options)
        report["contacts"].append(_contact("l_hand", 38.0, "misses by 38.0 mm at t = 1.50 s: out of reach"))
        return robot_motion, report

    monkeypatch.setattr(retarget_module, "retarget", fake)


def test_retarget_exits_1_without_the_motion_but_with_the_report(tmp_path, capsys, missing_retarget) -> None:
    source = save_motion(squat_motion(), tmp_path / "squat.npz")
    out, report = tmp_path / "robot.npz", tmp_path / "report.json"
    code = cli.main(["retarget", str(source), "-o", str(out), "--json", str(report)])
    err = capsys.readouterr().err
    assert code == 1 and not out.exists()
    assert "l_hand: bicycle.handlebar_left missed by 38 mm" in err and "--allow-misses" in err
    assert json.loads(report.read_text())["misses"][0].startswith("l_hand:")


def test_allow_misses_writes_the_motion(tmp_path, missing_retarget) -> None:
    source = save_motion(squat_motion(), tmp_path / "squat.npz")
    out = tmp_path / "robot.npz"
    assert cli.main(["retarget", str(source), "-o", str(out), "--allow-misses"]) == 0
    assert load_motion(out).kind == "robot"
