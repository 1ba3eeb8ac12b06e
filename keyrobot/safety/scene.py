"""The dry-run scene: the robot MJCF, a floor with friction, the motion's scene objects and the sensors.

Built programmatically with ``mujoco.MjSpec``: the robot's MJCF is loaded as a
spec, its friction cone made elliptic with ``impratio`` 10 (``FRICTION_CONE``, ``IMPRATIO``), a floor plane and one static body per scene object are added to its world
body, and the sensors the checks read are appended (actuator forces, the
whole-body centre of mass, effector sites, the frames of the feet and of the other effectors' contact
bodies, and one set of contact
sensors per robot body). Every check then reads sensor data recorded by
``mujoco.rollout`` at each physics step, with no Python work per step.

The effectors' bodies, sites and the feet's support polygons come from the robot's body
(``keyrobot.robot_body``), the same geometry planning and retargeting use: each foot is
supported by the convex hull of the lowest faces of all its collision geoms (named or not),
and the sites the MJCF lacks (sole, seat point, hand) are added to the scene.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from keyrobot.errors import ConfigError, InputError, MotionFormatError
from keyrobot.robot_body import EFFECTOR_SITES, RobotBody, robot_body
from keyrobot.robot_config import RobotConfig

FLOOR = "floor"
_GEOM_TYPES = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
}
_GEOM_SIZES = {"box": 3, "capsule": 2, "cylinder": 2}
EFFECTORS = ("l_foot", "r_foot", "l_hand", "r_hand", "pelvis", "l_knee", "r_knee")
FEET = ("l_foot", "r_foot")
_C = mujoco.mjtConDataField
_FOUND_FORCE_POS = (
    (1 << int(_C.mjCONDATA_FOUND)) | (1 << int(_C.mjCONDATA_FORCE)) | (1 << int(_C.mjCONDATA_POS))
)
_FOUND_FORCE = (1 << int(_C.mjCONDATA_FOUND)) | (1 << int(_C.mjCONDATA_FORCE))
_FOUND_DIST = (1 << int(_C.mjCONDATA_FOUND)) | (1 << int(_C.mjCONDATA_DIST))
_REDUCE_MINDIST, _REDUCE_MAXFORCE, _REDUCE_NETFORCE = 1, 2, 3
# Friction model of the dry-run: with MuJoCo's default pyramidal cone and impratio 1 a soft contact creeps
# below its friction limit (the OP3 standing with its feet 0.18 m apart pushes them outwards at 0.3 of their
# friction and they crept 5.7 mm in 4 s; seated, a foot at 0.4 of its friction crept 6 mm in 1.5 s). An
# elliptic cone with impratio 10 makes friction "harder" than the normal force, the setting MuJoCo's
# documentation gives for preventing slip without raising the friction coefficient.
FRICTION_CONE = mujoco.mjtCone.mjCONE_ELLIPTIC
IMPRATIO = 10.0


@dataclass
class Scene:
    """A compiled dry-run scene and the indices the runner and checks need.

    Attributes:
        model: the compiled model (robot + floor + objects + sensors).
        joint_names: J robot joints in config order.
        qpos_adr, dof_adr: (J,) qpos / qvel addresses of those joints.
        actuator_ids: (J,) actuator driving each joint.
        force_limit: (J,) actuator force range of each actuator [N m].
        bodies: B robot body names that carry collision geoms (contact sensors exist for each).
        targets: environment contact partners, ``floor`` then one per scene object name.
        effector_bodies: effector name -> indices into ``bodies``.
        effector_sites: effector name -> site name used for slip.
        sensor: sensor name -> (address, dimension) in ``sensordata``.
        foot_polygons: foot effector -> (M, 3) support polygon vertices in its foot body's frame [m]
            (the hull of the lowest faces of all the foot's collision geoms); the foot body frame is
            recorded by the ``foot_pos/<effector>`` and ``foot_quat/<effector>`` sensors.
        mass: total robot mass [kg].
    """

    model: mujoco.MjModel
    joint_names: tuple[str, ...]
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    actuator_ids: np.ndarray
    force_limit: np.ndarray
    bodies: tuple[str, ...]
    targets: tuple[str, ...]
    effector_bodies: dict[str, list[int]]
    effector_sites: dict[str, str]
    sensor: dict[str, tuple[int, int]] = field(default_factory=dict)
    foot_polygons: dict[str, np.ndarray] = field(default_factory=dict)
    mass: float = 0.0
    base_body: str = ""
    stand_qpos: np.ndarray | None = None

    @staticmethod
    def stand_of(model: mujoco.MjModel, body: RobotBody) -> np.ndarray | None:
        """qpos of the robot standing (``--start stand``): the MJCF's "stand" keyframe, else the robot body's
        neutral posture (``RobotBody.stand_qpos``: on a model without keyframes the joint mapping's); None with
        neither."""
        key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "stand")
        if key >= 0:
            return model.key_qpos[key].copy()
        return None if body.stand_qpos is None else body.stand_qpos.copy()

    def columns(self, name: str) -> slice:
        """Slice of ``sensordata`` holding sensor ``name``."""
        adr, dim = self.sensor[name]
        return slice(adr, adr + dim)


def _add_objects(spec: mujoco.MjSpec, scene: dict[str, Any]) -> list[str]:
    """Add one static body per scene object with its geoms (world frame, MuJoCo sizes)."""
    objects = scene.get("objects", []) if isinstance(scene, dict) else None
    if not isinstance(objects, list):
        raise MotionFormatError("metadata 'scene': 'objects' must be a list")
    names = []
    for k, obj in enumerate(objects):
        name = str(obj.get("name", f"object{k}")) if isinstance(obj, dict) else ""
        if not name or name in names or name == FLOOR:
            raise MotionFormatError(f"metadata 'scene': object {k} needs a unique name other than 'floor'")
        if not obj.get("geoms"):
            continue  # nothing to touch (e.g. the ground, which is the floor)
        body = spec.worldbody.add_body(name=f"{name}")
        for g, geom in enumerate(obj.get("geoms", [])):
            kind = geom.get("type")
            if kind not in _GEOM_TYPES:
                raise MotionFormatError(
                    f"metadata 'scene': {name} geom {g} type {kind!r}, allowed: {', '.join(_GEOM_TYPES)}"
                )
            size = np.asarray(geom.get("size", []), dtype=float)
            if size.shape != (_GEOM_SIZES[kind],) or np.any(size <= 0) or not np.all(np.isfinite(size)):
                raise MotionFormatError(
                    f"metadata 'scene': {name} geom {g} size {geom.get('size')} needs "
                    f"{_GEOM_SIZES[kind]} positive numbers for a {kind}"
                )
            added = body.add_geom(name=str(geom.get("name", f"{name}/geom{g}")), type=_GEOM_TYPES[kind])
            added.size[: size.size] = size
            added.pos = np.asarray(geom.get("pos", [0, 0, 0]), dtype=float)
            added.quat = np.asarray(geom.get("quat", [1, 0, 0, 0]), dtype=float)
            added.friction[0] = float(geom.get("friction", 0.8))
            added.rgba = [0.6, 0.5, 0.35, 1.0]
        names.append(name)
    return names


def _contact_sensor(
    spec: mujoco.MjSpec, name: str, obj: tuple[int, str], ref: tuple[int, str] | None, data: int, reduce: int
) -> None:
    """A contact sensor matching ``obj`` against ``ref`` (anything when None), one reduced slot."""
    sensor = spec.add_sensor(name=name, type=mujoco.mjtSensor.mjSENS_CONTACT)
    sensor.objtype, sensor.objname = obj
    if ref is not None:
        sensor.reftype, sensor.refname = ref
    sensor.intprm[:3] = [data, reduce, 1]


def _collision_bodies(model: mujoco.MjModel, base: int) -> list[int]:
    """Bodies of the subtree of ``base`` (itself included) that carry at least one collision geom."""
    bodies = []
    for b in range(1, model.nbody):
        ancestor = b
        while ancestor not in (0, base):
            ancestor = model.body_parentid[ancestor]
        if ancestor != base:
            continue
        geoms = range(model.body_geomadr[b], model.body_geomadr[b] + model.body_geomnum[b])
        if any(model.geom_contype[g] or model.geom_conaffinity[g] for g in geoms):
            bodies.append(b)
    return bodies


def _effector_map(
    model: mujoco.MjModel, bodies: list[int], body: RobotBody, extra: dict[str, Any]
) -> tuple[dict[str, list[int]], dict[str, str]]:
    """Effector -> indices into ``bodies`` (its contact bodies, from the robot's body, plus the config's
    ``[safety] effector_bodies``) and effector -> the site that tracks it (sole, hand, seat point)."""
    body_names = [model.body(b).name for b in bodies]
    eff_bodies: dict[str, list[int]] = {}
    for effector in EFFECTORS:
        found = [body_names.index(n) for n in body.contact_bodies(effector) if n in body_names]
        if found:
            eff_bodies[effector] = found
    eff_sites = {effector: body.sites[site].name for effector, site in EFFECTOR_SITES.items()}
    for effector, names in extra.items():
        if not isinstance(names, list) or any(n not in body_names for n in names):
            raise InputError(
                f"[safety] effector_bodies.{effector}: {names!r} must list robot bodies with collision "
                f"geoms; they are: {', '.join(body_names)}"
            )
        eff_bodies[effector] = sorted({*eff_bodies.get(effector, []), *(body_names.index(n) for n in names)})
    return eff_bodies, eff_sites


def build_scene(config: RobotConfig, scene: dict[str, Any] | None, floor_friction: float = 1.0) -> Scene:
    """Compile the robot of ``config`` with a floor and the motion's ``scene`` objects, instrumented."""
    try:
        body = robot_body(config)
    except ConfigError as error:
        raise InputError(str(error)) from None
    spec = mujoco.MjSpec.from_file(str(config.mjcf_path))
    spec.option.cone, spec.option.impratio = FRICTION_CONE, IMPRATIO
    for site in body.sites.values():
        if not site.in_mjcf:  # derived: the MJCF lacks it (or has one of that name elsewhere)
            spec.body(site.body).add_site(name=site.name, pos=list(site.pos), quat=list(site.quat))
    floor = spec.worldbody.add_geom(name=FLOOR, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05])
    floor.friction[0] = floor_friction
    floor.rgba = [0.3, 0.34, 0.38, 1.0]
    spec.worldbody.add_light(pos=[0, 0, 3], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    objects = _add_objects(spec, scene or {})
    probe = spec.compile()
    base = mujoco.mj_name2id(probe, mujoco.mjtObj.mjOBJ_BODY, config.base_body)
    if base < 0:
        raise InputError(f"{config.path}: base body '{config.base_body}' is not a body of {config.mjcf_path}")
    bodies = _collision_bodies(probe, base)
    names = [probe.body(b).name for b in bodies]
    extra = config.section("safety").get("effector_bodies", {})
    eff_bodies, eff_sites = _effector_map(probe, bodies, body, extra if isinstance(extra, dict) else {})

    joint_ids, actuator_ids = [], []
    for name in config.joint_names:
        jid = mujoco.mj_name2id(probe, mujoco.mjtObj.mjOBJ_JOINT, name)
        act = [a for a in range(probe.nu) if probe.actuator_trnid[a, 0] == jid]
        if jid < 0 or not act:
            raise InputError(f"{config.path}: joint '{name}' has no joint or actuator in {config.mjcf_path}")
        joint_ids.append(jid)
        actuator_ids.append(act[0])
    for a in actuator_ids:
        spec.add_sensor(
            name=f"tau/{a}",
            type=mujoco.mjtSensor.mjSENS_ACTUATORFRC,
            objtype=mujoco.mjtObj.mjOBJ_ACTUATOR,
            objname=probe.actuator(a).name,
        )
    spec.add_sensor(
        name="com",
        type=mujoco.mjtSensor.mjSENS_SUBTREECOM,
        objtype=mujoco.mjtObj.mjOBJ_BODY,
        objname=config.base_body,
    )
    for effector, site in eff_sites.items():
        spec.add_sensor(
            name=f"site/{effector}",
            type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=site,
        )
    foot_polygons: dict[str, np.ndarray] = {}
    for effector in FEET:
        sole = body.legs[effector[0]].sole
        foot_polygons[effector] = sole.points_body.copy()
        for kind, sensor_type in (
            ("pos", mujoco.mjtSensor.mjSENS_FRAMEPOS),
            ("quat", mujoco.mjtSensor.mjSENS_FRAMEQUAT),
        ):
            spec.add_sensor(
                name=f"foot_{kind}/{effector}",
                type=sensor_type,
                objtype=mujoco.mjtObj.mjOBJ_XBODY,
                objname=sole.body,
            )
    # frames of the other effectors' contact bodies (seat, hands): the slip check follows their material points
    for name in sorted({names[b] for e, found in eff_bodies.items() if e not in FEET for b in found}):
        for kind, sensor_type in (
            ("pos", mujoco.mjtSensor.mjSENS_FRAMEPOS),
            ("quat", mujoco.mjtSensor.mjSENS_FRAMEQUAT),
        ):
            spec.add_sensor(
                name=f"body_{kind}/{name}", type=sensor_type, objtype=mujoco.mjtObj.mjOBJ_XBODY, objname=name
            )
    targets = (FLOOR, *objects)
    # One contiguous block, body-major: sensordata[:, block] reshapes to (N, B, K, 7).
    for b, body in enumerate(names):
        for k, target in enumerate(targets):
            ref = (mujoco.mjtObj.mjOBJ_GEOM, FLOOR) if k == 0 else (mujoco.mjtObj.mjOBJ_XBODY, target)
            _contact_sensor(
                spec,
                f"c/{b}/{target}",
                (mujoco.mjtObj.mjOBJ_BODY, body),
                ref,
                _FOUND_FORCE_POS,
                _REDUCE_NETFORCE,
            )
    robot = (mujoco.mjtObj.mjOBJ_XBODY, config.base_body)
    _contact_sensor(spec, "self", robot, robot, _FOUND_FORCE, _REDUCE_MAXFORCE)
    _contact_sensor(spec, "pen", robot, None, _FOUND_DIST, _REDUCE_MINDIST)
    model = spec.compile()
    sensors = {
        model.sensor(s).name: (int(model.sensor_adr[s]), int(model.sensor_dim[s]))
        for s in range(model.nsensor)
    }
    return Scene(
        model=model,
        joint_names=config.joint_names,
        qpos_adr=model.jnt_qposadr[joint_ids].copy(),
        dof_adr=model.jnt_dofadr[joint_ids].copy(),
        actuator_ids=np.asarray(actuator_ids),
        force_limit=np.where(
            model.actuator_forcelimited[actuator_ids] > 0,
            np.abs(model.actuator_forcerange[actuator_ids]).max(axis=1),
            np.inf,
        ),
        bodies=tuple(names),
        targets=targets,
        effector_bodies=eff_bodies,
        effector_sites=eff_sites,
        sensor=sensors,
        foot_polygons=foot_polygons,
        mass=float(model.body_subtreemass[base]),
        base_body=config.base_body,
        stand_qpos=Scene.stand_of(model, robot_body(config)),  # cached
    )
