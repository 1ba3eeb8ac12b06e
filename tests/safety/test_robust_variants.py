"""The robust sweep's perturbed models: their derived mass constants follow the perturbed masses."""

from __future__ import annotations

import mujoco
import numpy as np

from keyrobot.safety.robust import _robot_bodies, draw_perturbation, perturbed_model
from keyrobot.safety.scene import build_scene


def test_a_perturbed_model_weighs_what_its_bodies_weigh_and_its_com_follows(op3):
    scene = build_scene(op3, None)
    base = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_BODY, scene.base_body)
    bodies = _robot_bodies(scene.model, base)
    p = draw_perturbation(0, 0, len(bodies), len(scene.actuator_ids))
    model = perturbed_model(scene.model, base, scene.actuator_ids, p)
    mass = float(model.body_mass[bodies].sum())
    assert abs(mass - float(scene.model.body_mass[bodies].sum())) > 1e-3  # the draw changes the weight
    assert abs(model.body_subtreemass[base] - mass) < 1e-9
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0
    data.qpos[0] = 0.7  # away from the origin, where a stale total mass would scale the CoM
    mujoco.mj_forward(model, data)
    com = (model.body_mass[bodies, None] * data.xipos[bodies]).sum(axis=0) / mass
    np.testing.assert_allclose(data.subtree_com[base], com, atol=1e-9)
