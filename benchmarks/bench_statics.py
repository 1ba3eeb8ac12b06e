"""Cost of the equilibrium test on the OP3: actuation terms (mj_rne, one mj_jac per contact point) and
the daqp QP, per frame.

Poses: standing on both soles (8 corner points, 32 edge coefficients, 20 torque rows) and seated
(soles, seat strip and both hands pushing: 14 points, 56 coefficients). Two ways: one test at a time
(``solve_equilibrium``, as a planner calls it) and a batch of frames sharing the contact layout
(``solve_batch``, as the retarget calls it on every output frame: the assembly is vectorised over the
frames, only the QP runs per frame). Beside them the bare ``daqp.solve`` of one such QP, so the ratio
stays meaningful on a loaded machine. CPU time (``time.process_time``), best of ``repeats``.
Budget: well under 0.2 ms per frame.

Usage: ``python benchmarks/bench_statics.py [--quick]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import daqp
import mujoco
import numpy as np

from keyrobot.robot_config import load_robot_config
from keyrobot.statics import (
    actuation_terms,
    gravity_torques,
    point_contact,
    point_jacobians,
    rectangle_contact,
    solve_batch,
    solve_equilibrium,
    support_region,
)

BUDGET_US = 200.0
UP = np.array([0.0, 0.0, 1.0])


def _setup() -> tuple:
    config = load_robot_config("op3")
    model = mujoco.MjModel.from_xml_path(str(config.mjcf_path))
    data = mujoco.MjData(model)
    data.qpos[:] = model.key_qpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "stand")]
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    names = config.joint_names
    dofs = model.jnt_dofadr[[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]]
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, config.base_body)
    return config, model, data, dofs, base


def _contacts(model: mujoco.MjModel, data: mujoco.MjData, seated: bool) -> list:
    def site(name: str) -> int:
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)

    out = []
    for n in ("l_sole", "r_sole"):
        R = data.site_xmat[site(n)].reshape(3, 3)
        body = int(model.site_bodyid[site(n)])
        out.append(rectangle_contact(n, data.site_xpos[site(n)], R, (0.0635, 0.039), UP, 0.8, body))
    if seated:
        s = site("seat")
        out.append(rectangle_contact("pelvis", data.site_xpos[s], np.eye(3), (0.006, 0.05), UP, 0.72, int(model.site_bodyid[s])))
        for n in ("l_hand", "r_hand"):
            body = int(model.site_bodyid[site(n)])
            out.append(point_contact(n, data.site_xpos[site(n)], [-0.5, 0.0, 0.86], 0.72, body))
    return out


def _best_us(fn: Callable[[], object], n: int, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        start = time.process_time()
        for _ in range(n):
            fn()
        best = min(best, (time.process_time() - start) / n)
    return 1e6 * best


def run(quick: bool = False) -> dict[str, Any]:
    """Per-frame cost [us] of the test, single and batched, standing and seated, and the bare QP."""
    config, model, data, dofs, base = _setup()
    mass, com = float(model.body_subtreemass[base]), data.subtree_com[base].copy()
    n, repeats, frames = (100, 3, 50) if quick else (500, 5, 200)
    stall = np.full(len(dofs), 4.1)
    names = config.joint_names
    figures = []
    for label, seated in (("standing", False), ("seated, hands pushing", True)):
        contacts = _contacts(model, data, seated)

        def single(contacts: list = contacts) -> None:
            actuation = actuation_terms(model, data, contacts, dofs, stall, 0.6, names)
            solve_equilibrium(contacts, mass, com, actuation)

        points = np.vstack([c.points for c in contacts])
        bodies = np.concatenate([np.full(len(c.points), c.body) for c in contacts])

        def batch(contacts: list = contacts, points: np.ndarray = points, bodies: np.ndarray = bodies) -> None:
            g = np.empty((frames, len(dofs)))
            jac = np.empty((frames, len(points), 3, len(dofs)))
            for t in range(frames):  # per frame: the MuJoCo terms (kinematics are the caller's)
                g[t] = gravity_torques(model, data, dofs)
                jac[t] = point_jacobians(model, data, points, bodies, dofs)
            P = np.broadcast_to(points, (frames, *points.shape))
            solve_batch(contacts, P, mass, np.tile(com, (frames, 1)), g, jac, 0.6 * stall, stall, names)

        G = 4 * len(points)
        actuation = actuation_terms(model, data, contacts, dofs, stall, 0.6, names)
        result = solve_equilibrium(contacts, mass, com, actuation)
        figures.append({"name": f"one test with torques, {label}", "value": round(_best_us(single, n, repeats), 1),
                        "unit": "us", "reference": BUDGET_US, "feasible": result.feasible})  # fmt: skip
        per_frame = _best_us(batch, max(1, n // frames), repeats) / frames
        figures.append({"name": f"batched, per frame, {label}", "value": round(per_frame, 1), "unit": "us",
                        "reference": BUDGET_US})  # fmt: skip
        H = np.eye(G)
        A = np.ascontiguousarray(np.vstack([np.ones((1, G)), np.zeros((5 + len(dofs), G))]))
        upper = np.concatenate([np.full(G, 1e30), [1.0], np.zeros(5), np.ones(len(dofs))])
        lower = np.concatenate([np.zeros(G), [1.0], np.zeros(5), -np.ones(len(dofs))])
        sense = np.concatenate([np.zeros(G, np.int32), np.full(6, 5, np.int32), np.zeros(len(dofs), np.int32)])
        bare = _best_us(lambda H=H, A=A, u=upper, lo=lower, s=sense: daqp.solve(H, np.zeros(len(H)), A, u, lo, s), n, repeats)
        figures.append({"name": f"bare daqp.solve of a QP that size, {label}", "value": round(bare, 1), "unit": "us",
                        "reference": None})  # fmt: skip
    contacts = _contacts(model, data, True)
    start = time.process_time()
    region = support_region(contacts)
    figures.append({"name": "support region, seated with hands (Bretl-Lall)",
                    "value": round(1e3 * (time.process_time() - start), 2), "unit": "ms", "reference": None,
                    "lps": region.lps if region else 0})  # fmt: skip
    return {"suite": "statics", "figures": figures}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    for row in run(parser.parse_args().quick)["figures"]:
        print(f"{row['name']:<52} {row['value']:>9} {row['unit']}")
