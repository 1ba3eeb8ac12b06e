"""The dense QP of one IK step, solved by daqp: min 1/2 x'Hx + g'x  s.t.  A x (=, <=) b, lower <= x <= upper.

Sizes in retargeting: n = nv (26 for the OP3), up to 15 stance equality rows and a few dozen
inequality rows of which a handful are active. daqp (Arnström, Bemporad, Axehill 2022) is a
dual active-set solver in C made for exactly these small dense problems: equalities and
simple bounds are native, and it reports infeasibility, including equalities that contradict
each other, through its exit flag. A failed solve is never returned as a solution:
``converged`` is False, ``status`` says why and ``x`` is the zero step, so the IK's staged
relaxation acts on it.
"""

from __future__ import annotations

from ctypes import c_int
from typing import NamedTuple

import daqp
import numpy as np

NO_BOUND = 1e30  # daqp's "no bound"
_INFINITY = NO_BOUND
_EQUALITY = 5  # daqp's sense flag of an equality row
_STATUS = {
    1: "optimal",
    2: "optimal",  # optimal with soft rows violated (we pass no soft rows)
    -1: "infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration limit",
    -5: "nonconvex",
    -6: "inconsistent equalities",  # daqp: overdetermined initial active set
}


class QPResult(NamedTuple):
    """x (n,) the solution (zeros unless converged); active (k,) int: indices of the rows of A with
    a non-zero multiplier (the equalities included); converged; status: "optimal", "infeasible",
    "inconsistent equalities", "iteration limit", ..."""

    x: np.ndarray
    active: np.ndarray
    converged: bool
    status: str


def solve_qp(
    H: np.ndarray,
    g: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    n_eq: int = 0,
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
) -> QPResult:
    """Solve the QP above. H (n, n) symmetric positive definite, g (n,), A (m, n), b (m,): the
    first ``n_eq`` rows are equalities ``A x = b`` (redundant but consistent rows are fine;
    contradicting ones give status "inconsistent equalities"), the others ``A x <= b``;
    ``lower``/``upper`` (n,) simple bounds on x (None: unbounded). Float64 arrays, H and A
    C-contiguous (daqp reads them as they are)."""
    n, m = g.shape[0], A.shape[0]
    k = n if lower is not None or upper is not None else 0
    missing = np.full(m - n_eq + (n if k and (lower is None or upper is None) else 0), _INFINITY)
    if k:
        b_upper = np.concatenate((missing[:n] if upper is None else upper, b))
        low = -missing[:n] if lower is None else lower
        b_lower = np.concatenate((low, b[:n_eq], -missing[: m - n_eq]))
    else:
        b_upper, b_lower = b, np.concatenate((b[:n_eq], -missing[: m - n_eq]))
    x, _, flag, info = daqp.solve(H, g, A.reshape(m, n), b_upper, b_lower, _sense(k, m, n_eq))
    if flag <= 0:
        return QPResult(
            np.zeros(n), np.zeros(0, dtype=int), False, _STATUS.get(flag, f"daqp exit flag {flag}")
        )
    return QPResult(np.asarray(x), info["lam"][k:].nonzero()[0], True, _STATUS[flag])


def solve_assembled(
    H: np.ndarray, g: np.ndarray, A: np.ndarray, b_upper: np.ndarray, b_lower: np.ndarray, n_eq: int
) -> np.ndarray | None:
    """x (n,) of the QP as daqp takes it, or None when daqp finds no solution: ``b_upper``/``b_lower``
    (n + m,) hold the n simple bounds first, then the m rows of A (m, n), whose first ``n_eq`` rows are
    equalities (equal bounds there) and the rest ``A x <= b_upper`` (``b_lower`` -NO_BOUND). The
    per-step path of the IK, which builds these arrays itself; :func:`solve_qp` is the general form."""
    x, _, flag, _ = daqp.solve(H, g, A, b_upper, b_lower, _sense(g.shape[0], A.shape[0], n_eq))
    return np.asarray(x) if flag > 0 else None


_SENSES: dict[tuple[int, int, int], np.ndarray] = {}


def _sense(k: int, m: int, n_eq: int) -> np.ndarray:
    """daqp's row types: k simple bounds, then n_eq equalities and m - n_eq inequalities (cached; daqp
    does not write to it)."""
    sense = _SENSES.get((k, m, n_eq))
    if sense is None:
        sense = np.zeros(k + m, dtype=c_int)
        sense[k : k + n_eq] = _EQUALITY
        _SENSES[(k, m, n_eq)] = sense
    return sense


def solve_soft_qp(
    H: np.ndarray,
    g: np.ndarray,
    A_hard: np.ndarray,
    b_hard: np.ndarray,
    A_soft: np.ndarray,
    b_soft: np.ndarray,
    weight: float,
    n_eq: int = 0,
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
) -> QPResult:
    """The QP with hard rows ``A_hard x <= b_hard`` (the first ``n_eq`` of them equalities),
    bounds ``lower <= x <= upper`` and soft rows ``A_soft x <= b_soft + s``, slack s >= 0
    costing ``weight^2 |s|^2 / 2``: always feasible when the hard rows are.
    Returns x (n,) and the active hard rows."""
    n, k = g.shape[0], A_soft.shape[0]
    H_z = np.zeros((n + k, n + k))
    H_z[:n, :n] = H
    H_z[n:, n:] = weight**2 * np.eye(k)
    g_z = np.concatenate([g, np.zeros(k)])
    A = np.vstack([
        np.hstack([A_hard, np.zeros((A_hard.shape[0], k))]),
        np.hstack([A_soft, -np.eye(k)]),
    ])  # fmt: skip
    b = np.concatenate([b_hard, b_soft])
    lower_z = np.concatenate([np.full(n, -_INFINITY) if lower is None else lower, np.zeros(k)])
    upper_z = np.concatenate([np.full(n, _INFINITY) if upper is None else upper, np.full(k, _INFINITY)])
    result = solve_qp(H_z, g_z, A, b, n_eq, lower_z, upper_z)
    active = result.active[result.active < A_hard.shape[0]]
    return QPResult(result.x[:n], active, result.converged, result.status)
