"""The batched candidate evaluation (``PoseBuilder.evaluate``) against a straightforward one: each candidate
solved on its own, and its centre of mass, feet and palms recomputed from its joint angles by the skeleton's
forward kinematics."""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from keyrobot.planning.balance import margin
from keyrobot.planning.planner import Planner
from keyrobot.planning.scenario import load_scenario
from keyrobot.planning.synthesize import character_skeleton

CASES = [("chair_sit", "initial"), ("box_step_up", "initial"), ("ladder_climb", "initial"),
         ("op3/chair_sit", "initial"), ("op3/ladder_climb", "initial"), ("op3/box_step_up", "goal")]  # fmt: skip
"""Seated (pelvis and feet), standing (two feet) and holding (feet and hands), on a human and on the OP3."""


def _candidates(name: str, pose: str, count: int = 7):
    """A planner, its contacts and yaw, and ``count`` random candidates (roots, leans) around the static pose."""
    scenario = load_scenario(name)
    planner = Planner(scenario, character_skeleton(scenario))
    spec = scenario.initial if pose == "initial" else scenario.goals[-1]
    contacts = planner.stance(spec)
    static = planner.static_pose(contacts, spec.facing, pose, 0)
    rng = np.random.default_rng(zlib.crc32(f"{name} {pose}".encode()))
    scale = planner.skeleton.dims.leg
    roots = static.root + rng.uniform(-0.04, 0.04, (count, 3)) * scale
    leans = static.lean + rng.uniform(-0.1, 0.4, count)
    return planner, contacts, static.yaw, roots, leans


@pytest.mark.parametrize(("name", "pose"), CASES)
def test_batched_evaluation_is_each_candidate_on_its_own(name: str, pose: str) -> None:
    planner, contacts, yaw, roots, leans = _candidates(name, pose)
    builder, support = planner.builder, tuple(contacts)
    batch = builder.evaluate(roots, yaw, leans, contacts, support)
    hull = builder.hull(contacts, support, {e: float(v[0]) for e, v in batch.lifts.items()})
    for i in range(len(roots)):
        one = builder.evaluate(roots[i : i + 1], yaw, leans[i : i + 1], contacts, support)
        np.testing.assert_allclose(batch.q[i], one.q[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.roots[i], one.roots[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.R_root[i], one.R_root[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.com[i], one.com[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.excess[i], one.excess[0], rtol=0, atol=1e-12)
        for limb, excess in batch.limb_excess.items():
            assert excess[i] == pytest.approx(one.limb_excess[limb][0], abs=1e-12)
        for eff, lift in batch.lifts.items():
            assert lift[i] == pytest.approx(one.lifts[eff][0], abs=1e-12)
        for arm, strain in batch.arm_strain.items():
            assert strain[i] == pytest.approx(one.arm_strain[arm][0], abs=1e-12)
        # the margin is that of the batch's polygon (the first candidate's heel lifts)
        assert batch.margin[i] == pytest.approx(float(margin(hull, one.com[:1, :2])[0]), abs=1e-12)


@pytest.mark.parametrize(("name", "pose"), CASES)
def test_evaluation_agrees_with_forward_kinematics(name: str, pose: str) -> None:
    """The centre of mass of the skeleton's FK of each candidate's joint angles, and its planted feet and held
    palms on their contacts. A robot's toes, which it lacks, report 0 but weigh in at the heel lift's angle
    (the foot's sole stays flat on its contact while the heel rises about the ball)."""
    planner, contacts, yaw, roots, leans = _candidates(name, pose)
    sk, builder = planner.skeleton, planner.builder
    ev = builder.evaluate(roots, yaw, leans, contacts, tuple(contacts))
    q = ev.q.copy()
    for eff, lift in ev.lifts.items():
        toe = sk.joint_index(f"{eff[0]}_toe")
        assert np.all(q[:, toe] == (0.0 if sk.fixed[toe] else -lift))
        q[:, toe] = -lift
    tf = sk.forward_kinematics(q, ev.roots, ev.R_root)
    np.testing.assert_allclose(sk.center_of_mass(q, ev.roots, ev.R_root, transforms=tf), ev.com, rtol=0, atol=1e-9)
    points = sk.effector_frames(q, ev.roots, ev.R_root, transforms=tf)
    reached = ev.excess <= 1e-9
    assert reached.any()
    for eff, c in contacts.items():
        if c.kind == "foot":
            ball = points[f"{eff[0]}_toe"].position  # the ball of the foot, planted on its contact
            np.testing.assert_allclose(ball[reached], np.tile(c.ball, (reached.sum(), 1)), rtol=0, atol=1e-9)
        elif c.kind == "hand":
            palm = points[eff].position
            np.testing.assert_allclose(palm[reached], np.tile(c.point, (reached.sum(), 1)), rtol=0, atol=1e-9)
