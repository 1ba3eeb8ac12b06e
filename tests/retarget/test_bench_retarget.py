"""The retarget benchmark's capture of our IK (what mink is then given) on an own-body plan, whose seat is
seen ahead and whose seat and root targets then move: all of the IK's per-frame work is timed, and the inputs
kept are those of the motion written."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from keyrobot.planning.scenario import load_scenario
from keyrobot.planning.synthesize import synthesize
from keyrobot.robot_config import load_robot_config
from tests.scripts import load_script

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_retarget.py"


def test_the_capture_times_the_whole_loop_of_a_seated_own_body_plan_and_keeps_the_final_inputs(monkeypatch):
    import keyrobot.retarget.pipeline as pipeline

    bench = load_script(BENCH, "bench_retarget")
    motion = synthesize(load_scenario("op3/chair_sit")).motion
    calls = []
    solver_class = pipeline.SequenceSolver

    class Counting(solver_class):
        def set_inputs(self, inputs):
            calls.append("set_inputs")
            return solver_class.set_inputs(self, inputs)

        def ahead(self, t, q_from=None):
            calls.append("ahead")
            return solver_class.ahead(self, t, q_from)

    monkeypatch.setattr(pipeline, "SequenceSolver", Counting)
    captured, report = bench._capture_retarget(motion, load_robot_config("op3"))
    assert calls == ["set_inputs", "ahead", "set_inputs"]  # built, the seat seen ahead, its targets moved
    assert report["seat_contact"][0]["shift_mm"] != 0.0
    assert 0 < captured["loop_seconds"] <= report["performance"]["ik_cpu_seconds"]
    assert captured["qpos"].shape[0] == motion.num_frames
    errors = bench.stance_errors_mm(captured["kin"], captured["inputs"], captured["qpos"])
    assert errors and max(errors.values()) < 2.0  # the captured inputs are the ones the solution holds
    assert np.all(np.isfinite(captured["qpos"]))
