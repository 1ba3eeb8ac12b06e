"""Robustness: the dry-run repeated on seeded perturbations of the model.

Each variant draws, from ``numpy.random.default_rng([seed, variant])`` (so a
variant does not depend on how many others run, in which process or thread):
every robot link mass (and inertia) scaled by U(0.9, 1.1), one sliding friction
coefficient U(0.5, 1.2) for every geom (MuJoCo takes the larger of the two
geoms' coefficients, so all are set), every position actuator's gain scaled by
U(0.8, 1.2), a command delay of 1 or 2 streaming cycles, and an initial tilt of
U(0, 0.03) rad about a random horizontal axis. The variants run on one thread per core
(MuJoCo's rollout releases the GIL).
"""

from __future__ import annotations

import copy
import dataclasses
import os
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from keyrobot.safety.context import Context
from keyrobot.safety.run import DryRun, evaluate
from keyrobot.safety.runner import initial_qpos, planned_supports, rest_on_floor, simulate

if TYPE_CHECKING:
    from keyrobot.safety.options import DryRunOptions

MASS_RANGE = (0.9, 1.1)
FRICTION_RANGE = (0.5, 1.2)
GAIN_RANGE = (0.8, 1.2)
DELAY_CYCLES = (1, 2)
MAX_TILT_RAD = 0.03


def draw_perturbation(seed: int, variant: int, n_bodies: int, n_actuators: int) -> dict[str, Any]:
    """The perturbation of one variant (JSON-serialisable)."""
    rng = np.random.default_rng([seed, variant])
    axis_angle = rng.uniform(0, 2 * np.pi)
    return {
        "mass_scale": [round(float(v), 6) for v in rng.uniform(*MASS_RANGE, n_bodies)],
        "friction": round(float(rng.uniform(*FRICTION_RANGE)), 6),
        "gain_scale": [round(float(v), 6) for v in rng.uniform(*GAIN_RANGE, n_actuators)],
        "delay_cycles": int(rng.choice(DELAY_CYCLES)),
        "tilt_rad": round(float(rng.uniform(0, MAX_TILT_RAD)), 6),
        "tilt_axis": [round(float(np.cos(axis_angle)), 6), round(float(np.sin(axis_angle)), 6), 0.0],
    }


def _robot_bodies(model: mujoco.MjModel, base: int) -> list[int]:
    bodies = []
    for b in range(1, model.nbody):
        parent = b
        while parent not in (0, base):
            parent = model.body_parentid[parent]
        if parent == base:
            bodies.append(b)
    return bodies


def perturbed_model(
    model: mujoco.MjModel, base: int, actuators: np.ndarray, p: dict[str, Any]
) -> mujoco.MjModel:
    """A copy of ``model`` with the masses, friction and actuator gains of perturbation ``p``."""
    variant = copy.deepcopy(model)
    for b, scale in zip(_robot_bodies(model, base), p["mass_scale"], strict=False):
        variant.body_mass[b] *= scale
        variant.body_inertia[b] *= scale
    variant.geom_friction[:, 0] = p["friction"]
    for a, scale in zip(actuators, p["gain_scale"], strict=True):
        variant.actuator_gainprm[a, 0] *= scale
        variant.actuator_biasprm[a, 1] *= scale
        variant.actuator_biasprm[a, 2] *= scale
    # the masses' derived constants (body_subtreemass, which the CoM sensor divides by, and the scene's
    # weight), else they stay the nominal model's
    mujoco.mj_setConst(variant, mujoco.MjData(variant))
    return variant


def run_variant(run: DryRun, options: DryRunOptions, variant: int) -> dict[str, Any]:
    """Dry-run one perturbed variant; returns its entry of the report's ``robust.results``."""
    scene = run.scene
    base = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_BODY, scene.base_body)
    p = draw_perturbation(
        options.seed, variant, len(_robot_bodies(scene.model, base)), len(scene.actuator_ids)
    )
    model = perturbed_model(scene.model, base, scene.actuator_ids, p)
    qpos = initial_qpos(scene, run.motion, options.start).qpos
    adr = scene.model.jnt_qposadr[scene.model.body_jntadr[base]]
    tilt = np.zeros(4)
    mujoco.mju_axisAngle2Quat(tilt, np.asarray(p["tilt_axis"]), p["tilt_rad"])
    quat = qpos[adr + 3 : adr + 7].copy()
    mujoco.mju_mulQuat(qpos[adr + 3 : adr + 7], tilt, quat)
    # re-rested as the nominal start is: on the floor, out of the seat it is planned to rest on
    qpos = rest_on_floor(
        scene, mujoco.MjData(scene.model), qpos, True, planned_supports(scene, run.motion)
    ).qpos
    trace = simulate(
        scene,
        run.motion,
        run.config,
        start=options.start,
        rate_hz=options.rate_hz,
        timestep=options.timestep,
        settle=run.thresholds.settle_time,
        tail=run.thresholds.tail_time,
        delay_cycles=p["delay_cycles"],
        model=model,
        qpos0=qpos,
    )
    variant_scene = dataclasses.replace(scene, model=model, mass=float(model.body_subtreemass[base]))
    results = evaluate(Context(trace, variant_scene, run.motion, run.config, run.thresholds))
    worst = max(results, key=lambda r: r.utilisation())
    return {
        "variant": variant,
        "passed": all(r.passed for r in results),
        "perturbation": p,
        "worst_check": worst.name,
        "worst_utilisation": round(worst.utilisation(), 6),
        "failed": [r.name for r in results if not r.passed],
    }


def variant_count(run: DryRun, options: DryRunOptions) -> int:
    """How many variants to run: ``options.robust``, else the robot config's ``robust_variants``."""
    return int(run.thresholds.robust_variants) if options.robust is None else int(options.robust)


THREADS_ENV = "KEYROBOT_THREADS"
"""Environment variable: the most threads the robust sweep uses (default: the cores this process may use).
The test suite sets 1: it already runs one worker per core, and a real-time emulator beside a sweep on every
core was starved of CPU (a servo's status packet timed out)."""


def available_cores() -> int:
    """The threads the robust sweep may use: the cores this process may run on (its affinity mask where the
    OS has one), at most ``KEYROBOT_THREADS`` when that is set to a positive integer."""
    try:
        cores = max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        cores = max(1, os.cpu_count() or 1)
    limit = os.environ.get(THREADS_ENV, "").strip()
    if limit.isdigit() and int(limit) > 0:
        return min(cores, int(limit))
    return cores


def run_robust(run: DryRun, options: DryRunOptions) -> dict[str, Any]:
    """The report's ``robust`` field: the variants with ``options.seed``, their pass rate, and whether it
    reaches the config's ``min_robust_pass_rate`` (``passed``)."""
    count = variant_count(run, options)
    workers = min(count, available_cores())
    if workers > 1:
        # MuJoCo's rollout releases the GIL: the variants run side by side (each draws its own perturbation,
        # so the results are the serial ones; 7.8 -> 4.7 s for six variants of box_step_up on two cores)
        with ThreadPoolExecutor(workers) as pool:
            results = list(pool.map(lambda v: run_variant(run, options, v), range(count)))
    else:
        results = [run_variant(run, options, v) for v in range(count)]
    passed = sum(r["passed"] for r in results)
    rate = round(passed / count, 6) if count else 0.0
    required = float(run.thresholds.min_robust_pass_rate)
    return {
        "variants": count,
        "seed": options.seed,
        "pass_rate": rate,
        "min_pass_rate": required,
        "passed": bool(count) and rate >= required - 1e-9,
        "results": results,
    }
