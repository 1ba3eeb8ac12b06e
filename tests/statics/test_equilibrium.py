"""The equilibrium test: push-only contacts, friction, moments about the CoM, joint torques."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from keyrobot.robot_config import load_robot_config
from keyrobot.statics import (
    actuation_terms,
    effective_friction,
    point_contact,
    pyramid_edges,
    rectangle_contact,
    solve_batch,
    solve_equilibrium,
)

UP = np.array([0.0, 0.0, 1.0])
MASS = 3.0
WEIGHT = MASS * 9.81


def feet(mu: float = 0.8) -> list:
    eye = np.eye(3)
    return [
        rectangle_contact("l_foot", [0.0, 0.05, 0.0], eye, (0.0635, 0.039), UP, mu),
        rectangle_contact("r_foot", [0.0, -0.05, 0.0], eye, (0.0635, 0.039), UP, mu),
    ]


def test_pyramid_edges_lie_on_the_cone_and_push() -> None:
    normal = np.array([0.3, -0.2, 0.9])
    normal /= np.linalg.norm(normal)
    edges = pyramid_edges(normal, 0.7)
    fn = edges @ normal
    ft = np.linalg.norm(edges - fn[:, None] * normal, axis=1)
    assert np.all(fn > 0)
    assert np.allclose(ft / fn, 0.7)


def test_two_points_share_the_weight_by_the_com() -> None:
    points = [point_contact("l", [0.0, 0.05, 0.0], UP, 0.8), point_contact("r", [0.0, -0.05, 0.0], UP, 0.8)]
    result = solve_equilibrium(points, MASS, np.array([0.0, 0.02, 0.25]))
    assert result.feasible
    assert result.forces.sum(axis=0) == pytest.approx([0.0, 0.0, WEIGHT], abs=1e-6)
    # moments about the CoM cancel: the left point (y = 0.05) carries (0.02 + 0.05) / 0.1 of the weight
    assert result.forces[0, 2] / WEIGHT == pytest.approx(0.7, abs=1e-4)
    assert result.margin == pytest.approx(1.0)  # vertical forces: no friction used


def test_feet_forces_balance_gravity() -> None:
    result = solve_equilibrium(feet(), MASS, np.array([0.01, 0.02, 0.25]))
    assert result.feasible
    assert result.forces.sum(axis=0) == pytest.approx([0.0, 0.0, WEIGHT], abs=1e-6)
    assert result.forces[0, 2] > result.forces[1, 2]  # the CoM is on the left


def test_com_beyond_the_feet_cannot_be_held() -> None:
    result = solve_equilibrium(feet(), MASS, np.array([0.08, 0.0, 0.25]))
    assert not result.feasible and result.limiting == "support" and result.margin == -1.0


def test_hands_only_push() -> None:
    com = np.array([0.10, 0.0, 0.25])  # ahead of the toes (0.0635)
    wall_ahead = point_contact("r_hand", [0.2, 0.0, 0.3], [-1.0, 0.0, 0.0], 0.5)  # pushes the robot back
    assert solve_equilibrium([*feet(), wall_ahead], MASS, com).feasible
    wall_behind = point_contact("r_hand", [-0.2, 0.0, 0.3], [1.0, 0.0, 0.0], 0.5)  # would have to pull
    assert not solve_equilibrium([*feet(), wall_behind], MASS, com).feasible
    ceiling = point_contact("r_hand", [0.1, 0.0, 0.4], [0.0, 0.0, -1.0], 0.5)  # would have to hang on it
    assert not solve_equilibrium([ceiling], MASS, np.array([0.1, 0.0, 0.2])).feasible


@pytest.mark.parametrize(("slope_deg", "held"), [(20.0, True), (38.0, False)])
def test_a_foot_on_a_slope_holds_within_the_friction(slope_deg: float, held: bool) -> None:
    mu = effective_friction(0.9, 0.6, 0.2)  # 0.72: the cone is atan(0.72) = 35.8 deg
    a = np.radians(slope_deg)
    R = np.array([[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]])
    sole = rectangle_contact("l_foot", [0.0, 0.0, 0.0], R, (0.0635, 0.039), R[:, 2], mu)
    result = solve_equilibrium([sole], MASS, np.array([0.0, 0.0, 0.0]) + 0.2 * UP)
    assert result.feasible is held
    if held:
        assert 0.0 < result.margin < 1.0 and result.limiting == "l_foot"
        assert result.friction_usage == pytest.approx(np.tan(a) / mu, rel=0.02)


def test_effective_friction_takes_the_larger_coefficient_and_the_margin() -> None:
    assert effective_friction(1.0, 0.8, 0.2) == pytest.approx(0.8)
    assert effective_friction(0.5, 0.9, 0.0) == pytest.approx(0.9)


@pytest.fixture(scope="module")
def op3_stand():
    config = load_robot_config("op3")
    model = mujoco.MjModel.from_xml_path(str(config.mjcf_path))
    data = mujoco.MjData(model)
    data.qpos[:] = model.key_qpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "stand")]
    # lean the arms forward so the shoulders carry torque
    for name, value in (("l_sho_pitch", -0.6), ("r_sho_pitch", -0.6)):
        data.qpos[model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)]] = value
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in config.joint_names]
    dofs = model.jnt_dofadr[ids]
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, config.base_body)
    return config, model, data, dofs, base


def _sole_points(model, data) -> list:
    """A toe and a heel point contact under each sole (so each contact's force is its point's force)."""
    out = []
    for site in ("l_sole", "r_sole"):
        s = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
        x_axis = data.site_xmat[s].reshape(3, 3)[:, 0]
        for end, offset in (("toe", 0.05), ("heel", -0.05)):
            point = data.site_xpos[s] + offset * x_axis
            out.append(point_contact(f"{site}_{end}", point, UP, 0.8, int(model.site_bodyid[s])))
    return out


def test_joint_torques_are_gravity_minus_the_contact_forces(op3_stand) -> None:
    config, model, data, dofs, base = op3_stand
    contacts = _sole_points(model, data)
    mass = float(model.body_subtreemass[base])
    actuation = actuation_terms(model, data, contacts, dofs, np.full(20, 4.1), 1.0, config.joint_names)
    result = solve_equilibrium(contacts, mass, data.subtree_com[base], actuation)
    assert result.feasible
    # independently: inverse dynamics at rest minus the contact forces applied as external forces
    rest = mujoco.MjData(model)
    rest.qpos[:] = data.qpos
    model_free = mujoco.MjModel.from_xml_path(str(config.mjcf_path))
    model_free.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    mujoco.mj_inverse(model_free, rest)
    external = np.zeros(model.nv)
    for contact, force in zip(contacts, result.forces, strict=True):
        mujoco.mj_applyFT(model, rest, force, np.zeros(3), contact.points[0], contact.body, external)
    needed = rest.qfrc_inverse - external
    assert np.abs(needed[:6]).max() < 1e-6 * mass * 9.81  # the base needs no force: equilibrium
    assert result.torques == pytest.approx(needed[dofs], abs=1e-6)
    j = int(np.argmax(np.abs(result.torques)))
    assert result.worst_joint == config.joint_names[j]
    assert result.torque_fraction == pytest.approx(abs(result.torques[j]) / 4.1)


def test_a_low_holding_limit_fails_on_the_named_joint(op3_stand) -> None:
    config, model, data, dofs, base = op3_stand
    contacts = _sole_points(model, data)
    mass = float(model.body_subtreemass[base])
    held = actuation_terms(model, data, contacts, dofs, np.full(20, 4.1), 1.0, config.joint_names)
    need = solve_equilibrium(contacts, mass, data.subtree_com[base], held).torque_fraction
    weak = actuation_terms(model, data, contacts, dofs, np.full(20, 4.1), 0.5 * need, config.joint_names)
    result = solve_equilibrium(contacts, mass, data.subtree_com[base], weak)
    assert not result.feasible
    assert result.margin < 0 and result.limiting in config.joint_names
    assert result.torque_fraction > 0.5 * need


def test_a_batch_equals_the_frames_one_by_one(op3_stand) -> None:
    config, model, data, dofs, base = op3_stand
    contacts = _sole_points(model, data)
    mass = float(model.body_subtreemass[base])
    actuation = actuation_terms(model, data, contacts, dofs, np.full(20, 4.1), 0.6, config.joint_names)
    coms = data.subtree_com[base] + np.array([[0.0, 0.0, 0.0], [0.01, 0.005, 0.0], [0.3, 0.0, 0.0]])
    points = np.broadcast_to(np.vstack([c.points for c in contacts]), (3, len(contacts), 3))
    batch = solve_batch(
        contacts, points, mass, coms, np.tile(actuation.gravity, (3, 1)),
        np.broadcast_to(actuation.jacobians, (3, *actuation.jacobians.shape)), actuation.limit,
        actuation.stall, config.joint_names,
    )  # fmt: skip
    assert list(batch.feasible) == [True, True, False]
    for t in range(3):
        one = solve_equilibrium(contacts, mass, coms[t], actuation)
        assert batch.frame(t).feasible == one.feasible and batch.limiting[t] == one.limiting
        assert batch.forces[t] == pytest.approx(one.forces, abs=1e-6)
        assert batch.margin[t] == pytest.approx(one.margin, abs=1e-9)


def test_a_sole_across_a_rung_holds_only_a_com_over_the_line() -> None:
    from keyrobot.statics import line_contact

    rung = [line_contact("l_foot", [0.0, -0.04, 0.2], [0.0, 0.04, 0.2], UP, 0.8)]
    assert solve_equilibrium(rung, MASS, np.array([0.0, 0.01, 0.5])).feasible
    assert not solve_equilibrium(rung, MASS, np.array([0.01, 0.0, 0.5])).feasible  # 1 cm beside the line
