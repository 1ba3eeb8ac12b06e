"""Retimed motion durations against TOPP-RA's optimum (toppra) for the same path and limits.

``run(quick: bool = False) -> dict`` returns ``{"figures": [...], "scenarios": [...]}`` for
benchmarks/run.py; ``python benchmarks/bench_retime.py [--quick]`` prints a table. Per shipped
scenario: the character's (plan's) duration, the duration our retimer gives the robot motion,
toppra's time-optimal duration for the very path, limits and constraints our retimer was given
(captured from the pipeline: the IK path through the same PCHIP, the commanded joints, the
quasi-static CoM columns, the plan's speed as the path-speed bound, rest to rest) on a uniform
grid of 16 points per frame, and the ratio ours / toppra (goal <= 1.1). toppra on a 2-per-frame
grid is listed beside it with its worst finite difference on the resampled frames: a coarse grid
holds the limits only at its points. Needs toppra (``pip install '.[bench]'``).
"""

from __future__ import annotations

import sys
import time
from typing import Any, NamedTuple

import numpy as np

SCENARIOS = (
    "chair_sit", "chair_stand", "box_step_up", "bicycle_mount", "ladder_climb",  # a scaled human's plans
    "op3/chair_sit", "op3/chair_stand", "op3/box_step_up", "op3/bicycle_mount", "op3/ladder_climb",  # the OP3's own
)  # fmt: skip
QUICK = ("chair_sit",)
GOAL_RATIO = 1.1
FINE = 16  # toppra grid points per frame interval for the reference: fine enough to hold between them
COARSE = 2  # and a coarse grid, to show what it misses between its points


class Reference(NamedTuple):
    """toppra's optimum: duration [s] and, once resampled at the output rate like ours, the worst
    finite-difference velocity and acceleration as fractions of the limits (above 1: outside), and
    the grid points per frame it was computed on."""

    duration: float
    velocity_ratio: float
    acceleration_ratio: float
    per_frame: int


def toppra_reference(
    times: np.ndarray,
    qpos: np.ndarray,
    joint_columns: np.ndarray,
    max_velocity: np.ndarray,
    max_acceleration: np.ndarray,
    fps: float,
    path_speed: np.ndarray | None = None,
    per_frame: int = 16,
    collocation: bool = False,
    quat_slice: slice | None = slice(3, 7),
    retry_until: int | None = None,
) -> Reference:
    """toppra's time-optimal timing of the path our retimer follows (rest to rest), on a uniform
    grid of ``per_frame`` points per original frame interval.

    Limits (J,) or per original frame (T, J) (inf: none; a grid point takes the smaller of its
    frames' limits, as ours does). toppra's acceleration limits are constant, so each column enters
    divided by its acceleration limit (limit 1; velocity limit v / a, varying); the path-speed bound ds/dt <= path_speed (default 1, the plan's speed) is one more
    column c(s), c'(s) = 1 / path_speed(s), velocity limit 1. The acceleration limits use toppra's
    default (interpolation) discretisation, or with ``collocation`` the limits at the grid points only.
    Where toppra reports the path uncontrollable (its LP solver fails at a sharp corner), the grid
    gets one more point per frame, up to ``retry_until`` (default per_frame + 3).
    """
    retry_until = per_frame + 3 if retry_until is None else retry_until
    import toppra
    import toppra.algorithm
    import toppra.constraint

    from keyrobot.retarget.timescale import configuration_path, finite_differences, path_grid
    from keyrobot.retarget.topp import Profile, path_position

    T = len(times)
    path = configuration_path(times, qpos, quat_slice)
    s_knots = times - times[0]
    speed = np.ones(T) if path_speed is None else np.clip(np.asarray(path_speed, float), 1e-3, 1.0)
    columns = np.asarray(joint_columns)
    J = len(columns)
    v_frame = np.broadcast_to(np.asarray(max_velocity, float), (T, J))
    a_frame = np.broadcast_to(np.asarray(max_acceleration, float), (T, J))
    grid = path_grid(times, per_frame)
    lo = np.clip(np.searchsorted(s_knots, grid, side="right") - 1, 0, T - 1)
    hi = np.clip(np.searchsorted(s_knots, grid, side="left"), 0, T - 1)
    hi = np.where(hi == lo, np.minimum(lo + 1, T - 1), hi)
    knot = np.isin(grid, s_knots)
    lo = np.where(knot & (lo > 0), lo - 1, lo)  # a knot: the frames on both sides
    inverse_v = 1.0 / np.minimum(v_frame[lo], v_frame[hi])
    inverse_a = 1.0 / np.minimum(a_frame[lo], a_frame[hi])

    class _Path(toppra.interpolator.AbstractGeometricPath):
        def __call__(self, s: np.ndarray | float, order: int = 0) -> np.ndarray:
            s_arr = np.atleast_1d(np.asarray(s, float))
            with np.errstate(over="ignore", invalid="ignore"):
                q = np.nan_to_num(path(s_arr, order)[:, columns])
            at = np.clip(np.searchsorted(grid, s_arr), 0, len(grid) - 1)
            if order == 0:
                extra = np.interp(
                    s_arr, s_knots, np.concatenate([[0.0], np.cumsum(np.diff(s_knots) / speed[1:])])
                )
            elif order == 1:
                extra = 1.0 / np.interp(s_arr, s_knots, speed)
            else:
                extra = np.zeros_like(s_arr)
            out = np.hstack([q * inverse_a[at], extra[:, None]])
            return out if np.ndim(s) else out[0]

        @property
        def dof(self) -> int:
            return J + 1

        @property
        def path_interval(self) -> np.ndarray:
            return np.array([0.0, s_knots[-1]])

    # the columns divided by their acceleration limit: acceleration limit 1, velocity limit v / a
    v_scaled = np.hstack([np.nan_to_num(inverse_a / inverse_v, posinf=1e6), np.ones((len(grid), 1))])
    a = np.append(np.ones(J), 1e6)  # 1e6: not binding (toppra's LP solver copes badly with inf)
    scheme = toppra.constraint.DiscretizationType
    constraints = [
        toppra.constraint.JointVelocityConstraintVarying(
            lambda s: np.stack(
                [
                    -v_scaled[np.searchsorted(grid, s).clip(0, len(grid) - 1)],
                    v_scaled[np.searchsorted(grid, s).clip(0, len(grid) - 1)],
                ],
                axis=1,
            )
        ),
        toppra.constraint.JointAccelerationConstraint(
            np.stack([-a, a], axis=1),
            discretization_scheme=scheme.Collocation if collocation else scheme.Interpolation,
        ),
    ]
    instance = toppra.algorithm.TOPPRA(constraints, _Path(), gridpoints=grid, solver_wrapper="seidel")
    _, sd, _ = instance.compute_parameterization(0.0, 0.0)
    if sd is None:
        if per_frame < retry_until:  # toppra's seidel LP fails now and then at a sharp corner
            return toppra_reference(
                times, qpos, joint_columns, max_velocity, max_acceleration, fps, path_speed, per_frame + 1,
                collocation, quat_slice, retry_until,
            )  # fmt: skip
        raise RuntimeError(f"toppra found no parameterisation ({instance.problem_data.return_code})")
    x = np.asarray(sd, float) ** 2
    step = 2 * np.diff(grid)
    profile = Profile(x, np.diff(x) / step, np.concatenate([[0.0], np.cumsum(step / (sd[1:] + sd[:-1]))]))
    out_times = np.arange(int(np.ceil(profile.t[-1] * fps - 1e-9)) + 1) / fps
    s_out = path_position(profile, grid, np.minimum(out_times, profile.t[-1]))
    with np.errstate(over="ignore", invalid="ignore"):
        velocity, acceleration = finite_differences(out_times, path(s_out)[:, columns])
    frame = np.clip(np.rint(np.interp(s_out, s_knots, np.arange(T))).astype(int), 0, T - 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio_v = np.nan_to_num(np.abs(velocity) / v_frame[frame[:-1]]).max(initial=0.0)
        ratio_a = np.nan_to_num(np.abs(acceleration) / a_frame[frame[1:-1]]).max(initial=0.0)
    return Reference(float(profile.t[-1]), float(ratio_v), float(ratio_a), per_frame)


def topp_reference(
    times: np.ndarray,
    qpos: np.ndarray,
    joint_columns: np.ndarray,
    max_velocity: np.ndarray,
    max_acceleration: np.ndarray,
    path_speed: np.ndarray | None = None,
    per_frame: int = 16,
    quat_slice: slice | None = slice(3, 7),
) -> float:
    """The same TOPP-RA optimum [s] computed by keyrobot's own solver (topp.py, equal to toppra's to
    1e-8 where toppra succeeds) with the full limits (no headroom, no verification or tightening),
    on a uniform grid of ``per_frame`` points per frame: the reference where toppra fails."""
    from keyrobot.retarget.timescale import configuration_path, path_derivatives, path_grid
    from keyrobot.retarget.topp import time_optimal_profile

    T = len(times)
    path = configuration_path(times, qpos, quat_slice)
    s_knots = times - times[0]
    speed = np.ones(T) if path_speed is None else np.clip(np.asarray(path_speed, float), 1e-3, 1.0)
    J = len(joint_columns)
    v_frame = np.broadcast_to(np.asarray(max_velocity, float), (T, J))
    a_frame = np.broadcast_to(np.asarray(max_acceleration, float), (T, J))
    grid = path_grid(times, per_frame)
    lo = np.clip(np.searchsorted(s_knots, grid, side="right") - 1, 0, T - 2)
    lo_knot = np.where(np.isin(grid, s_knots) & (lo > 0), lo - 1, lo)
    v = np.minimum(np.minimum(v_frame[lo_knot], v_frame[lo + 1]), 1e12)
    a = np.minimum(np.minimum(a_frame[lo_knot], a_frame[lo + 1]), 1e12)
    dq, ddq, left = path_derivatives(path, grid, np.asarray(joint_columns))
    profile = time_optimal_profile(grid, dq, ddq, v, a, np.interp(grid, s_knots, speed) ** 2, left)
    return float(profile.t[-1])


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
        calls: list[tuple[tuple, dict, Any, float]] = []

        def capture(*args: Any, calls: list = calls, **kwargs: Any) -> Any:
            started = time.process_time()
            timed = original(*args, **kwargs)
            calls.append((args, kwargs, timed, time.process_time() - started))
            return timed

        pipeline.time_scale = capture  # the very path and limits the pipeline hands the retimer
        try:
            robot_motion, report = pipeline.retarget(motion, robot)
        finally:
            pipeline.time_scale = original
        # the last call: after the CoM check of the output frames, with the limits it tightened (if any)
        (args, kwargs, timed, seconds) = calls[-1]
        times, qpos, columns, v_max, a_max, fps = args
        speed = kwargs.get("path_speed")
        own = topp_reference(times, qpos, columns, v_max, a_max, speed, FINE)
        references = {}
        for label, per_frame in (("fine", FINE), ("coarse", COARSE)):
            try:
                references[label] = toppra_reference(
                    times, qpos, columns, v_max, a_max, fps, speed, per_frame
                )
            except RuntimeError:  # toppra's LP solver gave up (see toppra_reference)
                references[label] = None
        fine, coarse = references["fine"], references["coarse"]
        optimum = fine.duration if fine is not None else own
        ours = float(timed.warp[-1])
        rows.append({
            "scenario": name,
            "character_s": float(motion.duration),
            "ours_s": ours,
            "robot_motion_s": float(robot_motion.duration),
            "toppra_s": fine.duration if fine is not None else None,
            "own_topp_s": own,
            "reference": "toppra" if fine is not None else "topp.py (toppra failed)",
            "ratio": ours / optimum,
            "toppra_fine_fd_ratio": max(fine.velocity_ratio, fine.acceleration_ratio) if fine else None,
            "toppra_coarse_s": coarse.duration if coarse else None,
            "toppra_coarse_fd_ratio": max(coarse.velocity_ratio, coarse.acceleration_ratio) if coarse else None,
            "within_limits": bool(report["time_scaling"]["within_limits"]),
            "passes": int(timed.passes),
            "retime_cpu_s": seconds,
        })  # fmt: skip
    worst = max(rows, key=lambda r: r["ratio"])
    figures = [
        {"name": f"retimed duration / TOPP-RA optimum, worst ({worst['scenario']})", "value": round(worst["ratio"], 3),
         "unit": "x", "reference": f"goal <= {GOAL_RATIO}; toppra 0.6 on the same path, limits and plan-speed bound"},
    ] + [
        {"name": f"{r['scenario']} duration: ours", "value": round(r["ours_s"], 2), "unit": "s",
         "reference": f"TOPP-RA optimum {r['ours_s'] / r['ratio']:.2f} s ({r['reference']}; ratio {r['ratio']:.3f}); "
                     f"character {r['character_s']:.2f} s"}
        for r in rows
    ]  # fmt: skip
    return {"figures": figures, "scenarios": rows}


def _seconds(value: float | None) -> str:
    return "failed" if value is None else f"{value:.2f}"


def main(argv: list[str]) -> int:
    result = run(quick="--quick" in argv)
    print(
        f"| scenario | character [s] | ours [s] | toppra, {FINE}/frame [s] | topp.py, {FINE}/frame [s] | ours / optimum "
        f"| toppra, {COARSE}/frame [s] (its worst FD / limit) | retime CPU [s] | passes | within limits |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in result["scenarios"]:
        coarse = _seconds(r["toppra_coarse_s"])
        if r["toppra_coarse_fd_ratio"] is not None:
            coarse += f" ({r['toppra_coarse_fd_ratio']:.2f})"
        print(
            f"| {r['scenario']} | {r['character_s']:.2f} | {r['ours_s']:.2f} | {_seconds(r['toppra_s'])} "
            f"| {r['own_topp_s']:.2f} | {r['ratio']:.3f} | {coarse} "
            f"| {r['retime_cpu_s']:.2f} | {r['passes']} | {r['within_limits']} |"
        )
    return 0 if all(r["ratio"] <= GOAL_RATIO and r["within_limits"] for r in result["scenarios"]) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
