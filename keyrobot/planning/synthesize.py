"""`synthesize`: scenario -> key-poses -> timed, interpolated, contact-corrected character motion."""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass, field
from typing import Any

from keyrobot.character.skeleton import Skeleton
from keyrobot.errors import InputError
from keyrobot.motion import Motion, new_provenance
from keyrobot.planning.interpolate import Trajectory, interpolate
from keyrobot.planning.keyposes import KeyPose
from keyrobot.planning.planner import Planner
from keyrobot.planning.scenario import Scenario
from keyrobot.planning.timing import assign_times

FPS_RANGE = (10.0, 1000.0)


@dataclass
class Synthesis:
    """Everything one synthesis produced; ``seconds`` holds the wall time of each stage [s]."""

    motion: Motion
    keyposes: list[KeyPose]
    trajectory: Trajectory
    skeleton: Skeleton
    scenario: Scenario
    seconds: dict[str, float] = field(default_factory=dict)


def keypose_metadata(keyposes: list[KeyPose], key_frames) -> list[dict[str, Any]]:
    """The ``metadata["keyposes"]`` list of docs/interfaces.md (plus support, CoM and balance margin)."""
    out = []
    for kp, frame in zip(keyposes, key_frames, strict=True):
        out.append({
            "name": kp.name, "time": float(kp.time), "frame": int(frame), "transition": int(kp.transition),
            "effector": kp.effector, "target": kp.target, "quasi_static": bool(kp.quasi_static),
            "contacts": {e: c.target for e, c in kp.contacts.items()}, "support": list(kp.support),
            "com": [float(v) for v in kp.com], "balance_margin": float(kp.margin),
        })  # fmt: skip
    return out


def quasi_static_intervals(keyposes: list[KeyPose]) -> list[list[float]]:
    """[t_prep, t_touchdown] of every contact change, the span whose balance is planned over the staying
    contacts; when the touchdown key-pose is balanced only with its new contact (a seat that takes the
    load), the span ends at the transit."""
    out = []
    for k, kp in enumerate(keyposes):
        if kp.name != "transit":
            continue
        td = keyposes[k + 1]
        end = td if set(td.support) <= set(kp.support) else kp
        out.append([float(keyposes[k - 1].time), float(end.time)])
    return out


def character_skeleton(scenario: Scenario, height: float | None = None, robot: str | None = None) -> Skeleton:
    """The character a scenario is planned for: the robot's own body (``robot`` or the scenario's
    ``[character] robot``), else a human of ``height`` (or the scenario's height)."""
    if height is not None and robot is not None:
        raise InputError("give either --height (a human character) or --robot (the robot's own body), not both")
    robot = robot if robot is not None else (scenario.robot if height is None else None)
    if robot is None:
        return Skeleton.from_height(scenario.height if height is None else height)
    from keyrobot.character.from_robot import robot_character_body

    return Skeleton.from_body(robot_character_body(_robot_config(robot)))


_CONFIGS: dict[tuple[str, int, int], Any] = {}


def _robot_config(spec: str) -> Any:
    """``load_robot_config(spec)``, parsed once per file state (a robot config is a large TOML file)."""
    from keyrobot.resources import robot_config_path
    from keyrobot.robot_config import load_robot_config

    path = robot_config_path(spec).resolve()
    stat = path.stat()
    key = (str(path), stat.st_mtime_ns, stat.st_size)
    if key not in _CONFIGS:
        _CONFIGS[key] = load_robot_config(path)
    return _CONFIGS[key]


def synthesize(
    scenario: Scenario, fps: float = 100.0, height: float | None = None, robot: str | None = None
) -> Synthesis:
    """Plan, time and interpolate ``scenario`` at ``fps`` [Hz]; ``height`` [m] overrides the scenario's
    human, ``robot`` (a config name or path) plans on that robot's own body."""
    if not (FPS_RANGE[0] <= fps <= FPS_RANGE[1]):
        raise InputError(f"fps {fps:g} is outside the allowed range [{FPS_RANGE[0]:g}, {FPS_RANGE[1]:g}]")
    t0 = time.perf_counter()
    skeleton = character_skeleton(scenario, height, robot)
    planner = Planner(scenario, skeleton)
    keyposes = planner.plan()
    assign_times(keyposes, skeleton, scenario.settings, fps)
    t1 = time.perf_counter()
    traj = interpolate(keyposes, planner.builder, fps, scenario.scene.target_names)
    t2 = time.perf_counter()
    quasi = quasi_static_intervals(keyposes)
    inputs: dict[str, Any] = {"scenario": scenario.path} if scenario.path is not None else {}
    body = skeleton.body
    if body is not None and body.robot_config is not None:
        inputs["robot_config"] = body.robot_config
    provenance = new_provenance(inputs, scenario=str(scenario.path or scenario.name),
                                scenario_sha256=scenario.sha256,
                                robot_config=None if body is None else body.robot_config,
                                robot_config_sha256=None if body is None else body.robot_config_sha256)  # fmt: skip
    metadata = {
        "character": skeleton.to_metadata(),
        "keyposes": keypose_metadata(keyposes, traj.key_frames),
        "quasi_static": quasi,
        "scene": scenario.scene.to_dict(),
        "scenario": {"name": scenario.name, "description": scenario.description},
    }
    motion = Motion(
        kind="character", fps=float(fps), joint_names=skeleton.joint_names, times=traj.times,
        joint_positions=traj.q, root_position=traj.root, root_orientation=traj.quat,
        contact_names=traj.contact_names, target_names=traj.target_names, contact_targets=traj.contact_targets,
        provenance=provenance, metadata=metadata,
    )  # fmt: skip
    return Synthesis(
        motion, keyposes, traj, skeleton, scenario, {"planning": t1 - t0, "interpolation": t2 - t1}
    )


def scenario_digest(data: dict[str, Any]) -> str:
    """SHA-256 of a scenario given as a dict (canonical JSON), for scenarios built in memory."""
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()
