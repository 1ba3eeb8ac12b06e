"""Retargeting speed on the shipped scenarios at 100 fps, ours beside mink in the same process run.

``run(quick: bool = False) -> dict`` returns ``{"figures": [...], "scenarios": [...]}`` for
benchmarks/run.py; ``python benchmarks/bench_retarget.py [--quick]`` prints a table.

Ours: the IK figure of the retarget report (targets, support polygons and the per-frame
whole-body QP with every constraint on: stance equalities, CoM balance, CoM speed, joint and
velocity limits, self-collision and floor rows); the full call (plus sag compensation, time
scaling, report with collision checks) is listed beside it, and the per-frame loop alone
(``SequenceSolver``, the part mink's figure covers) for a like-for-like ratio.

mink (``pip install '.[bench]'``; skipped with a note when it is not installed): the IK
library under GMR, given the same OP3 model, the same per-frame targets our IK tracks (both
soles, the pelvis and both hands as frame tasks with our task weights, our posture target as a
posture task), configuration limits (our joint limits minus the margin), the same joint
velocity limits, the daqp solver, one solve per frame at the frame period, the same number of
first-frame iterations. Both trackers' contact errors are measured on their IK frames with one
function: per supporting site (soles; the seat, which mink is not given as a task), the worst
distance to its frozen stance target over the frames it supports.

Times are process CPU time (the machine may be shared), best of 3 runs of each tracker taken
alternately, BLAS on one thread.
"""

from __future__ import annotations

import copy
import os
import time
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core: no threaded BLAS
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np  # after the thread settings above

SCENARIOS = (
    "chair_sit", "chair_stand", "box_step_up", "bicycle_mount", "ladder_climb",  # a scaled human's plans
    "op3/chair_sit", "op3/chair_stand", "op3/box_step_up", "op3/bicycle_mount", "op3/ladder_climb",  # the OP3's own
)  # fmt: skip
QUICK = ("chair_sit", "chair_stand")
GMR_FRAMES_PER_SECOND = "35-70 frames/s (GMR, desktop CPU)"
REPEATS, QUICK_REPEATS = 3, 2  # ours and mink alternately, best of each
MINK_TASK_SITES = ("l_sole", "r_sole", "l_hand", "r_hand")  # plus the root site (pelvis)
CONVERGED_STEP = 1e-6  # [rad, m] the step below which a first-frame solve stops (keyrobot.retarget.ik)


def mink_available() -> str | None:
    """mink's version, or None when mink (or daqp under qpsolvers) is not installed."""
    try:
        import mink
        import qpsolvers

        if "daqp" not in qpsolvers.available_solvers:
            return None
        from importlib.metadata import version

        del mink
        return version("mink")
    except ImportError:
        return None


def _capture_retarget(motion: Any, robot: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    """Our retarget, keeping what its IK was given and what it returned (for mink and the errors)."""
    import keyrobot.retarget.pipeline as pipeline

    captured: dict[str, Any] = {"loop_seconds": 0.0}
    solver_class = pipeline.SequenceSolver
    depth = [0]  # a timed method calling another (the constructor sets the inputs) is timed once

    def timed(method):  # type: ignore[no-untyped-def]
        def call(self, *args, **kwargs):  # type: ignore[no-untyped-def]
            started = time.process_time()
            depth[0] += 1
            try:
                return method(self, *args, **kwargs)
            finally:
                depth[0] -= 1
                if depth[0] == 0:
                    captured["loop_seconds"] += time.process_time() - started

        return call

    class Recording(solver_class):  # type: ignore[misc, valid-type]
        """The IK's per-frame loop, timed whole: its setup, every stretch solved, an own-body seat's look-ahead
        and the inputs replaced after the seat's shift (keyrobot.retarget.seat_contact)."""

        __init__ = timed(solver_class.__init__)
        set_inputs = timed(solver_class.set_inputs)
        run = timed(solver_class.run)
        ahead = timed(solver_class.ahead)

        def result(self):  # type: ignore[no-untyped-def]
            solved = solver_class.result(self)
            captured.update(kin=self.kin, config=self.config, inputs=self.inputs, times=self.times,
                            velocity_limit=self.velocity_limit, qpos=solved.qpos.copy())  # fmt: skip
            return solved

    pipeline.SequenceSolver = Recording
    try:
        started = time.process_time()
        _, report = pipeline.retarget(motion, robot)
        captured["total_seconds"] = time.process_time() - started
    finally:
        pipeline.SequenceSolver = solver_class
    return captured, report


def stance_errors_mm(kin: Any, inputs: Any, qpos: np.ndarray) -> dict[str, float]:
    """Per supporting effector site (soles, seat), the worst distance [mm] to its frozen stance target
    over the frames it supports, at configurations ``qpos`` (T, nq); 0 for a site that never supports."""
    errors = {}
    for e in inputs.effectors:
        if not e.mapping.support_patch:
            continue
        frames = np.flatnonzero(e.contact)
        worst = 0.0
        for t in frames[frames > 0]:
            kin.set_qpos(qpos[t])
            worst = max(worst, float(np.linalg.norm(kin.data.site_xpos[e.site] - e.p_target_world[t])))
        errors[e.mapping.site] = 1e3 * worst
    return errors


def _sole_and_seat(errors: dict[str, float]) -> tuple[float, float]:
    """(worst sole error, seat error) [mm] from :func:`stance_errors_mm`."""
    soles = [v for site, v in errors.items() if site.endswith("sole")]
    seats = [v for site, v in errors.items() if not site.endswith("sole")]
    return max(soles, default=0.0), max(seats, default=0.0)


def run_mink(captured: dict[str, Any]) -> tuple[np.ndarray, float]:
    """mink on our IK's inputs; returns (qpos (T, nq), CPU seconds of the per-frame loop)."""
    import mink
    import mujoco

    from keyrobot.retarget.sequence import initial_qpos

    kin, config, inputs, times = captured["kin"], captured["config"], captured["inputs"], captured["times"]
    model = copy.copy(kin.model)  # the IK's compiled OP3 (its sites); mink must not change ours
    joint_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in kin.joint_names]
    model.jnt_range[joint_ids, 0] = kin.lower  # the robot config's limits, as ours
    model.jnt_range[joint_ids, 1] = kin.upper
    configuration = mink.Configuration(model)
    by_site = {e.mapping.site: e for e in inputs.effectors}
    tasks, targets = [], []
    for site in (config.root_site, *MINK_TASK_SITES):
        if site == config.root_site:
            weight = np.array(
                [config.root_horizontal_weight, config.root_horizontal_weight, config.root_weight]
            )
            orientation, p, R = config.root_orientation_weight, inputs.p_root_world, inputs.R_root_world
        else:
            e = by_site[site]
            weight, orientation = float(np.max(e.weight)), float(np.max(e.orientation_weight))
            p, R = e.p_target_world, e.R_target_world
        tasks.append(mink.FrameTask(site, "site", position_cost=weight, orientation_cost=orientation))
        targets.append((p, R))
    posture_cost = np.zeros(model.nv)
    posture_cost[kin.joint_dof] = config.posture_weight * inputs.posture_weights
    posture = mink.PostureTask(model, cost=posture_cost)
    tasks.append(posture)
    velocity = captured["velocity_limit"]
    limits = [mink.ConfigurationLimit(model, min_distance_from_limits=config.joint_margin)]
    if velocity is not None:
        limits.append(mink.VelocityLimit(model, dict(zip(kin.joint_names, velocity.tolist(), strict=True))))
    lower_q, upper_q = kin.lower + config.joint_margin, kin.upper - config.joint_margin
    T = times.shape[0]
    dt = float(np.median(np.diff(times))) if T > 1 else 0.01
    out = np.empty((T, model.nq))
    q = initial_qpos(kin, config, inputs.p_root_world[0])
    started = time.process_time()
    configuration.update(q)
    target_q = q.copy()
    for t in range(T):
        for task, (p, R) in zip(tasks, targets, strict=False):
            task.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(R[t]), p[t]))
        target_q[kin.joint_qpos] = np.clip(inputs.q_posture[t], lower_q, upper_q)
        posture.set_target(target_q)
        for _ in range(config.first_frame_iterations if t == 0 else 1):
            v = mink.solve_ik(configuration, tasks, dt, "daqp", damping=config.damping, limits=limits)
            configuration.integrate_inplace(v, dt)
            if t == 0 and float(np.linalg.norm(v)) * dt < CONVERGED_STEP:
                break  # our first frame stops there too
        out[t] = configuration.q
    return out, time.process_time() - started


def run(quick: bool = False, only: tuple[str, ...] = ()) -> dict[str, Any]:
    """Retarget each shipped scenario onto the OP3 (after one warm-up), ours and mink's, and time both."""
    from keyrobot.planning.scenario import load_scenario
    from keyrobot.planning.synthesize import synthesize
    from keyrobot.retarget import retarget
    from keyrobot.robot_config import load_robot_config

    robot = load_robot_config("op3")
    mink_version = mink_available()
    rows = []
    names = only or (QUICK if quick else SCENARIOS)
    retarget(synthesize(load_scenario(names[0]), fps=100.0).motion, robot)  # warm-up (imports, caches)
    for name in names:
        motion = synthesize(load_scenario(name), fps=100.0).motion
        # ours and mink alternately, best of REPEATS each: a burst of load on a shared machine then
        # hits both sides rather than one
        ik_seconds, loop_seconds, total_seconds, mink_seconds = [], [], [], []
        for _ in range(QUICK_REPEATS if quick else REPEATS):
            captured, report = _capture_retarget(motion, robot)
            ik_seconds.append(report["performance"]["ik_cpu_seconds"])
            loop_seconds.append(captured["loop_seconds"])
            total_seconds.append(captured["total_seconds"])
            if mink_version is not None:
                mink_qpos, seconds = run_mink(captured)
                mink_seconds.append(seconds)
        perf = report["performance"]
        T = motion.num_frames
        row: dict[str, Any] = {
            "scenario": name,
            "frames": T,
            "ik_frames_per_second": T / min(ik_seconds),
            "loop_frames_per_second": T / min(loop_seconds),
            "total_frames_per_second": T / min(total_seconds),
            "ik_steps_per_frame": perf["ik_iterations"] / T,
            "time_scaling": report["time_scaling"]["factor"],
            "qp_fallback_frames": len(perf["qp_fallback_frames"]),
        }
        row["sole_error_mm"], row["seat_error_mm"] = _sole_and_seat(
            stance_errors_mm(captured["kin"], captured["inputs"], captured["qpos"])
        )
        if mink_version is not None:
            row["mink_frames_per_second"] = T / min(mink_seconds)
            row["ratio_to_mink"] = row["ik_frames_per_second"] / row["mink_frames_per_second"]
            row["loop_ratio_to_mink"] = row["loop_frames_per_second"] / row["mink_frames_per_second"]
            row["mink_sole_error_mm"], row["mink_seat_error_mm"] = _sole_and_seat(
                stance_errors_mm(captured["kin"], captured["inputs"], mink_qpos)
            )
        rows.append(row)
    frames = sum(r["frames"] for r in rows)
    ik_seconds = sum(r["frames"] / r["ik_frames_per_second"] for r in rows)
    total_seconds = sum(r["frames"] / r["total_frames_per_second"] for r in rows)
    figures = [
        {"name": "retarget IK, all scenarios", "value": round(frames / ik_seconds), "unit": "frames/s",
         "reference": f"goal >= 1000; {GMR_FRAMES_PER_SECOND}"},
        {"name": "retarget end to end (IK + time scaling + report)", "value": round(frames / total_seconds),
         "unit": "frames/s", "reference": "the IK figure plus sag compensation, time scaling and report"},
    ]  # fmt: skip
    if mink_version is None:
        note = "mink not installed (pip install '.[bench]'): no side-by-side figure"
        figures.append({"name": "retarget IK vs mink", "value": "skipped", "unit": "", "reference": note})
    else:
        for r in rows:
            figures.append({
                "name": f"retarget IK / mink {mink_version}, {r['scenario']}", "value": round(r["ratio_to_mink"], 2),
                "unit": "x",
                "reference": f"goal >= 1.0 (stretch 2); ours {r['ik_frames_per_second']:.0f} vs mink "
                             f"{r['mink_frames_per_second']:.0f} frames/s; stance soles {r['sole_error_mm']:.1f} vs "
                             f"{r['mink_sole_error_mm']:.1f} mm, seat {r['seat_error_mm']:.1f} vs {r['mink_seat_error_mm']:.1f} mm",
            })  # fmt: skip
    return {"figures": figures, "scenarios": rows, "mink": mink_version}


def _table(result: dict[str, Any]) -> str:
    with_mink = result["mink"] is not None
    header = f"{'scenario':<15}{'frames':>7}{'ours IK/s':>11}{'end-to-end':>12}{'slow-down':>11}{'soles mm':>10}{'seat mm':>9}"
    if with_mink:
        header += f"{'mink/s':>9}{'ours/mink':>11}{'loop/mink':>11}{'mink soles mm':>15}{'mink seat mm':>14}"
    lines = [header]
    for r in result["scenarios"]:
        line = (
            f"{r['scenario']:<15}{r['frames']:>7}{r['ik_frames_per_second']:>11.0f}{r['total_frames_per_second']:>12.0f}"
            f"{r['time_scaling']:>10.2f}x{r['sole_error_mm']:>10.2f}{r['seat_error_mm']:>9.2f}"
        )
        if with_mink:
            line += (
                f"{r['mink_frames_per_second']:>9.0f}{r['ratio_to_mink']:>10.2f}x{r['loop_ratio_to_mink']:>10.2f}x"
                f"{r['mink_sole_error_mm']:>15.2f}{r['mink_seat_error_mm']:>14.2f}"
            )
        lines.append(line)
    if not with_mink:
        lines.append("mink is not installed (pip install '.[bench]'): its columns are skipped")
    lines.append(
        "soles/seat: worst distance of a supporting sole/seat site to its frozen stance target on the IK frames"
    )
    for f in result["figures"]:
        lines.append(f"{f['name']}: {f['value']} {f['unit']} (reference: {f['reference']})")
    return "\n".join(lines)


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help=f"only {', '.join(QUICK)}, best of {QUICK_REPEATS}")
    parser.add_argument("--only", default="", help="comma-separated scenario names (default: all shipped)")
    args = parser.parse_args()
    only = tuple(n for n in args.only.split(",") if n)
    unknown = [n for n in only if n not in SCENARIOS]
    if unknown:
        parser.error(f"--only: unknown scenario(s) {', '.join(unknown)}; shipped: {', '.join(SCENARIOS)}")
    print(_table(run(quick=args.quick, only=only)))
