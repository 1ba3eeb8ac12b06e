"""Seeded variations of the robot-scale op3/ scenes, end to end: synth -> retarget -> dry-run (robust sweep).

Each variation moves and turns the object (+/-2 cm, +/-15 deg: the contacts are in its frame, so the whole
scene moves), scales its size parameter (seat height, box height, handlebar and saddle height, rung spacing)
and shifts every foot placement given on the ground by up to 1 cm. A variation passes when the dry-run
verdict is "pass" with op3.toml's default robust sweep, which is what ``play`` requires. A stage that
refuses (synth exit 2, retarget misses) counts as a failure with its reason.

Usage: ``python benchmarks/bench_variations.py [--quick] [--count N] [--seed S] [--only op3/chair_sit,...]
[--scene NAME=PATH ...] [--until synth|retarget|simulate]``.
The goal (issue 13): at least 90 % of the variations pass. Runs one process per core.

Screening a scene redesign: ``--scene op3/chair_sit=my_chair.toml --until synth`` draws op3/chair_sit's
variations (the same seeds) of the file instead and stops each after synth, so 20 variations take seconds;
``--until simulate`` (the default) is the full verdict.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import tempfile
import time
import tomllib
import zlib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from keyrobot.resources import scenario_path, shipped_scenarios
from keyrobot.scene.objects import KINDS

GOAL_PASS_RATE = 0.9
SEED = 20261217
PLACEMENT_M = 0.02
YAW_DEG = 15.0
FOOT_SHIFT_M = 0.01
# the size parameter varied per object kind, and its relative range
SIZE_PARAMS = {
    "chair": {"seat_height": 0.10},
    "box": {"height": 0.20},
    "bicycle": {"handlebar_height": 0.06, "saddle_height": 0.05},
    "ladder": {"rung_spacing": 0.08},
}


def scene_rng(seed: int, name: str) -> np.random.Generator:
    """The variations' generator of one scene: seeded by its name, so ``--only`` draws the same variations."""
    return np.random.default_rng([seed, zlib.crc32(name.encode())])


def scenes() -> list[str]:
    """The shipped robot-scale scenes (configs/scenarios/op3/)."""
    return [name for name in shipped_scenarios() if name.startswith("op3/")]


STAGES = ("synth", "retarget", "simulate")
"""The stages a variation goes through; ``--until`` stops after one of them."""


def vary(name: str, rng: np.random.Generator, path: Path | None = None) -> tuple[dict[str, Any], str]:
    """A seeded variation of scene ``name`` (read from ``path`` when given, else the shipped file): the
    parsed TOML document and a one-line label."""
    source = path if path is not None else scenario_path(name)
    data = copy.deepcopy(tomllib.loads(source.read_text(encoding="utf-8")))
    notes = []
    for obj in data.get("objects", []):
        x, y, z = obj.get("position", [0.0, 0.0, 0.0])
        dx, dy = rng.uniform(-PLACEMENT_M, PLACEMENT_M, 2)
        yaw = float(rng.uniform(-YAW_DEG, YAW_DEG))
        obj["position"] = [x + float(dx), y + float(dy), z]
        obj["yaw_deg"] = obj.get("yaw_deg", 0.0) + yaw
        notes.append(f"{obj['name']} {1e3 * dx:+.0f},{1e3 * dy:+.0f} mm {yaw:+.0f} deg")
        params = obj.setdefault("params", {})
        for key, spread in SIZE_PARAMS.get(obj["kind"], {}).items():
            if key in params:
                # inside the object's allowed range: a value the scenario check refuses is not a scene
                allowed = KINDS[obj["kind"]].PARAMS[key]
                value = params[key] * (1.0 + rng.uniform(-spread, spread))
                params[key] = float(np.clip(value, allowed.lo, allowed.hi))
                notes.append(f"{key} {params[key]:.3f}")
    # one shift per foot placement: a foot that stays put in the scene (the same "at" in several poses) stays
    # put in the variation too, rather than being asked for a 1 cm step
    shifts: dict[tuple[str, float, float], list[float]] = {}
    for pose in [data["initial"], *data["goals"]]:
        for contact in pose.get("contacts", []):
            if (
                contact.get("target") == "ground"
                and "at" in contact
                and contact["effector"].endswith("_foot")
            ):
                key = (str(contact["effector"]), float(contact["at"][0]), float(contact["at"][1]))
                shift = shifts.setdefault(
                    key, [float(v) for v in rng.uniform(-FOOT_SHIFT_M, FOOT_SHIFT_M, 2)]
                )
                contact["at"] = [float(v + d) for v, d in zip(contact["at"], shift, strict=True)]
    return data, f"{name}: " + ", ".join(notes)


def run_one(name: str, data: dict[str, Any], label: str, until: str = "simulate") -> dict[str, Any]:
    """synth -> retarget -> dry-run of one variation in a fresh folder, stopping after stage ``until``;
    the outcome and its reason."""
    from keyrobot.errors import KeyrobotError
    from keyrobot.motion import load_motion, save_motion
    from keyrobot.planning.scenario import parse_scenario
    from keyrobot.planning.synthesize import synthesize
    from keyrobot.retarget import RetargetOptions, retarget
    from keyrobot.retarget.misses import contact_misses
    from keyrobot.robot_config import load_robot_config
    from keyrobot.safety import dry_run

    started = time.perf_counter()
    outcome: dict[str, Any] = {"scene": name, "label": label}
    with tempfile.TemporaryDirectory(prefix="keyrobot-variation-") as folder:
        try:
            result = synthesize(parse_scenario(data, label, name.replace("/", "_")))
        except KeyrobotError as error:
            return {**outcome, "passed": False, "stage": "synth", "reason": str(error)}
        if until == "synth":
            return {**outcome, "passed": True, "stage": "synth", "reason": ""}
        character = save_motion(result.motion, Path(folder) / "motion.npz")
        robot = load_robot_config("op3")
        try:
            robot_motion, report = retarget(
                load_motion(character), robot, RetargetOptions(input_path=character)
            )
        except KeyrobotError as error:
            return {**outcome, "passed": False, "stage": "retarget", "reason": str(error)}
        misses = contact_misses(report)
        if misses:
            return {**outcome, "passed": False, "stage": "retarget", "reason": "; ".join(misses)}
        if until == "retarget":
            return {**outcome, "passed": True, "stage": "retarget", "reason": ""}
        path = save_motion(robot_motion, Path(folder) / "robot_motion.npz")
        verdict = dry_run(path, robot)
    failed = list(verdict["failed"])
    robust = verdict.get("robust") or {}
    return {**outcome, "passed": verdict["verdict"] == "pass", "stage": "simulate",
            "reason": ", ".join(failed), "robust_pass_rate": robust.get("pass_rate"),
            "seconds": round(time.perf_counter() - started, 1)}  # fmt: skip


def run(
    quick: bool = False,
    count: int | None = None,
    seed: int = SEED,
    only: list[str] | None = None,
    files: dict[str, Path] | None = None,
    until: str = "simulate",
    workers: int | None = None,
) -> dict[str, Any]:
    """Every variation of every op3/ scene (``count`` each; 2 with ``quick``, else 20); ``files``: scene
    name -> a TOML file varied in its place (with that scene's seeds), ``until``: the last stage run;
    ``workers``: processes (default one per core; 1 runs in this process)."""
    if until not in STAGES:
        raise ValueError(f"until '{until}' is unknown; allowed: {', '.join(STAGES)}")
    count = count or (2 if quick else 20)
    files = files or {}
    jobs = []
    for name in only or scenes():
        rng = scene_rng(seed, name)
        jobs += [(name, *vary(name, rng, files.get(name)), until) for _ in range(count)]
    workers = workers or max(1, min(len(jobs), os.cpu_count() or 1))
    if workers == 1:
        results = [run_one(*job) for job in jobs]
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            results = list(pool.map(run_one, *zip(*jobs, strict=True)))
    figures, rows = [], {}
    for name in only or scenes():
        mine = [r for r in results if r["scene"] == name]
        rate = sum(r["passed"] for r in mine) / len(mine)
        rows[name] = {"variations": len(mine), "passed": sum(r["passed"] for r in mine), "pass_rate": rate}
        what = "end to end" if until == "simulate" else f"through {until}"
        figures.append({"name": f"{name} {what}, {len(mine)} seeded variations", "value": round(100 * rate),
                        "unit": "% pass", "reference": f"goal >= {100 * GOAL_PASS_RATE:.0f} %"})  # fmt: skip
    total = sum(r["passed"] for r in results) / len(results)
    what = "end to end" if until == "simulate" else f"through {until}"
    figures.append({"name": f"op3/ scenes {what}, {len(results)} variations", "value": round(100 * total),
                    "unit": "% pass", "reference": f"goal >= {100 * GOAL_PASS_RATE:.0f} %"})  # fmt: skip
    return {"figures": figures, "scenes": rows, "variations": results, "seed": seed, "until": until,
            "files": {name: str(path) for name, path in files.items()}}  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 variations per scene")
    parser.add_argument("--count", type=int, help="variations per scene (default 20)")
    parser.add_argument("--seed", type=int, default=SEED)
    parser.add_argument("--only", help="comma-separated scene names, e.g. op3/chair_sit")
    parser.add_argument("--json", type=Path, help="write every variation's outcome here")
    parser.add_argument(
        "--scene",
        action="append",
        default=[],
        metavar="NAME=PATH",
        help="vary the scenario file PATH with scene NAME's seeds (repeatable; implies --only NAME)",
    )
    parser.add_argument(
        "--until",
        choices=STAGES,
        default="simulate",
        help="last stage run per variation (default simulate: the full verdict)",
    )
    args = parser.parse_args()
    files: dict[str, Path] = {}
    for item in args.scene:
        name, sep, path = item.partition("=")
        if not sep or name not in scenes():
            parser.error(f"--scene {item!r}: expected NAME=PATH with NAME one of {', '.join(scenes())}")
        if not Path(path).is_file():
            parser.error(f"--scene {item!r}: no file {path}")
        files[name] = Path(path)
    only = [s.strip() for s in args.only.split(",")] if args.only else (list(files) or None)
    out = run(args.quick, args.count, args.seed, only, files, args.until)
    for row in out["variations"]:
        state = "pass" if row["passed"] else f"FAIL at {row['stage']}: {row['reason'][:150]}"
        print(f"{row['label'][:110]:110s} {state}")
    for figure in out["figures"]:
        print(f"{figure['name']:60s} {figure['value']:>4} {figure['unit']} ({figure['reference']})")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
