"""The retarget benchmark's capture of our IK (what mink is then given) on an own-body plan, whose seat is
solved twice: both solves are timed, and the inputs kept are those of the motion written."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from keyrobot.planning.scenario import load_scenario
from keyrobot.planning.synthesize import synthesize
from keyrobot.robot_config import load_robot_config
from tests.scripts import load_script

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_retarget.py"


def test_the_capture_times_both_solves_of_a_seated_own_body_plan_and_keeps_the_final_inputs(monkeypatch):
    import keyrobot.retarget.pipeline as pipeline

    bench = load_script(BENCH, "bench_retarget")
    motion = synthesize(load_scenario("op3/chair_sit")).motion
    calls = []
    solve = pipeline.solve_sequence
    monkeypatch.setattr(pipeline, "solve_sequence", lambda *a, **k: calls.append(k) or solve(*a, **k))
    captured, report = bench._capture_retarget(motion, load_robot_config("op3"))
    assert len(calls) == 2 and "resume" in calls[1]  # the seat's measured shift, solved again from its start
    assert 0 < captured["loop_seconds"] <= report["performance"]["ik_cpu_seconds"]
    assert captured["qpos"].shape[0] == motion.num_frames
    errors = bench.stance_errors_mm(captured["kin"], captured["inputs"], captured["qpos"])
    assert errors and max(errors.values()) < 2.0  # the captured inputs are the ones the solution holds
    assert np.all(np.isfinite(captured["qpos"]))
