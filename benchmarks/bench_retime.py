"""Retimed motion durations against TOPP-RA's optimum (toppra) for the same path and limits.

``run(quick: bool = False) -> dict`` returns ``{"figures": [...], "scenarios": [...]}`` for
benchmarks/run.py; ``python benchmarks/bench_retime.py [--quick]`` prints a table. Per shipped
scenario: the character's (plan's) duration, the duration our retimer gives the robot motion,
toppra's time-optimal duration for the very path and limits our retimer was given (the IK path
through the same PCHIP, the same TOPP-RA grid, the plan's speed as the path-speed bound, rest to
rest), and the ratio ours / toppra (goal <= 1.1). Needs toppra (``pip install '.[bench]'``).
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

SCENARIOS = ("chair_sit", "chair_stand", "box_step_up", "bicycle_mount", "ladder_climb")
QUICK = ("chair_sit",)
GOAL_RATIO = 1.1


def toppra_duration(
    times: np.ndarray,
    qpos: np.ndarray,
    joint_columns: np.ndarray,
    max_velocity: np.ndarray,
    max_acceleration: np.ndarray,
    path_speed: np.ndarray | None = None,
    quat_slice: slice | None = slice(3, 7),
    collocation: bool = False,
) -> float:
    """toppra's time-optimal duration [s] of the path our retimer follows (rest to rest).

    The path-speed bound ds/dt <= path_speed(s) (default 1, the plan's speed) enters toppra as one
    more path column c(s) with c'(s) = 1 / path_speed(s) and velocity limit 1. The acceleration
    limits use toppra's default (interpolation) discretisation, or with ``collocation`` the scheme
    our solver uses (the limits at the grid points only).
    """
    import toppra
    import toppra.algorithm
    import toppra.constraint

    from keyrobot.retarget.timescale import configuration_path, path_grid

    path = configuration_path(times, qpos, quat_slice)
    s_knots = times - times[0]
    speed = np.ones(len(times)) if path_speed is None else np.clip(np.asarray(path_speed, float), 1e-3, 1.0)
    columns = np.asarray(joint_columns)

    class _Path(toppra.interpolator.AbstractGeometricPath):
        def __call__(self, s: np.ndarray | float, order: int = 0) -> np.ndarray:
            s_arr = np.atleast_1d(np.asarray(s, float))
            with np.errstate(over="ignore", invalid="ignore"):
                q = np.nan_to_num(path(s_arr, order)[:, columns])
            if order == 0:
                extra = np.interp(
                    s_arr, s_knots, np.concatenate([[0.0], np.cumsum(np.diff(s_knots) / speed[1:])])
                )
            elif order == 1:
                extra = 1.0 / np.interp(s_arr, s_knots, speed)
            else:
                extra = np.zeros_like(s_arr)
            out = np.hstack([q, extra[:, None]])
            return out if np.ndim(s) else out[0]

        @property
        def dof(self) -> int:
            return len(columns) + 1

        @property
        def path_interval(self) -> np.ndarray:
            return np.array([0.0, s_knots[-1]])

    v = np.append(np.asarray(max_velocity, float), 1.0)
    a = np.append(np.asarray(max_acceleration, float), 1e9)
    constraints = [
        toppra.constraint.JointVelocityConstraint(np.stack([-v, v], axis=1)),
        toppra.constraint.JointAccelerationConstraint(
            np.stack([-a, a], axis=1),
            discretization_scheme=toppra.constraint.DiscretizationType.Collocation
            if collocation
            else toppra.constraint.DiscretizationType.Interpolation,
        ),
    ]
    grid = path_grid(times)
    instance = toppra.algorithm.TOPPRA(constraints, _Path(), gridpoints=grid, solver_wrapper="seidel")
    _, sd, _ = instance.compute_parameterization(0.0, 0.0)
    if sd is None:
        raise RuntimeError("toppra found no parameterisation")
    return float(np.sum(2 * np.diff(grid) / (sd[1:] + sd[:-1])))


def run(quick: bool = False) -> dict[str, Any]:
    """Synthesise and retarget each shipped scenario; time its IK path with ours and with toppra."""
    import keyrobot.retarget.pipeline as pipeline
    from keyrobot.planning.scenario import load_scenario
    from keyrobot.planning.synthesize import synthesize
    from keyrobot.robot_config import load_robot_config

    robot = load_robot_config("op3")
    rows = []
    original = pipeline.time_scale
    for name in QUICK if quick else SCENARIOS:
        motion = synthesize(load_scenario(name), fps=100.0).motion
        calls: list[tuple[tuple, dict, Any]] = []

        def capture(*args: Any, calls: list = calls, **kwargs: Any) -> Any:
            timed = original(*args, **kwargs)
            calls.append((args, kwargs, timed))
            return timed

        pipeline.time_scale = capture  # the very path and limits the pipeline hands the retimer
        try:
            robot_motion, report = pipeline.retarget(motion, robot)
        finally:
            pipeline.time_scale = original
        (args, kwargs, timed) = calls[0]
        times, qpos, columns, v_max, a_max, _fps = args
        optimum = toppra_duration(times, qpos, columns, v_max, a_max, kwargs.get("path_speed"))
        ours = float(timed.warp[-1])
        rows.append({
            "scenario": name,
            "character_s": float(motion.duration),
            "ours_s": ours,
            "robot_motion_s": float(robot_motion.duration),
            "toppra_s": optimum,
            "ratio": ours / optimum,
            "within_limits": bool(report["time_scaling"]["within_limits"]),
            "passes": int(timed.passes),
        })  # fmt: skip
    worst = max(rows, key=lambda r: r["ratio"])
    figures = [
        {"name": f"retimed duration / TOPP-RA optimum, worst ({worst['scenario']})", "value": round(worst["ratio"], 3),
         "unit": "x", "reference": f"goal <= {GOAL_RATIO}; toppra 0.6 on the same path and limits"},
    ] + [
        {"name": f"{r['scenario']} duration: ours (toppra; character)", "value": round(r["ours_s"], 2), "unit": "s",
         "reference": f"toppra {r['toppra_s']:.2f} s, ratio {r['ratio']:.3f}; character {r['character_s']:.2f} s"}
        for r in rows
    ]  # fmt: skip
    return {"figures": figures, "scenarios": rows}


def main(argv: list[str]) -> int:
    result = run(quick="--quick" in argv)
    print("| scenario | character [s] | ours [s] | toppra [s] | ours / toppra | passes | within limits |")
    print("|---|---|---|---|---|---|---|")
    for r in result["scenarios"]:
        print(
            f"| {r['scenario']} | {r['character_s']:.2f} | {r['ours_s']:.2f} | {r['toppra_s']:.2f} "
            f"| {r['ratio']:.3f} | {r['passes']} | {r['within_limits']} |"
        )
    return 0 if all(r["ratio"] <= GOAL_RATIO and r["within_limits"] for r in result["scenarios"]) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
