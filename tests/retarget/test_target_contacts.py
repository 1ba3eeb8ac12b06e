"""The CoM regions' contacts, built for every frame at once (keyrobot.retarget.sequence.TargetContacts), are the
contacts ``balance.statics_contacts`` builds one frame at a time: the same points, normals and friction, for a
flat foot, a foot with its heel lifted (only its toe corners bear), a seat strip and a hand's one point."""

from __future__ import annotations

import numpy as np

from keyrobot.retarget.balance import ContactSurfaces, statics_contacts
from keyrobot.retarget.config import EffectorMap
from keyrobot.retarget.sequence import SequenceInputs, TargetContacts
from keyrobot.retarget.targets import EffectorTargets


def _rotation_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _inputs(T: int, rng: np.random.Generator) -> SequenceInputs:
    maps = [
        EffectorMap("l_foot", "l_sole", support_patch=(0.05, 0.03)),
        EffectorMap("r_foot", "r_sole", support_patch=(0.05, 0.03)),
        EffectorMap("pelvis", "sit", support_patch=(0.006, 0.035)),
        EffectorMap("l_hand", "l_hand"),
    ]
    effectors = []
    for k, mapping in enumerate(maps):
        pitch = rng.uniform(-0.4, 0.4, T) if k == 1 else np.zeros(T)  # the right heel lifts and lands
        R = np.stack([_rotation_y(a) for a in pitch])
        effectors.append(EffectorTargets(mapping, k, rng.normal(0.0, 0.1, (T, 3)), R, np.ones(T, bool),
                                         np.full(T, k), np.ones(T), np.zeros(T)))  # fmt: skip
    normals = np.zeros((T, len(maps), 3))
    normals[..., 2] = 1.0
    normals[:, 3] = [0.6, 0.0, 0.8]  # the hand pushes on a sloped bar
    surfaces = ContactSurfaces(normals, rng.uniform(0.3, 0.9, (T, len(maps))))
    support = np.ones((T, len(maps)), bool)
    return SequenceInputs(effectors, np.zeros((T, 3)), np.tile(np.eye(3), (T, 1, 1)), np.zeros((T, 20)),
                          np.ones(20), support, support, np.zeros(T, bool), surfaces)  # fmt: skip


def test_every_frame_at_once_gives_the_contacts_of_one_frame_at_a_time() -> None:
    rng = np.random.default_rng(7)
    T = 40
    inputs = _inputs(T, rng)
    batch = TargetContacts(inputs)
    names = [e.mapping.effector for e in inputs.effectors]
    patches = [tuple(e.mapping.support_patch) for e in inputs.effectors]
    lifted = 0
    for _ in range(T):
        support = rng.uniform(size=len(names)) < 0.7
        frames = rng.integers(0, T, len(names))  # a support yet to land counts at its own landing frame
        rows = np.arange(len(names))
        expected = statics_contacts(
            names, patches, [-1] * len(names),
            np.array([e.p_target_world[f] for e, f in zip(inputs.effectors, frames, strict=True)]),
            np.array([e.R_target_world[f] for e, f in zip(inputs.effectors, frames, strict=True)]),
            inputs.surfaces.normals[frames, rows], inputs.surfaces.friction[frames, rows], support,
        )  # fmt: skip
        got = batch.at(support, frames)
        assert [c.name for c in got] == [c.name for c in expected]
        for a, b in zip(got, expected, strict=True):
            np.testing.assert_array_equal(a.points, b.points)
            np.testing.assert_array_equal(a.normal, b.normal)
            assert a.friction == b.friction and a.body == b.body
            lifted += a.name == "r_foot" and len(np.unique(a.points, axis=0)) < 4
    assert lifted > 0  # some right-foot frames bore on their toe (or heel) corners only
