"""The IK's QP (daqp underneath): failures are reported, results agree with scipy on IK-sized problems."""

from __future__ import annotations

import numpy as np
import pytest

from keyrobot.retarget.config import load_retarget_config
from keyrobot.retarget.ik import FrameSolver
from keyrobot.retarget.kinematics import RobotKinematics
from keyrobot.retarget.qp import NO_BOUND, solve_assembled, solve_qp, solve_soft_qp
from keyrobot.robot_config import RobotConfig


def test_inconsistent_equalities_are_reported_not_averaged() -> None:
    H, g = np.eye(2), np.zeros(2)
    A = np.array([[1.0, 0.0], [1.0, 0.0]])
    result = solve_qp(H, g, A, np.array([1.0, 2.0]), n_eq=2)  # x0 = 1 and x0 = 2
    assert not result.converged
    assert result.status == "inconsistent equalities"
    assert np.array_equal(result.x, np.zeros(2))  # the zero step, never the least-squares 1.5


def test_redundant_consistent_equalities_are_solved() -> None:
    H, g = np.eye(2), np.array([0.0, -3.0])
    A = np.array([[1.0, 0.0], [2.0, 0.0], [0.0, 1.0]])
    result = solve_qp(H, g, A, np.array([1.0, 2.0, 5.0]), n_eq=2)  # x1 <= 5 inactive
    assert result.converged and result.status == "optimal"
    assert result.x == pytest.approx([1.0, 3.0], abs=1e-9)


def test_infeasible_inequalities_are_reported_and_soft_qp_relaxes_them() -> None:
    H, g = np.eye(2), np.zeros(2)
    A = np.array([[1.0, 0.0], [-1.0, 0.0]])
    b = np.array([-1.0, -1.0])  # x0 <= -1 and x0 >= 1
    result = solve_qp(H, g, A, b)
    assert not result.converged and result.status == "infeasible"
    soft = solve_soft_qp(H, g, np.zeros((0, 2)), np.zeros(0), A, b, 100.0)
    assert soft.converged and abs(soft.x[0]) < 1e-6  # the compromise between the two


def test_bounds_that_contradict_a_row_are_infeasible() -> None:
    H, g = np.eye(2), np.zeros(2)
    result = solve_qp(H, g, np.array([[1.0, 1.0]]), np.array([-1.0]), 0, np.zeros(2), np.ones(2))
    assert not result.converged and result.status == "infeasible"


def _ik_sized_problem(seed: int) -> tuple[np.ndarray, ...]:
    """Like one IK step: n = 26, 15 equality rows (two soles' poses, a seat point), 40 inequality
    rows and bounds; strictly convex (H = J'J + damping) and feasible by construction (x0)."""
    rng = np.random.default_rng(seed)
    n, n_eq, m = 26, 15, 40
    J = rng.normal(size=(30, n)) * rng.uniform(0.3, 3.0, size=(30, 1))
    H, g = J.T @ J + 1e-3 * np.eye(n), rng.normal(size=n)
    x0 = rng.uniform(-0.05, 0.05, size=n)
    A_eq = rng.normal(size=(n_eq, n))
    A = rng.normal(size=(m, n))
    b = A @ x0 + rng.uniform(0.0, 0.02, size=m)
    lower, upper = x0 - rng.uniform(0.0, 0.1, size=n), x0 + rng.uniform(0.0, 0.1, size=n)
    return H, g, A_eq, A_eq @ x0, A, b, lower, upper, x0


@pytest.mark.parametrize("seed", range(8))
def test_ik_sized_qp_agrees_with_quadprog(seed: int) -> None:
    """Our solver (daqp under the staging) against a second, independent one: quadprog's dual
    active-set method (Goldfarb-Idnani). SLSQP was the reference once; it fails outright on some
    of these problems ('positive directional derivative'), which is the reference's fault, not ours."""
    import quadprog

    H, g, A_eq, b_eq, A, b, lower, upper, _feasible = _ik_sized_problem(seed)
    result = solve_qp(H, g, np.vstack([A_eq, A]), np.concatenate([b_eq, b]), A_eq.shape[0], lower, upper)
    assert result.converged and result.status == "optimal"
    x = result.x
    assert np.abs(A_eq @ x - b_eq).max() < 1e-9
    assert (A @ x - b).max() < 1e-6 and (x - upper).max() < 1e-6 and (lower - x).max() < 1e-6
    n = H.shape[0]
    # quadprog: min 1/2 x'Gx - a'x  s.t.  C'x >= b, the first meq rows equalities
    C = np.vstack([A_eq, -A, np.eye(n), -np.eye(n)]).T
    rhs = np.concatenate([b_eq, -b, lower, -upper])
    reference, reference_cost = quadprog.solve_qp(H, -g, C, rhs, A_eq.shape[0])[:2]
    assert np.abs(x - reference).max() < 1e-6
    assert 0.5 * x @ H @ x + g @ x <= reference_cost + 1e-9  # at least as good as the reference


def test_soft_qp_keeps_the_hard_rows_and_pays_for_the_slack() -> None:
    H, g = np.eye(3), np.array([-1.0, 0.0, 0.0])  # pulls x0 towards 1
    A_hard, b_hard = np.array([[0.0, 1.0, 0.0]]), np.array([0.5])  # equality x1 = 0.5
    A_soft, b_soft = np.array([[1.0, 0.0, 0.0]]), np.array([0.0])  # x0 <= 0, softly
    lower, upper = -np.ones(3), np.ones(3)
    result = solve_soft_qp(H, g, A_hard, b_hard, A_soft, b_soft, 10.0, 1, lower, upper)
    assert result.converged
    assert result.x[1] == pytest.approx(0.5, abs=1e-12)
    # x0 minimises (x0 - 1)^2 / 2 + 100 x0^2 / 2: x0 = 1 / 101
    assert result.x[0] == pytest.approx(1.0 / 101.0, abs=1e-9)


def test_ik_falls_back_when_the_stance_equalities_contradict(op3: RobotConfig) -> None:
    config = load_retarget_config(op3)
    solver = FrameSolver(RobotKinematics(op3, config, config.collision_activation), config)
    nv = solver.kin.nv
    H, g = np.eye(nv), np.zeros(nv)
    row = np.zeros((1, nv))
    row[0, 6] = 1.0
    equality = (np.vstack([row, row]), np.array([0.01, 0.02]))  # dq6 = 0.01 and dq6 = 0.02
    bounds = (np.full(nv, 0.1), np.full(nv, -0.1))
    result, _, _ = solver._staged_qp(H, g, {}, bounds, bounds, equality)
    assert solver.qp_fallbacks == 1  # reported, not solved silently
    assert result.converged and np.all(np.isfinite(result.x))


def test_after_a_step_that_let_its_stances_go_the_next_one_goes_to_the_last_resort_at_once(
    op3: RobotConfig, monkeypatch
) -> None:
    """Stances that cannot be held inside the bounds make every stage fail; after one such step the next
    checks that alone (one QP) and, when it holds, takes the same last-resort step as the full staged path."""
    import keyrobot.retarget.ik as ik

    config = load_retarget_config(op3)
    solver = FrameSolver(RobotKinematics(op3, config, config.collision_activation), config)
    nv = solver.kin.nv
    rng = np.random.default_rng(1)
    M = rng.normal(size=(nv, nv))
    H, g = M @ M.T + np.eye(nv), rng.normal(size=nv)
    row = np.zeros((1, nv))
    row[0, 8] = 1.0
    equality = (row, np.array([0.3]))  # dq8 = 0.3, past the bound of 0.1
    groups = {"balance": (rng.normal(size=(3, nv)), np.full(3, 0.01)), "box": (rng.normal(size=(2, nv)), np.ones(2))}
    bounds, plain = (np.full(nv, 0.05), np.full(nv, -0.05)), (np.full(nv, 0.1), np.full(nv, -0.1))
    calls = []
    for name in ("solve_qp", "solve_soft_qp"):
        original = getattr(ik, name)
        monkeypatch.setattr(ik, name, lambda *a, _f=original, _n=name, **k: calls.append(_n) or _f(*a, **k))
    full, _, _ = solver._staged_qp(H, g, groups, bounds, plain, equality)
    full_calls, calls[:] = len(calls), []
    assert solver.qp_fallbacks == 1 and solver._stances_dropped
    again, _, _ = solver._staged_qp(H, g, groups, bounds, plain, equality)
    assert solver.qp_fallbacks == 2  # still counted as a fallback
    assert calls == ["solve_qp", "solve_soft_qp"] and full_calls >= 5
    np.testing.assert_array_equal(again.x, full.x)
    feasible = (row, np.array([0.02]))  # a stance that holds: the staged path as usual
    result, _, _ = solver._staged_qp(H, g, groups, bounds, plain, feasible)
    assert not solver._stances_dropped and abs(result.x[8] - 0.02) < 1e-9


@pytest.mark.parametrize("seed", range(4))
def test_the_ik_step_path_solves_the_same_qp_as_solve_qp(seed: int) -> None:
    """solve_assembled (the IK's per-step call, bounds and rows already stacked) gives solve_qp's x."""
    H, g, A_eq, b_eq, A, b, lower, upper, _ = _ik_sized_problem(seed)
    rows = np.vstack([A_eq, A])
    b_upper = np.concatenate([upper, b_eq, b])
    b_lower = np.concatenate([lower, b_eq, np.full(A.shape[0], -NO_BOUND)])
    x = solve_assembled(H, g, rows, b_upper, b_lower, A_eq.shape[0])
    assert x is not None
    reference = solve_qp(H, g, rows, np.concatenate([b_eq, b]), A_eq.shape[0], lower, upper)
    assert np.array_equal(x, reference.x)


def test_the_ik_step_path_reports_contradicting_equalities_as_no_step() -> None:
    A = np.array([[1.0, 0.0], [1.0, 0.0]])
    bounds = np.full(2, 10.0)
    b = np.array([1.0, 2.0])  # x0 = 1 and x0 = 2
    x = solve_assembled(np.eye(2), np.zeros(2), A, np.concatenate([bounds, b]), np.concatenate([-bounds, b]), 2)
    assert x is None
