"""The first frame's long solve: the adapted step length reaches the plain Gauss-Newton fixed point in
fewer steps."""

from __future__ import annotations

import numpy as np
import pytest

import keyrobot.retarget.ik as ik
from keyrobot.planning.scenario import load_scenario
from keyrobot.planning.synthesize import synthesize
from keyrobot.retarget import retarget


def test_step_scale_undoes_a_steady_overshoot_and_a_steady_shortfall() -> None:
    previous = np.array([1.0, -2.0, 0.5])
    # each Gauss-Newton step 1.82 times the one that lands (steps alternate: ratio 1 - 1.82)
    assert ik.step_scale((1 - 1.82) * previous, previous, 1.0) == pytest.approx(1 / 1.82)
    # each step half the one that lands (an active margin row): ratio 0.5, the next step doubled
    assert ik.step_scale(0.5 * previous, previous, 1.0) == pytest.approx(2.0)
    # after a scaled step the ratio is 1 - c * scale: the same c is found
    assert ik.step_scale((1 - 1.82 * 0.6) * previous, previous, 0.6) == pytest.approx(1 / 1.82)
    # no steady factor (a step reversing in full, or none at all): unscaled
    assert ik.step_scale(-previous, previous, 1.0) == 1.0
    assert ik.step_scale(np.zeros(3), np.zeros(3), 1.0) == 1.0


def test_the_first_frame_converges_to_the_plain_fixed_point_in_fewer_steps(op3, monkeypatch) -> None:
    calls = []
    solve = ik.FrameSolver.solve

    def recording(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        if not calls:
            calls.append((self, args, dict(kwargs)))
        return solve(self, *args, **kwargs)

    monkeypatch.setattr(ik.FrameSolver, "solve", recording)
    retarget(synthesize(load_scenario("op3/chair_sit"), fps=100.0).motion, op3)
    solver, args, kwargs = calls[0]
    assert kwargs["adapt_step"] and args[6] == 60  # the first frame: 60 steps, adapted
    qpos = args[0].copy()

    def run(iterations: int, adapt: bool) -> tuple[np.ndarray, int]:
        used = solver.iterations_used
        q = solve(solver, qpos, *args[1:6], iterations, *args[7:], **{**kwargs, "adapt_step": adapt})
        return q, solver.iterations_used - used

    plain, plain_steps = run(400, False)
    adapted, adapted_steps = run(60, True)
    assert plain_steps < 400  # converged
    assert adapted_steps * 2 < plain_steps, (adapted_steps, plain_steps)
    np.testing.assert_allclose(adapted, plain, atol=2e-5)
