"""The digital twin's cost: added latency per bus cycle, and whether it keeps real time at 125 Hz.

Side by side in one run, through the real SDK, pyserial and a pseudo-terminal, with the OP3's 20
servos configured and torqued as ``play`` does (watchdog off), wire timing off:
- the ideal emulated bus and the twin (MuJoCo physics behind the same servo firmware), both
  streaming a gentle arm sine around the robot's standing pose at 125 Hz, one cycle each per period
  (interleaved, so both see the same load): one bus cycle = a Sync Write of 20 goals + a Fast Sync
  Read of 20 positions, timed from the write to the decoded reply;
- the twin's own real-time account over the same run: steps, late steps, worst lag behind the wall
  clock, lag at the end, physics CPU share;
- in-process: one 2 ms physics step of the twin (profile generators + ``mj_step``) and ``mj_step`` alone.

Usage: ``python benchmarks/bench_twin.py [--quick]``.
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any

import numpy as np

from keyrobot.dynamixel.bus import DynamixelBus
from keyrobot.dynamixel.emulator import emulated_bus
from keyrobot.errors import CommError
from keyrobot.robot_config import load_robot_config
from keyrobot.twin import twin_bus

RATE_HZ = 125.0
ARMS = ("l_sho_pitch", "r_sho_pitch")


def _ready(emu: Any, config: Any) -> tuple[DynamixelBus, np.ndarray]:
    """An open bus on ``emu``, configured and torqued as ``play`` does (watchdog off); the standing pose."""
    bus = DynamixelBus(emu.port, config)
    bus.open()
    bus.configure()
    bus.set_watchdog(0)
    q0 = bus.read_present_positions()
    bus.write_goal_positions(q0)
    bus.set_torque(True)
    return bus, q0


def stream(ideal_emu: Any, twin_emu: Any, config: Any, seconds: float) -> dict[str, dict[str, Any]]:
    """Stream the arm sine at ``RATE_HZ`` for ``seconds`` to both buses, one cycle each per period
    (interleaved, so both see the same machine load); per bus: cycle times [ms] and counters."""
    buses = {"ideal": _ready(ideal_emu, config), "twin": _ready(twin_emu, config)}
    emus = {"ideal": ideal_emu, "twin": twin_emu}
    arms = np.array([config.joint_names.index(n) for n in ARMS])
    n = int(seconds * RATE_HZ)
    cycle_ms = {name: np.empty(n) for name in buses}
    for emu in emus.values():
        emu.busy(reset=True)
    twin_emu.plant("reset_stats")
    start = time.perf_counter()
    for k in range(n):
        deadline = start + k / RATE_HZ
        while (left := deadline - time.perf_counter()) > 0:
            time.sleep(left if left > 0.0005 else 0)
        for name, (bus, q0) in buses.items():
            q = q0.copy()
            q[arms] += 0.2 * np.sin(2 * np.pi * 0.5 * k / RATE_HZ)
            t0 = time.perf_counter()
            try:
                bus.write_goal_positions(q)
                bus.read_present_positions()
                cycle_ms[name][k] = 1e3 * (time.perf_counter() - t0)
            except CommError:  # a cycle lost on a loaded machine: counted, not timed
                cycle_ms[name][k] = np.nan
    wall = time.perf_counter() - start
    out: dict[str, dict[str, Any]] = {}
    for name, (bus, _) in buses.items():
        busy, packets = emus[name].busy()
        out[name] = {
            "cycles": n,
            "achieved_hz": n / wall,
            "cycle_p50_ms": float(np.nanpercentile(cycle_ms[name], 50)),
            "cycle_p99_ms": float(np.nanpercentile(cycle_ms[name], 99)),
            "failed_cycles": int(np.isnan(cycle_ms[name]).sum()),
            "emulator_ms_per_cycle": 1e3 * busy / n,
            "packets": packets,
            "retries": bus.stats.retries,
        }
        bus.close()
    out["twin"]["twin"] = twin_emu.plant("stats")
    out["twin"]["pose"] = twin_emu.plant("pose")
    return out


def step_cost_us(steps: int) -> tuple[float, float]:
    """[us] per twin step (standing, torque on) and per bare ``mj_step`` of the same model."""
    import mujoco

    from keyrobot.dynamixel.emulator.plant import Drive
    from keyrobot.dynamixel.models import model_by_name
    from keyrobot.twin.plant import make_plant

    plant = make_plant("op3", record=False)
    xm = model_by_name("XM430-W350")
    for j in plant.world.joints:
        channel = plant.attach(j.servo_id, xm, None, 0.0)
        channel.drive(Drive(torque_on=True, goal=channel.position, max_velocity=2300.0, max_acceleration=13000.0,
                            max_current=3.2))  # fmt: skip
    world = plant.world
    t0 = time.perf_counter()
    for _ in range(steps):
        world._step()
    twin = (time.perf_counter() - t0) / steps
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(world.model, world.data)
    bare = (time.perf_counter() - t0) / steps
    return 1e6 * twin, 1e6 * bare


def run(quick: bool = False) -> dict[str, Any]:
    """Every twin figure; ``quick`` shortens the runs (a smoke test)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    load_before = os.getloadavg()[0]
    seconds = 2.0 if quick else 10.0
    config = load_robot_config("op3")
    with emulated_bus(config) as ideal_emu, twin_bus(config) as twin_emu:
        both = stream(ideal_emu, twin_emu, config, seconds)
    ideal, twin = both["ideal"], both["twin"]
    step_us, bare_us = step_cost_us(200 if quick else 2000)
    t = twin["twin"]
    added_p50 = twin["cycle_p50_ms"] - ideal["cycle_p50_ms"]
    added_p99 = twin["cycle_p99_ms"] - ideal["cycle_p99_ms"]
    figures = [
        {"name": "bus cycle at 125 Hz, 20 servos: ideal emulator p50/p99", "unit": "ms",
         "value": f"{ideal['cycle_p50_ms']:.3f}/{ideal['cycle_p99_ms']:.3f}",
         "reference": f"sync write + fast sync read, wire timing off; {ideal['retries']} retries, "
         f"{ideal['failed_cycles']} failed cycles"},
        {"name": "bus cycle at 125 Hz, 20 servos: twin p50/p99", "unit": "ms",
         "value": f"{twin['cycle_p50_ms']:.3f}/{twin['cycle_p99_ms']:.3f}",
         "reference": f"added per cycle {added_p50:+.3f} ms (p50), {added_p99:+.3f} ms (p99); {twin['retries']} retries, "
         f"{twin['failed_cycles']} failed cycles"},
        {"name": "emulator packet work per cycle: ideal / twin", "unit": "ms",
         "value": f"{ideal['emulator_ms_per_cycle']:.3f}/{twin['emulator_ms_per_cycle']:.3f}",
         "reference": "time inside the emulator answering the cycle's packets (physics steps between packets excluded)"},
        {"name": "twin at 125 Hz, 20 servos: stream rate", "value": twin["achieved_hz"], "unit": "Hz",
         "reference": f"both buses in turn each period; robot tilt {twin['pose']['tilt_rad']:.3f} rad at the end"},
        {"name": "twin real time: physics steps, late, worst behind", "unit": "",
         "value": f"{t['steps']} steps, {t['late_steps']} late ({100 * t['late_steps'] / max(t['steps'], 1):.1f} %), "
         f"worst {1e3 * t['max_behind_s']:.0f} ms",
         "reference": "a step is late when the loop reaches it more than one 2 ms step after it was due"},
        {"name": "twin real time: lag behind the wall clock at the end", "value": 1e3 * t["lag_s"], "unit": "ms",
         "reference": "< 2 ms = locked to the wall clock (the state is never ahead of it)"},
        {"name": "twin physics CPU", "value": 100 * t["physics_cpu_s"] / max(t["wall_time_s"], 1e-9), "unit": "% of a core",
         "reference": f"{t['steps'] / max(t['wall_time_s'], 1e-9):.0f} steps/s of the 500 due"},
        {"name": "twin step (profile generators + mj_step), in-process", "value": step_us, "unit": "us",
         "reference": f"mj_step alone {bare_us:.0f} us; the 2 ms budget of real time"},
        {"name": "load average (1 min) before the suite", "value": load_before, "unit": "",
         "reference": f"{os.cpu_count()} cores; timing figures move with the load"},
    ]  # fmt: skip
    return {"figures": figures, "ideal": ideal, "twin": twin, "step_us": step_us, "mj_step_us": bare_us}


if __name__ == "__main__":
    import json

    result = run(quick="--quick" in sys.argv)
    for f in result["figures"]:
        print(f"{f['name']}: {f['value']} {f['unit']}  ({f['reference']})")
    print(json.dumps({k: v for k, v in result.items() if k != "figures"}, indent=1, default=str)[:2000])
