"""The gate: refuses a missing, failing, foreign, loosened, differently streamed or not robust report;
passes a bound one, and holds the measured start pose to the report's."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from keyrobot.errors import GateRefusedError, InputError
from keyrobot.playback.gate import check_gate, default_report_path
from keyrobot.robot_config import load_robot_config
from keyrobot.safety.thresholds import SPECS
from tests.playback.fakes import make_played_files, write_report


@pytest.fixture
def files(tmp_path):
    return make_played_files(tmp_path, duration=0.5)


def test_passing_report_passes(files):
    motion, config = files
    decision = check_gate(motion, config, rate_hz=125.0)
    assert decision.report_path == motion.with_name("robot_motion.report.json")
    assert not decision.skipped and not decision.robust_waived
    assert decision.required_pass_rate == 0.8 and decision.robust_pass_rate == 1.0


def test_no_report_is_refused(files):
    motion, config = files
    motion.with_name("robot_motion.report.json").unlink()
    with pytest.raises(GateRefusedError, match="no dry-run report for robot_motion.npz"):
        check_gate(motion, config)


def test_failing_report_is_refused_and_names_the_check(files):
    motion, config = files
    write_report(motion, config, verdict="fail")
    with pytest.raises(GateRefusedError, match=r"verdict 'fail'.*joint_limits \(worst 0.03 rad at r_el"):
        check_gate(motion, config)


def test_report_for_another_motion_is_refused(files):
    motion, config = files
    write_report(motion, config, motion_sha="0" * 64)
    with pytest.raises(GateRefusedError, match="is for another motion file"):
        check_gate(motion, config)


def test_report_for_another_config_is_refused(files):
    motion, config = files
    config.write_text(config.read_text() + "\n# edited\n")
    with pytest.raises(GateRefusedError, match="is for another robot config"):
        check_gate(motion, config)


def _looser(key: str) -> float:
    """A value of ``key`` one step less strict than its default, inside its allowed range."""
    spec = SPECS[key]
    step = max(abs(spec.default) * 0.5, 0.01)
    if spec.direction == "max":
        return min(spec.default + step, spec.high)
    return max(spec.default - step, spec.low) if spec.direction == "min" else spec.default + step


@pytest.mark.parametrize("key", sorted(k for k in SPECS if _looser(k) != SPECS[k].default))
def test_every_threshold_loosened_is_refused_naming_it(files, key):
    motion, config = files
    write_report(motion, config, thresholds={key: _looser(key)})
    with pytest.raises(
        GateRefusedError, match=rf"less strict than robot config tiny.toml \[safety\]: {key} "
    ):
        check_gate(motion, config)


@pytest.mark.parametrize(
    ("key", "value"), [("max_torque", 3.0), ("slip", 0.002), ("balance_margin", 0.01), ("robust_variants", 8)]
)
def test_a_stricter_threshold_passes(files, key, value):
    motion, config = files
    write_report(motion, config, thresholds={key: value})
    assert check_gate(motion, config, rate_hz=125.0).report is not None


def test_the_threshold_of_each_check_is_held_too(files):
    motion, config = files
    path = write_report(motion, config)
    report = json.loads(path.read_text())
    report["checks"].append({"name": "torque_saturation", "passed": True, "threshold": 5.0})
    path.write_text(json.dumps(report))
    with pytest.raises(GateRefusedError, match="check torque_saturation was judged at threshold 5.0"):
        check_gate(motion, config)


def test_the_config_table_is_the_reference(tmp_path):
    motion, config = make_played_files(tmp_path, duration=0.5)
    config.write_text(config.read_text() + "\n[safety]\nmax_torque = 2.5\n")
    write_report(motion, config, thresholds={"max_torque": 3.0})  # the default, but the config says 2.5
    with pytest.raises(GateRefusedError, match="max_torque 3 N m is above the config's 2.5"):
        check_gate(motion, config)


def test_a_report_without_thresholds_is_refused(files):
    motion, config = files
    path = write_report(motion, config)
    report = json.loads(path.read_text())
    del report["thresholds"]
    path.write_text(json.dumps(report))
    with pytest.raises(GateRefusedError, match="records no thresholds"):
        check_gate(motion, config)


@pytest.mark.parametrize("rate", [50.0, 124.0, 250.0])
def test_a_rate_mismatch_is_refused(files, rate):
    motion, config = files
    with pytest.raises(GateRefusedError, match=rf"streamed at 125.0 Hz, play streams at {rate:g} Hz"):
        check_gate(motion, config, rate_hz=rate)


@pytest.mark.parametrize("step", [0.001, 0.004, 0.005])
def test_another_physics_step_is_refused(files, step):
    motion, config = files
    write_report(motion, config, settings={"timestep": step})
    with pytest.raises(GateRefusedError, match=rf"physics step is {step} s, the validated one is 0.002 s"):
        check_gate(motion, config, rate_hz=125.0)


def test_a_report_without_a_stated_start_is_refused(files):
    motion, config = files
    path = write_report(motion, config)
    report = json.loads(path.read_text())
    report["start"] = {"procedure": "first_frame"}  # no pose
    path.write_text(json.dumps(report))
    with pytest.raises(GateRefusedError, match="states no start pose"):
        check_gate(motion, config)
    report["start"] = {"procedure": "teleport", "pose": {}}
    path.write_text(json.dumps(report))
    with pytest.raises(GateRefusedError, match="start procedure 'teleport' is not one play streams"):
        check_gate(motion, config)


def test_robust_sweep_is_required_by_default(files):
    motion, config = files
    write_report(motion, config, robust=None)
    with pytest.raises(GateRefusedError, match="holds no robust sweep; the robot config asks for 6 variants"):
        check_gate(motion, config)
    decision = check_gate(motion, config, min_robust_pass_rate=0)  # the explicit waiver
    assert decision.robust_waived and decision.record()["robust_waived"] is True


@pytest.mark.parametrize(
    ("robust", "asked", "message"),
    [
        ({"variants": 6, "pass_rate": 0.5}, None, "robust pass rate 0.5 is below the required 0.8"),
        ({"variants": 3, "pass_rate": 1.0}, None, "has 3 variants, the config asks for >= 6"),
        ({"variants": 6, "pass_rate": 0.8334}, 0.9, "robust pass rate 0.8334 is below the required 0.9"),
        ({"variants": 6, "pass_rate": 0.8334}, 0.5, None),  # a looser ask keeps the config's 0.8
        ({"variants": 6, "pass_rate": 0.7}, 0.5, "below the required 0.8"),
    ],
)
def test_robust_pass_rate(files, robust, asked, message):
    motion, config = files
    write_report(motion, config, robust={"seed": 0, "results": [], **robust})
    if message is None:
        assert check_gate(motion, config, min_robust_pass_rate=asked).required_pass_rate == 0.8
    else:
        with pytest.raises(GateRefusedError, match=message):
            check_gate(motion, config, min_robust_pass_rate=asked)


@pytest.mark.parametrize("value", [math.nan, 2.0, -0.1, math.inf])
def test_pass_rate_option_is_range_checked(files, value):
    motion, config = files
    with pytest.raises(InputError, match=r"--min-robust-pass-rate is .*, allowed range \[0, 1\]"):
        check_gate(motion, config, min_robust_pass_rate=value)


def test_the_bytes_given_are_the_bytes_hashed(files):
    motion, config = files
    data = motion.read_bytes()
    assert check_gate(motion, config, motion_bytes=data).motion_sha256 == default_sha(data)
    with pytest.raises(GateRefusedError, match="is for another motion file"):
        check_gate(motion, config, motion_bytes=data + b"\0")


def default_sha(data: bytes) -> str:
    import hashlib

    return hashlib.sha256(data).hexdigest()


def test_start_pose_is_held_to_the_report(files):
    motion, config_path = files
    config = load_robot_config(config_path)
    decision = check_gate(motion, config)
    names = config.joint_names
    decision.check_start_pose(np.zeros(len(names)), names)
    decision.check_start_pose(np.full(len(names), 0.099), names)  # inside the 0.1 rad tolerance
    off = np.zeros(len(names))
    off[1], off[3] = 0.2, -0.15
    with pytest.raises(GateRefusedError, match=rf"by more than 0.1 rad at 2 joint\(s\): {names[1]} \+0.200 "
                       rf"\(start pose \+0.000\), {names[3]} -0.150"):  # fmt: skip
        decision.check_start_pose(off, names)
    with pytest.raises(GateRefusedError, match=names[0]):
        decision.check_start_pose(np.array([math.nan, 0, 0, 0]), names)


def test_shared_report_json_is_the_fallback(files):
    motion, config = files
    motion.with_name("robot_motion.report.json").rename(motion.with_name("report.json"))
    assert default_report_path(motion).name == "report.json"
    assert check_gate(motion, config).report_path.name == "report.json"


def test_malformed_report_is_refused(files):
    motion, config = files
    report = motion.with_name("robot_motion.report.json")
    report.write_text("{not json")
    with pytest.raises(GateRefusedError, match="unreadable"):
        check_gate(motion, config)
    report.write_text(json.dumps({"kind": "something else"}))
    with pytest.raises(GateRefusedError, match="not a keyrobot dry-run report"):
        check_gate(motion, config)


def test_a_report_with_malformed_entries_is_refused_not_crashed(files):
    motion, config = files
    report = motion.with_name("robot_motion.report.json")
    data = json.loads(report.read_text())
    data["motion"] = "robot_motion.npz"  # a string where a table belongs
    report.write_text(json.dumps(data))
    with pytest.raises(GateRefusedError, match="is for another motion file"):
        check_gate(motion, config)
    data = json.loads(write_report(motion, config).read_text())
    data["thresholds"]["slip"] = "tiny"
    data["settings"]["rate_hz"] = None
    report.write_text(json.dumps(data))
    with pytest.raises(GateRefusedError, match="threshold slip is missing"):
        check_gate(motion, config)
