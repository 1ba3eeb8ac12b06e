"""Time-optimal retiming (`timescale.py`, `topp.py`): limits on the resampled frames, never faster
than the plan, local slow-downs only, and the same optimum as toppra (when installed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from keyrobot.retarget.timescale import configuration_path, finite_differences, path_grid, time_scale
from keyrobot.retarget.topp import time_optimal_profile
from tests.scripts import load_script

FPS = 100.0
V, A = 3.37, 20.0  # the OP3's limits [rad/s], [rad/s^2]
BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_retime.py"


def _configurations(joints: np.ndarray) -> np.ndarray:
    """Floating-base configurations (T, 7 + J): the base at rest, identity orientation."""
    q = np.zeros((joints.shape[0], 7 + joints.shape[1]))
    q[:, 3] = 1.0
    q[:, 7:] = joints
    return q


def _smooth_path(seed: int, frames: int = 201, joints: int = 4) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    times = np.arange(frames) / FPS
    phase = times / times[-1]
    q = sum(rng.normal(size=joints) * np.sin((k + 1) * np.pi * phase[:, None]) for k in range(3))
    return times, _configurations(0.5 * q)


def _triangle_path(frames: int = 161) -> tuple[np.ndarray, np.ndarray]:
    """What the IK produces when a joint chases its target at the velocity limit: straight runs at
    3.37 rad/s that reverse within one frame (a corner), and a second joint moving smoothly."""
    times = np.arange(frames) / FPS
    up = np.minimum(np.arange(frames), 2 * 60 - np.arange(frames))  # reverses at frame 60
    corner = 0.0337 * np.maximum(up, -30)
    smooth = 0.3 * (1 - np.cos(np.pi * times / times[-1]))
    return times, _configurations(np.stack([corner, smooth], axis=1))


@pytest.fixture(scope="module")
def bench():
    return load_script(BENCH, "bench_retime")


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_solver_matches_toppra_on_the_same_grid(seed: int, bench) -> None:
    pytest.importorskip("toppra")
    times, q = _smooth_path(seed)
    columns = np.arange(7, q.shape[1])
    path = configuration_path(times, q, slice(3, 7))
    grid = path_grid(times, 2)
    G, J = len(grid), len(columns)
    ours = time_optimal_profile(
        grid,
        path(grid, 1)[:, columns],
        path(grid, 2)[:, columns],
        np.full((G, J), V),
        np.full((G, J), A),
        np.ones(G),
    )
    reference = bench.toppra_reference(times, q, columns, np.full(J, V), np.full(J, A), FPS, per_frame=2)
    assert ours.t[-1] == pytest.approx(reference.duration, rel=1e-6)


def test_duration_within_1_1x_of_toppra_on_a_path_with_corners(bench) -> None:
    pytest.importorskip("toppra")
    times, q = _triangle_path()
    columns = np.array([7, 8])
    out = time_scale(times, q, columns, np.full(2, V), np.full(2, A), FPS)
    reference = bench.toppra_reference(times, q, columns, np.full(2, V), np.full(2, A), FPS, per_frame=16)
    assert out.within_limits
    assert out.warp[-1] <= 1.1 * reference.duration


def test_resampled_frames_stay_inside_the_limits_and_the_samples() -> None:
    times, q = _triangle_path()
    columns = np.array([7, 8])
    out = time_scale(times, q, columns, np.full(2, V), np.full(2, A), FPS)
    velocity, acceleration = finite_differences(out.times, out.qpos[:, columns])
    assert out.within_limits
    assert np.abs(velocity).max() <= V and np.abs(acceleration).max() <= A
    # the corner needs slowing: at the plan's timing it reverses 3.37 rad/s within a frame (674 rad/s^2)
    _, plan_acceleration = finite_differences(times, q[:, columns])
    assert np.abs(plan_acceleration).max() > 10 * A and out.factor > 1.0
    # PCHIP never overshoots the samples, so joint limits met by the IK still hold
    assert out.qpos[:, 7].max() <= q[:, 7].max() + 1e-12 and out.qpos[:, 7].min() >= q[:, 7].min() - 1e-12


def test_never_faster_than_the_plan() -> None:
    times, q = _smooth_path(3)
    q[:, 7:] *= 0.05  # far inside the limits: the plan's own speed binds
    out = time_scale(times, q, np.arange(7, q.shape[1]), np.full(4, V), np.full(4, A), FPS)
    plan = times - times[0]
    assert np.all(out.warp >= plan - 1e-12)  # every original frame is reached no earlier than planned
    assert out.warp[-1] <= 1.05 * plan[-1]  # and not much later: only the start from and stop at rest


def test_a_local_limit_slows_only_its_own_stretch() -> None:
    times, q = _smooth_path(4, frames=301)
    columns = np.arange(7, q.shape[1])
    free = time_scale(times, q, columns, np.full(4, V), np.full(4, A), FPS)
    tight = np.full((len(times), 4), A)
    tight[100:150] = 0.5  # frames 100-149 only
    slowed = time_scale(times, q, columns, np.full(4, V), tight, FPS)
    assert slowed.within_limits
    window = slice(100, 150)
    _, acceleration = finite_differences(slowed.times, slowed.qpos[:, columns])
    inside = (slowed.source_before[1:-1] >= 100) & (slowed.source_after[1:-1] <= 149)
    assert np.abs(acceleration[inside]).max() <= 0.5
    assert np.ptp(slowed.warp[window]) > 1.5 * np.ptp(free.warp[window])  # slower there ...
    # ... and at the same pace as without the local limit well away from it (a few frames of
    # braking into and accelerating out of the stretch aside)
    for far in (slice(0, 60), slice(220, 301)):
        assert np.diff(slowed.warp[far]) == pytest.approx(np.diff(free.warp[far]), rel=0.02, abs=1e-4)


def test_path_speed_bound_holds() -> None:
    times, q = _smooth_path(5)
    q[:, 7:] *= 0.05
    speed = np.ones(len(times))
    speed[50:100] = 0.25
    out = time_scale(times, q, np.arange(7, q.shape[1]), np.full(4, V), np.full(4, A), FPS, path_speed=speed)
    assert np.all(np.diff(out.warp[50:100]) >= np.diff(times[50:100]) / 0.25 - 1e-9)


def test_every_column_follows_the_same_timing() -> None:
    times, q = _triangle_path()
    q[:, 0] = q[:, 7]  # the base x rides the cornering joint exactly
    out = time_scale(times, q, np.array([7, 8]), np.full(2, V), np.full(2, A), FPS)
    np.testing.assert_array_equal(out.qpos[:, 0], out.qpos[:, 7])
    np.testing.assert_allclose(np.linalg.norm(out.qpos[:, 3:7], axis=1), 1.0)
    # the original frames' new times are where the resampled frames sit on the path
    frame = np.interp(out.times, out.warp, np.arange(len(times)))
    assert np.all(out.source_before <= np.ceil(frame)) and np.all(out.source_after >= np.floor(frame))


def test_no_limits_keep_the_plan_timing() -> None:
    times, q = _triangle_path()
    out = time_scale(times, q, np.array([7, 8]), np.full(2, np.inf), np.full(2, np.inf), FPS)
    assert out.factor == 1.0
    np.testing.assert_allclose(out.qpos, q, atol=1e-12)


def test_a_re_timing_from_the_previous_grid_holds_the_tighter_limits_in_fewer_passes() -> None:
    """``start``: a re-timing under tighter limits (as the CoM check asks) begins where the first timing's
    passes left the grid and aims; it must hold the new limits as a cold start does, at about its duration."""
    times, q = _triangle_path()
    q[:, 7:] *= 3.0  # corners that take the first timing a few passes of refinement
    columns = np.array([7, 8])
    first = time_scale(times, q, columns, np.full(2, V), np.full(2, A), FPS)
    tight = np.full((len(times), 2), A)
    tight[40:80, 1] = 2.0  # the smooth joint, around the corner
    cold = time_scale(times, q, columns, np.full(2, V), tight, FPS)
    warm = time_scale(times, q, columns, np.full(2, V), tight, FPS, start=first.grid)
    assert first.passes > 1 and warm.within_limits and cold.within_limits
    velocity, acceleration = finite_differences(warm.times, warm.qpos[:, columns])
    assert np.abs(velocity).max() <= V and np.abs(acceleration).max() <= A
    inside = (warm.source_before[1:-1] >= 40) & (warm.source_after[1:-1] <= 79)
    assert np.abs(acceleration[inside, 1]).max() <= 2.0
    assert warm.passes < cold.passes
    assert warm.warp[-1] == pytest.approx(cold.warp[-1], rel=0.02)
