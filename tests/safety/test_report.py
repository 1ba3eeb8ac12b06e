"""The report: interface fields, hashes bound to the file bytes, determinism, robust variants."""

from __future__ import annotations

import json

import motions as M  # noqa: N812
import pytest

from keyrobot.motion import sha256_file
from keyrobot.safety import DryRunOptions, dry_run, write_report
from keyrobot.safety.checks import ALL_CHECKS

CHECK_KEYS = {"name", "passed", "threshold", "unit", "worst", "time", "frame", "where", "detail", "origin"}


def _strip(report):
    return {k: v for k, v in report.items() if k != "created"}


def test_report_follows_the_interface(saved, op3, tmp_path):
    path = saved("stand", M.hold_stand)
    report = dry_run(path)
    assert report["schema_version"] == 1 and report["kind"] == "keyrobot.dryrun_report"
    assert report["verdict"] == "pass"
    assert report["motion"] == {"path": str(path), "sha256": sha256_file(path)}
    assert report["robot_config"] == {"path": str(op3.path), "sha256": sha256_file(op3.path), "name": "op3"}
    assert report["simulator"]["name"] == "mujoco" and report["simulator"]["version"].startswith("4.")
    assert report["settings"] == {
        "rate_hz": 125.0,
        "timestep": 0.002,
        "start": "first_frame",
        "thresholds": {},
    }
    assert [c["name"] for c in report["checks"]] == [c.name for c in ALL_CHECKS]
    assert report["warnings"] == []
    assert report["thresholds"]["max_torque"] == 3.3 and report["thresholds"]["slip"] == 0.005
    assert report["start"]["procedure"] == "first_frame"
    assert set(report["start"]["pose"]) == set(op3.joint_names)
    assert report["start"]["settle_s"] == pytest.approx(0.496) and report["start"]["soft_start_s"] > 0.5
    assert [p["phase"] for p in report["balance_phases"]] == ["placement", "feet"]
    for check in report["checks"]:
        assert set(check) == CHECK_KEYS
        assert isinstance(check["frame"], int) and 0 <= check["frame"] < 101
    assert report["robust"]["variants"] == 6 and report["robust"]["min_pass_rate"] == 0.8
    assert report["robust"]["passed"] is True
    written = write_report(report, tmp_path / "r.json")
    assert json.loads(written.read_text()) == report


def test_modified_motion_no_longer_matches_its_report(saved, tmp_path):
    path = saved("stand", M.hold_stand)
    copy = tmp_path / "stand.npz"
    copy.write_bytes(path.read_bytes())
    report = dry_run(copy)
    assert report["motion"]["sha256"] == sha256_file(copy)
    copy.write_bytes(copy.read_bytes() + b"\0")
    assert report["motion"]["sha256"] != sha256_file(copy)


def test_same_inputs_give_the_same_report(saved):
    path = saved("squat", M.squat)
    options = DryRunOptions(robust=2, seed=3)
    assert _strip(dry_run(path, options=options)) == _strip(dry_run(path, options=options))


def test_robust_variants_on_threads_give_the_serial_results(saved, monkeypatch):
    import keyrobot.safety.robust as robust

    path = saved("squat", M.squat)
    options = DryRunOptions(robust=3, seed=5)
    monkeypatch.setattr(robust, "available_cores", lambda: 1)
    serial = dry_run(path, options=options)["robust"]
    monkeypatch.setattr(robust, "available_cores", lambda: 3)
    threaded = dry_run(path, options=options)["robust"]
    assert threaded == serial
    assert [r["variant"] for r in threaded["results"]] == [0, 1, 2]


def test_the_robust_threads_follow_the_affinity_and_the_environment_limit(monkeypatch):
    import keyrobot.safety.robust as robust

    monkeypatch.setattr(robust.os, "sched_getaffinity", lambda pid: {0, 1, 2, 3})
    monkeypatch.delenv(robust.THREADS_ENV, raising=False)
    assert robust.available_cores() == 4
    monkeypatch.setenv(robust.THREADS_ENV, "2")
    assert robust.available_cores() == 2
    monkeypatch.setenv(robust.THREADS_ENV, "9")
    assert robust.available_cores() == 4
    for ignored in ("0", "-1", "two", ""):
        monkeypatch.setenv(robust.THREADS_ENV, ignored)
        assert robust.available_cores() == 4


def test_robust_seed_changes_the_perturbations(saved):
    path = saved("stand", M.hold_stand)
    first = dry_run(path, options=DryRunOptions(robust=2, seed=0))["robust"]["results"]
    second = dry_run(path, options=DryRunOptions(robust=2, seed=1))["robust"]["results"]
    assert first[0]["perturbation"] != second[0]["perturbation"]


def test_robust_records_pass_rate_and_worst_check(saved):
    report = dry_run(saved("stand", M.hold_stand), options=DryRunOptions(robust=8, seed=0))
    robust = report["robust"]
    assert robust["variants"] == 8 and robust["seed"] == 0
    assert robust["pass_rate"] == 1.0
    for i, result in enumerate(robust["results"]):
        assert result["variant"] == i and result["passed"]
        assert result["worst_check"] in {c.name for c in ALL_CHECKS}
        p = result["perturbation"]
        assert 0.5 <= p["friction"] <= 1.2 and p["delay_cycles"] in (1, 2) and 0 <= p["tilt_rad"] <= 0.03
        assert all(0.9 <= s <= 1.1 for s in p["mass_scale"]) and all(0.8 <= s <= 1.2 for s in p["gain_scale"])


def _knife_edge(op3, motion_dir):
    """The furthest forward ankle lean that still passes nominally (bisection on the simulated margin)."""
    low, high = 0.10, 0.24
    best = None
    for i in range(7):
        lean = 0.5 * (low + high)
        path = M.save(M.ankle_lean(op3, lean), motion_dir, f"knife_{i}")
        report = dry_run(path, options=DryRunOptions(robust=0))  # nominally: the sweep is the test's
        if report["verdict"] == "pass":
            low, best = lean, (path, report)
        else:
            high = lean
    return best


def test_knife_edge_passes_nominally_but_not_robustly(op3, motion_dir):
    found = _knife_edge(op3, motion_dir)
    assert found is not None
    path, nominal = found
    balance = next(c for c in nominal["checks"] if c["name"] == "balance")
    assert balance["worst"] < 0.02  # near the edge of the support polygon
    robust = dry_run(path, options=DryRunOptions(robust=8, seed=0))["robust"]
    assert robust["pass_rate"] < 1.0
    assert any(
        "balance" in r["failed"] or "fall_tilt" in r["failed"] for r in robust["results"] if not r["passed"]
    )


@pytest.mark.parametrize("key, value", [("max_torque", -1.0), ("nonsense", 1.0)])
def test_bad_threshold_override_is_rejected(saved, key, value):
    from keyrobot.errors import ConfigError

    with pytest.raises(ConfigError, match=key):
        dry_run(saved("stand", M.hold_stand), options=DryRunOptions(thresholds={key: value}))
