"""The robot's kinematic model for retargeting: one MjModel, one reused MjData, index tables.

Configuration vector conventions (MuJoCo's): ``qpos`` = base position (3) [m], base
quaternion w-first (4), then the hinge joints [rad] in the model's order; ``qvel``-sized
steps = base linear (3, world frame) [m], base angular (3, base frame) [rad], joints.
"""

from __future__ import annotations

import copy
import json

import mujoco
import numpy as np

from keyrobot.errors import ConfigError
from keyrobot.retarget.config import RetargetConfig, validate_against_model
from keyrobot.robot_body import robot_body
from keyrobot.robot_config import RobotConfig

_GEOM_TYPES = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
}
SCENE_PREFIX = "scene/"


def add_scene(spec: mujoco.MjSpec, scene: dict, with_floor: bool = False) -> None:
    """Add the scene's geoms (world frame) to the world body, and the floor plane (z = 0) if asked."""
    world = spec.worldbody
    if with_floor:
        world.add_geom(name=f"{SCENE_PREFIX}ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05])
    for obj in scene.get("objects", []):
        for geom in obj.get("geoms", []):
            size = list(geom["size"]) + [0.0] * (3 - len(geom["size"]))
            world.add_geom(
                name=f"{SCENE_PREFIX}{geom['name']}",
                type=_GEOM_TYPES[geom["type"]],
                size=size,
                pos=geom["pos"],
                quat=geom.get("quat", [1.0, 0.0, 0.0, 0.0]),
            )


_COMPILED: dict[tuple, mujoco.MjModel] = {}  # compiled models by their inputs; callers get copies
_COMPILED_KEPT = 8


def load_model(
    robot: RobotConfig, config: RetargetConfig, scene: dict | None = None, floor: bool = False
) -> mujoco.MjModel:
    """The robot's MJCF compiled with the ``[retarget.sites]`` the retargeting adds (and, given a
    scene dict, the scene's geoms named ``scene/<object>/<geom>``; with ``floor``, the plane z = 0).

    A fresh copy of a model compiled earlier in the process from the same file (path, size and
    modification time), sites, scene and floor: a retarget builds two, and a process that
    retargets several motions need not compile them again."""
    try:
        stat = robot.mjcf_path.stat()
    except OSError:
        return _compile(robot, config, scene, floor)  # reports the missing file
    sites = tuple((site.name, site.body, tuple(site.pos)) for site in config.extra_sites)
    scene_key = None if scene is None else json.dumps(scene, sort_keys=True, default=str)
    key = (str(robot.mjcf_path), stat.st_mtime_ns, stat.st_size, sites, scene_key, floor)
    model = _COMPILED.get(key)
    if model is None:
        model = _compile(robot, config, scene, floor)
        if len(_COMPILED) >= _COMPILED_KEPT:
            _COMPILED.pop(next(iter(_COMPILED)))
        _COMPILED[key] = model
    return copy.copy(model)


def _compile(robot: RobotConfig, config: RetargetConfig, scene: dict | None, floor: bool) -> mujoco.MjModel:
    """Compile the model :func:`load_model` describes."""
    try:
        spec = mujoco.MjSpec.from_file(str(robot.mjcf_path))
        if scene is not None or floor:
            add_scene(spec, scene or {"objects": []}, with_floor=floor)
        for site in config.extra_sites:
            body = spec.body(site.body)
            if body is None:
                bodies = ", ".join(b.name for b in spec.bodies if b.name)
                raise ConfigError(
                    f"{robot.path}: key 'retarget.sites.{site.name}.body': names body '{site.body}', "
                    f"which the MJCF does not have; bodies: {bodies}"
                )
            body.add_site(name=site.name, pos=list(site.pos), quat=list(site.quat))
        return spec.compile()
    except ValueError as error:
        raise ConfigError(f"{robot.mjcf_path}: MuJoCo cannot load the model: {error}") from None


def neutral_qpos(model: mujoco.MjModel, robot: RobotConfig) -> np.ndarray:
    """The neutral configuration (IK start, posture of unmapped joints, stand crouch): the robot body's stand
    (``RobotBody.stand_qpos``: the neutral keyframe, else the joint mapping's image of the character's neutral
    pose, the one the planning character stands in), else qpos0."""
    stand = robot_body(robot).stand_qpos
    return model.qpos0.copy() if stand is None else stand.copy()


class RobotKinematics:
    """MuJoCo model of a floating-base robot plus the indices retargeting needs.

    Attributes: ``model``, ``data`` (reused for every evaluation), ``geom_object`` (ngeom,)
    scene object index of each scene geom (-1 = a robot geom), ``scene_objects`` their names, ``joint_qpos`` (J,) qpos
    addresses and ``joint_dof`` (J,) dof addresses of the robot config's joints in config
    order, ``lower``/``upper`` (J,) joint limits [rad] (config limits), ``site_id`` name -> id,
    ``base_body`` id, ``total_mass`` [kg].
    """

    def __init__(
        self,
        robot: RobotConfig,
        config: RetargetConfig,
        collision_activation: float,
        scene: dict | None = None,
        floor: bool = False,
    ) -> None:
        self.model = load_model(robot, config, scene, floor)
        m = self.model
        self.data = mujoco.MjData(m)
        base = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, robot.base_body)
        if base < 0:
            raise ConfigError(
                f"{robot.path}: base body '{robot.base_body}' is not a body of {robot.mjcf_path}"
            )
        if m.body_jntnum[base] != 1 or m.jnt_type[m.body_jntadr[base]] != mujoco.mjtJoint.mjJNT_FREE:
            raise ConfigError(f"{robot.mjcf_path}: base body '{robot.base_body}' must have a free joint")
        if m.jnt_qposadr[m.body_jntadr[base]] != 0:
            raise ConfigError(
                f"{robot.mjcf_path}: the free joint of '{robot.base_body}' must be the first joint"
            )
        self.base_body = base
        site_names = tuple(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, i) or "" for i in range(m.nsite))
        keyframes = tuple(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_KEY, i) or "" for i in range(m.nkey))
        validate_against_model(config, site_names, robot.joint_names, keyframes, str(robot.path))
        self.site_id = {name: i for i, name in enumerate(site_names) if name}
        # the feet's sites (derived: l_sole/r_sole, or <name>_derived where the MJCF has its own elsewhere)
        self.sole_sites = [
            self.site_id[e.site] for e in config.effectors if e.effector in ("l_foot", "r_foot")
        ]
        jids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in robot.joint_names]
        self.joint_names = robot.joint_names
        self.joint_qpos = np.array([m.jnt_qposadr[j] for j in jids], dtype=int)
        self.joint_dof = np.array([m.jnt_dofadr[j] for j in jids], dtype=int)
        self.lower = robot.lower.copy()
        self.upper = robot.upper.copy()
        self.total_mass = float(m.body_subtreemass[base])
        self.nv = m.nv
        self.nq = m.nq
        # Collision detection in the IK sees pairs closer than the activation distance
        # (a pair's margin is the sum of its two geoms' margins).
        self.collision_geoms = np.flatnonzero((m.geom_contype != 0) | (m.geom_conaffinity != 0))
        m.geom_margin[self.collision_geoms] = 0.5 * collision_activation
        m.geom_gap[self.collision_geoms] = 0.0
        # scene geoms: index of their object (0 = ground), -1 for the robot's own geoms
        self.scene_objects = ["ground"] + [
            o["name"] for o in (scene or {}).get("objects", []) if o["name"] != "ground"
        ]
        self.geom_object = np.full(m.ngeom, -1)
        for g in range(m.ngeom):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
            if m.geom_bodyid[g] == 0 and name.startswith(SCENE_PREFIX):
                owner = name[len(SCENE_PREFIX) :].split("/", 1)[0]
                self.geom_object[g] = self.scene_objects.index(owner) if owner in self.scene_objects else 0
        self.neutral_qpos = neutral_qpos(m, robot)
        self._jacp = np.zeros((3, m.nv))
        self._jacr = np.zeros((3, m.nv))

    # ------------------------------------------------------------------ evaluation
    def set_qpos(self, qpos: np.ndarray) -> None:
        """Set the configuration and run kinematics and CoM positions (mj_kinematics, mj_comPos)."""
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)

    def site_pose(self, site: int) -> tuple[np.ndarray, np.ndarray]:
        """(p_site_world (3,) [m], R_site_world (3, 3)) at the current configuration (copies)."""
        return self.data.site_xpos[site].copy(), self.data.site_xmat[site].reshape(3, 3).copy()

    def site_jacobian(self, site: int) -> tuple[np.ndarray, np.ndarray]:
        """(translational (3, nv), rotational (3, nv)) Jacobian of a site, world frame (views, reused)."""
        mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, site)
        return self._jacp, self._jacr

    def com(self) -> np.ndarray:
        """Whole-body centre of mass p_com_world (3,) [m] (copy)."""
        return self.data.subtree_com[self.base_body].copy()

    def com_jacobian(self) -> np.ndarray:
        """(3, nv) Jacobian of the whole-body centre of mass, world frame (new array)."""
        jac = np.zeros((3, self.nv))
        mujoco.mj_jacSubtreeCom(self.model, self.data, jac, self.base_body)
        return jac

    def point_jacobian(self, point_world: np.ndarray, body: int) -> np.ndarray:
        """(3, nv) translational Jacobian of a world point attached to ``body`` (new array)."""
        jac = np.zeros((3, self.nv))
        mujoco.mj_jac(self.model, self.data, jac, None, point_world, body)
        return jac

    def zero_pose_site_height(self, upper: str, lower: str) -> float:
        """Vertical distance [m] between two sites at the model's zero configuration (qpos0)."""
        self.set_qpos(self.model.qpos0)
        height = float(
            self.data.site_xpos[self.site_id[upper], 2] - self.data.site_xpos[self.site_id[lower], 2]
        )
        self.set_qpos(self.neutral_qpos)
        return height

    def neutral_site_height(self, site: str) -> float:
        """Height [m] of a site above the lower of the feet's sites in the neutral configuration."""
        self.set_qpos(self.neutral_qpos)
        soles = self.sole_sites or [i for name, i in self.site_id.items() if name.endswith("sole")]
        lowest = min(self.data.site_xpos[i, 2] for i in soles) if soles else 0.0
        return float(self.data.site_xpos[self.site_id[site], 2] - lowest)

    def zero_pose_site_position(self, site: str) -> np.ndarray:
        """p_site_base (3,) [m]: a site's position in the base frame at the zero configuration."""
        self.set_qpos(self.model.qpos0)
        r_base = self.data.xmat[self.base_body].reshape(3, 3)
        position = r_base.T @ (self.data.site_xpos[self.site_id[site]] - self.data.xpos[self.base_body])
        self.set_qpos(self.neutral_qpos)
        return position

    def zero_pose_site_rotation(self, site: str) -> np.ndarray:
        """R_site_base (3, 3) at the zero configuration: the site's rotation relative to the base body."""
        self.set_qpos(self.model.qpos0)
        r_base = self.data.xmat[self.base_body].reshape(3, 3)
        r_site = self.data.site_xmat[self.site_id[site]].reshape(3, 3)
        rotation = r_base.T @ r_site
        self.set_qpos(self.neutral_qpos)
        return rotation

    def body_of_site(self, site: str) -> int:
        """Body id a site is attached to."""
        return int(self.model.site_bodyid[self.site_id[site]])

    def chain_joints(self, site: str) -> np.ndarray:
        """Indices (into the config's joint order) of the joints between the base and a site."""
        m = self.model
        body = self.body_of_site(site)
        dofs = []
        while body > 0 and body != self.base_body:
            for j in range(m.body_jntadr[body], m.body_jntadr[body] + m.body_jntnum[body]):
                dofs.append(m.jnt_dofadr[j])
            body = m.body_parentid[body]
        return np.flatnonzero(np.isin(self.joint_dof, dofs))
