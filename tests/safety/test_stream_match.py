"""What streams is what was simulated: the dry-run's command stream (soft start from the report's start
pose, then the motion resampled at 125 Hz) equals, sample by sample, what ``play`` writes to a bus."""

from __future__ import annotations

import motions as M  # noqa: N812
import numpy as np
import pytest

from keyrobot.playback import play
from keyrobot.playback.clock import DeadlineClock
from keyrobot.playback.gate import check_gate
from keyrobot.safety.api import dry_run_full
from keyrobot.safety.options import DryRunOptions
from keyrobot.safety.report import write_report
from tests.playback.fakes import InMemoryFakeBus, VirtualTime, quiet_options


@pytest.fixture
def virtual_time(monkeypatch):
    """A clock that moves only when the stream sleeps (no spin, no adaptation): no slot is ever late, whatever
    the machine's load (a loaded CI machine once skipped one of 130 slots, and the streams differed in length),
    and the clock ends exactly on the last slot's deadline."""
    import keyrobot.playback.player as player_module
    import keyrobot.playback.ramp as ramp_module

    time = VirtualTime(read_ns=0)

    def virtual_clock(rate_hz: float, spin_ns: int = 0, **_real_time: object) -> DeadlineClock:
        return DeadlineClock(rate_hz, 0, clock=time.now_ns, sleep=time.sleep, adaptive=False)

    monkeypatch.setattr(player_module, "DeadlineClock", virtual_clock)  # the motion
    monkeypatch.setattr(ramp_module, "DeadlineClock", virtual_clock)  # the soft start
    return time


@pytest.mark.parametrize("start", ["first_frame", "stand"])
def test_the_dry_run_streams_what_play_streams(op3, tmp_path, start, virtual_time):
    # 50 fps key-frames resampled at 125 Hz (the last interval is a short one), the first frame away from
    # stand so the stand start has a real ramp, one goal beyond a limit so both clamp the same way
    _, begin, goal = M._posed(op3, head_pan=-0.3, l_sho_roll=0.4)
    goal[op3.joint_names.index("head_pan")] = 0.45
    goal[op3.joint_names.index("l_el")] = op3.joint("l_el").max_position + 0.05
    joints = M._blend(begin, goal, 0.37, hold=0.06, lead=0.1)
    path = M.save(M.feet_fixed_motion(op3, joints), tmp_path, "short")
    report, run = dry_run_full(path, None, DryRunOptions(start=start, robust=0))
    trace = run.trace
    assert run.scene.joint_names == op3.joint_names
    simulated = np.clip(trace.command_q[trace.settle_rows :], op3.lower, op3.upper)  # soft start + motion
    assert trace.ramp_rows >= 64  # the soft start is streamed and simulated for either start

    write_report(report, tmp_path / "short.report.json")
    start_pose = np.array([report["start"]["pose"][n] for n in op3.joint_names])
    bus = InMemoryFakeBus(op3, start=start_pose)  # the robot put down at the report's start pose
    gate_ok = report["verdict"] == "pass"
    options = quiet_options(hold_last_s=0.0, rate_hz=125.0)
    if gate_ok:
        options.gate = check_gate(path, op3, rate_hz=125.0, min_robust_pass_rate=0)
    else:  # the clamped elbow fails joint_limits: stream it without the gate, the comparison is the point
        options.skip_safety_check_i_accept_the_risk = True
    result = play(path, op3, bus, options)
    assert result.completed, result.detail
    played = np.array(bus.goals[1 : 1 + len(simulated)])  # goals[0]: the present pose, before torque-on
    assert played.shape == simulated.shape
    np.testing.assert_array_equal(played, simulated)
    assert len(bus.goals) >= 1 + len(simulated)
    # both streams (soft start, motion) ran on the virtual clock: 8 ms a slot, each one's first slot at once
    assert virtual_time.ns == (len(simulated) - 2) * 8_000_000
