"""Balance on every sample of the run, settle and soft start included, each under a stated criterion."""

from __future__ import annotations

import motions as M  # noqa: N812
import numpy as np

import keyrobot.safety.checks.balance as balance
from keyrobot.safety.api import dry_run_full
from keyrobot.safety.options import DryRunOptions

NO_ROBUST = DryRunOptions(robust=0)


def test_every_sample_is_covered_by_one_stated_criterion(saved):
    report, run = dry_run_full(saved("squat", M.squat), None, NO_ROBUST)
    phases = report["balance_phases"]
    trace = run.trace
    periods = len(trace.t) // round(1 / (125.0 * trace.dt))
    assert sum(p["samples"] for p in phases) == periods  # every command period of the run
    assert phases[0]["start_s"] < -trace.pre_time + 0.01  # from the settle on
    assert phases[-1]["end_s"] > run.motion.duration  # to the end of the tail
    assert [p["phase"] for p in phases] == ["placement", "feet"]
    assert phases[1]["start_s"] < trace.soft_start[0]  # the soft start is judged like the motion
    assert all(p["criterion"] == balance.CRITERIA[p["phase"]] for p in phases)
    check = next(c for c in report["checks"] if c["name"] == "balance")
    assert check["threshold"] == 0.005 and "feet" in check["detail"]


def test_an_empty_window_fails(saved, monkeypatch):
    monkeypatch.setattr(balance, "sample_rows", lambda ctx: np.zeros(0, int))
    report, _ = dry_run_full(saved("stand", M.hold_stand), None, NO_ROBUST)
    check = next(c for c in report["checks"] if c["name"] == "balance")
    assert not check["passed"] and check["threshold"] == 0.005 and check["worst"] == balance.NO_SUPPORT
    assert "an empty window fails" in check["detail"]


def test_a_seat_phase_is_multi_contact_and_judged_by_the_planned_forces(saved):
    report, _ = dry_run_full(saved("sit_on_stool", M.sit_on_stool), None, NO_ROBUST)
    phases = [p for p in report["balance_phases"] if p["phase"] != "placement"]
    assert [p["phase"] for p in phases] == ["multi"]
    assert "contact_forces" in phases[0]["criterion"]
    load = next(c for c in report["checks"] if c["name"] == "contact_load")
    assert load["passed"] and load["worst"] > 0.9, load


def test_the_multi_contact_criterion_fires_on_a_fall(saved):
    report, _ = dry_run_full(saved("topple_hand", M.topple_with_hand_planned), None, NO_ROBUST)
    load = next(c for c in report["checks"] if c["name"] == "contact_load")
    assert not load["passed"] and load["worst"] < 0.9, load
    assert "contact_load" in report["failed"]
