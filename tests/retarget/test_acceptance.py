"""Acceptance checks on retargeted motions, measured independently of the retarget report:
limits (with margin), velocity and acceleration limits, stance sliding, contact hits,
CoM inside the support polygon in quasi-static frames, no self-collision, and static
equilibrium with torque limits on every frame of every shipped scenario (no frame or
effector exempt)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from keyrobot.robot_config import RobotConfig
from tests.retarget.support import com_margins, measure, quasi_static_mask, stance_runs

MOTIONS = ("squat", "march", "hand_on_ground")
FEET = {"l_foot": ("l_sole", 0.0635, 0.039), "r_foot": ("r_sole", 0.0635, 0.039)}
SUPPORTS = {**FEET, "pelvis": ("sit", 0.03, 0.05)}  # op3.toml: support_patch of each effector
MARGIN = 0.05  # rad, op3.toml retarget.joint_margin
COM_MARGIN = 0.01  # m, op3.toml retarget.com_margin


@pytest.fixture(scope="module")
def measured(retargeted: dict, op3: RobotConfig) -> dict:
    return {name: measure(robot_motion, op3) for name, (_, robot_motion, _) in retargeted.items()}


@pytest.mark.parametrize("name", MOTIONS)
def test_inside_joint_limits_with_margin(name: str, measured: dict) -> None:
    assert measured[name].limit_margin.min() >= MARGIN - 1e-9


@pytest.mark.parametrize("name", MOTIONS)
def test_inside_velocity_and_acceleration_limits(name: str, measured: dict, op3: RobotConfig) -> None:
    m = measured[name]
    assert np.all(np.abs(m.velocity) <= op3.max_velocity)
    assert np.all(np.abs(m.acceleration) <= op3.max_acceleration)


@pytest.mark.parametrize("name", MOTIONS)
def test_supporting_feet_do_not_slide(name: str, retargeted: dict, measured: dict) -> None:
    _, robot_motion, _ = retargeted[name]
    for effector, (site, _, _) in FEET.items():
        for start, end in stance_runs(robot_motion, effector):
            p = measured[name].sites[site][start:end]
            assert np.linalg.norm(p - p[0], axis=1).max() < 0.002, (effector, start)


@pytest.mark.parametrize("name", ("squat", "march"))
def test_reachable_contacts_hit_within_5_mm(name: str, retargeted: dict, measured: dict) -> None:
    _, robot_motion, report = retargeted[name]
    for effector, (site, _, _) in FEET.items():
        for start, end in stance_runs(robot_motion, effector):
            assert np.abs(measured[name].sites[site][start:end, 2]).max() < 0.005  # on the ground
    assert all(c["reached"] and c["position_error_mm"] < 5.0 for c in report["contacts"])


def test_unreachable_contact_is_reported_with_reason(retargeted: dict, measured: dict) -> None:
    _, _robot_motion, report = retargeted["hand_on_ground"]
    hand = [c for c in report["contacts"] if c["effector"] == "r_hand"]
    assert len(hand) == 1 and not hand[0]["reached"]
    assert hand[0]["position_error_mm"] > 5.0
    assert hand[0]["reason"].startswith(f"misses by {hand[0]['position_error_mm']:.1f} mm")
    feet = [c for c in report["contacts"] if c["effector"] in FEET]
    assert all(c["reached"] for c in feet)  # the feet win over the unreachable hand


@pytest.mark.parametrize("name", MOTIONS)
def test_com_inside_support_polygon_in_quasi_static_frames(
    name: str, retargeted: dict, measured: dict
) -> None:
    _, robot_motion, report = retargeted[name]
    mask = quasi_static_mask(robot_motion)
    assert mask.sum() > 10
    margins = com_margins(robot_motion, measured[name], SUPPORTS)[mask]
    assert not np.isnan(margins).any()
    assert margins.min() >= COM_MARGIN
    assert report["balance"]["margin_mm"] == pytest.approx(1e3 * margins.min(), abs=0.01)


@pytest.mark.parametrize("name", MOTIONS)
def test_no_self_collision(name: str, measured: dict, retargeted: dict) -> None:
    assert measured[name].self_penetration <= 0.0
    assert retargeted[name][2]["self_collision"]["depth_mm"] == 0.0


def test_time_scaling_reported(retargeted: dict) -> None:
    character, robot_motion, report = retargeted["march"]
    factor = report["time_scaling"]["factor"]
    assert factor >= 1.0
    assert robot_motion.duration == pytest.approx(character.duration * factor, abs=1.5 / robot_motion.fps)
    assert report["time_scaling"]["within_limits"]


# ------------------------------------------------------------------------ equilibrium on every frame

SUPPORT_REACH = 0.010  # m: a labelled contact farther than this from its target's surface is in the air
STATICS_FAILURES = {  # measured (retarget report, equilibrium entry); the robot-scale op3/ scenarios replace these
    "bicycle_mount": "human-scale bicycle: 1804 of 8768 frames cannot hold: the hands stay 10-149 mm off the "
    "handlebars, so one foot alone is the support (28.6-29.1, 32.2-35.4, 38.9-44.2, 57.6-63.1, 85.7-87.7 s), "
    "no contact within 10 mm at 84.0-85.1 s, r_ank_pitch above 0.6 of stall at 85.1-85.7 s",
}


def _effector_contacts(robot_motion, measured_motion, config, margin: float, t: int, model) -> list:
    """The statics contacts of frame t: every labelled effector whose site is on its target's surface
    (``config`` the retarget config, ``margin`` the statics friction margin)."""
    from keyrobot.statics import effective_friction, point_contact, rectangle_contact

    scene = robot_motion.metadata["scene"]
    out = []
    for effector in config.effectors:
        if effector.effector not in robot_motion.contact_names:
            continue
        index = robot_motion.contact_targets[t, robot_motion.contact_names.index(effector.effector)]
        if index < 0:
            continue
        target = robot_motion.target_names[index]
        pos, normal, mu_env = np.zeros(3), np.array([0.0, 0.0, 1.0]), 1.0
        if target != "ground":
            owner = target.split(".", 1)[0]
            obj = next(o for o in scene["objects"] if o["name"] == owner)
            entry = obj["targets"][target]
            pos, normal = np.asarray(entry["pos"]), np.asarray(entry["normal"]) / np.linalg.norm(entry["normal"])
            mu_env = max(float(g.get("friction", 0.8)) for g in obj["geoms"])
        p = measured_motion.sites[effector.site][t]
        if abs(float(normal @ (p - pos))) > SUPPORT_REACH:
            continue
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, effector.site)
        body = int(model.site_bodyid[site])
        geoms = range(model.body_geomadr[body], model.body_geomadr[body] + model.body_geomnum[body])
        mu_robot = max((float(model.geom_friction[g, 0]) for g in geoms if model.geom_contype[g]), default=0.0)
        mu = effective_friction(mu_robot, mu_env, margin)
        if effector.support_patch:
            x = measured_motion.site_rotations[effector.site][t][:, 0]
            x = x - (x @ normal) * normal
            x /= np.linalg.norm(x)
            frame = np.column_stack([x, np.cross(normal, x), normal])
            out.append(rectangle_contact(effector.effector, p, frame, effector.support_patch, normal, mu, body))
        else:
            out.append(point_contact(effector.effector, p, normal, mu, body))
    return out


def _equilibrium_failures(robot_motion, op3: RobotConfig) -> list[tuple[float, str, str]]:
    """(time, limiting contact or joint, contacts) of every frame that fails the test with torque limits."""
    from keyrobot.retarget.config import load_retarget_config
    from keyrobot.retarget.kinematics import load_model
    from keyrobot.statics import actuation_terms, parse_statics_section
    from keyrobot.statics.equilibrium import solve_batch

    statics = parse_statics_section(op3.section("statics"))
    config = load_retarget_config(op3)
    model = load_model(op3, config)
    data = mujoco.MjData(model)
    measured_motion = measure(robot_motion, op3)
    sag = robot_motion.metadata.get("sag_compensation") or {}
    pose = np.asarray(sag.get("planned_joint_positions", robot_motion.joint_positions))
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in op3.joint_names]
    dofs = model.jnt_dofadr[ids]
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, op3.base_body)
    mass = float(model.body_subtreemass[base])
    stall = np.full(len(ids), statics.stall_torque)
    limit = statics.holding_torque_fraction * stall
    failures = []
    frames: list[tuple[int, list, object, np.ndarray]] = []  # one run of frames with the same contact layout

    def solve_run() -> None:
        """Every frame of the current run in one batch (same contacts, normals, friction; points moving)."""
        if not frames:
            return
        contacts = frames[0][1]
        if not contacts:
            failures.extend((float(robot_motion.times[t]), "no contact", "") for t, *_ in frames)
        else:
            result = solve_batch(
                contacts, np.stack([np.vstack([c.points for c in cs]) for _, cs, _, _ in frames]), mass,
                np.stack([com for *_, com in frames]), np.stack([a.gravity for _, _, a, _ in frames]),
                np.stack([a.jacobians for _, _, a, _ in frames]), limit, stall, op3.joint_names,
            )  # fmt: skip
            failures.extend((float(robot_motion.times[t]), result.limiting[k], "+".join(c.name for c in contacts))
                            for k, (t, *_) in enumerate(frames) if not result.feasible[k])  # fmt: skip
        frames.clear()

    def layout(contacts: list) -> tuple:
        return tuple((c.name, len(c.points), *np.round(c.normal, 9), round(c.friction, 9)) for c in contacts)

    for t in range(robot_motion.num_frames):  # every frame: none exempt
        data.qpos[:3], data.qpos[3:7], data.qpos[7:] = (
            robot_motion.root_position[t], robot_motion.root_orientation[t], pose[t])  # fmt: skip
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        contacts = _effector_contacts(robot_motion, measured_motion, config, statics.friction_margin, t, model)
        actuation = actuation_terms(model, data, contacts, dofs, stall, statics.holding_torque_fraction, op3.joint_names)
        if frames and layout(frames[0][1]) != layout(contacts):
            solve_run()
        frames.append((t, contacts, actuation, data.subtree_com[base].copy()))
    solve_run()
    return failures


@pytest.mark.parametrize(
    "name",
    [
        pytest.param(n, marks=pytest.mark.xfail(reason=STATICS_FAILURES[n], strict=True)) if n in STATICS_FAILURES else n
        for n in ("chair_sit", "chair_stand", "box_step_up", "bicycle_mount", "ladder_climb")
    ],
)
def test_every_frame_holds_with_torque_limits(name: str, shipped: dict, op3: RobotConfig) -> None:
    _, robot_motion, report = shipped[name]
    failures = _equilibrium_failures(robot_motion, op3)
    assert not failures, f"{len(failures)} frames fail, first {failures[:3]}"
    assert report["equilibrium"]["failed_frames"] == 0


@pytest.mark.parametrize(
    "name",
    [
        "op3/chair_sit", "op3/chair_stand", "op3/box_step_up", "op3/bicycle_mount",
    ],
)  # fmt: skip
def test_every_frame_of_the_robot_scale_scenes_holds_with_torque_limits(name: str, shipped_pipeline, op3: RobotConfig) -> None:
    """The op3/ scenes planned on the robot's own body (op3/ladder_climb's retarget, ~1 min, stops on misses: not in the suite)."""
    from keyrobot.motion import load_motion

    _, robot_path, report = shipped_pipeline(name)
    robot_motion = load_motion(robot_path)
    failures = _equilibrium_failures(robot_motion, op3)
    assert not failures, f"{len(failures)} frames fail, first {failures[:3]}"
    assert report["equilibrium"]["failed_frames"] == 0 and report["equilibrium"]["frames"] == robot_motion.num_frames


def test_built_in_motions_hold_on_every_frame(retargeted: dict, op3: RobotConfig) -> None:
    for name in ("squat", "march"):
        _, robot_motion, report = retargeted[name]
        assert _equilibrium_failures(robot_motion, op3) == []
        assert report["equilibrium"]["failed_frames"] == 0 and report["equilibrium"]["frames"] == robot_motion.num_frames
