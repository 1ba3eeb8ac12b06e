"""Playback timing on the emulated bus with wire timing on: rate, period jitter, CPU per cycle.

20 servos, goal positions sync-written and present positions read every cycle (health once a
second in place of one position read, as in playback), at 125 Hz and at
the highest rate the wire allows at 1 Mbps and 4 Mbps (return delay 0). The wire-time limit is
computed from the packet sizes in ``shared/facts/dynamixel.md``; the highest sustained rate is
searched downwards from it. CPU is ``time.process_time`` of this process (the emulator runs in
its own) per cycle. Run: ``python benchmarks/bench_playback.py [--quick]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

SERVOS = 20
TARGET_HZ = 125.0


def write_config(folder: Path, servos: int, baud: int) -> Path:
    """A robot config of ``servos`` XM430-W350 joints (and its MJCF) for the benchmark."""
    names = [f"j{i:02d}" for i in range(servos)]
    bodies = "".join(
        f'<body name="{n}_link"><joint name="{n}" axis="0 1 0" range="-1.6 1.6"/>'
        '<geom type="sphere" size="0.02"/></body>'
        for n in names
    )
    (folder / "bench.xml").write_text(
        '<mujoco model="bench"><compiler angle="radian"/><worldbody><body name="base"><freejoint/>'
        f'<geom type="sphere" size="0.1"/>{bodies}</body></worldbody></mujoco>'
    )
    text = (
        'schema_version = 1\n[robot]\nname = "bench"\nmjcf = "bench.xml"\nbase_body = "base"\n'
        f"[bus]\nbaud = {baud}\nprotocol = 2.0\nreturn_delay_us = 0\nwatchdog_ms = 0\n"
    )
    for i, name in enumerate(names):
        text += (
            f'[joints.{name}]\nid = {i + 1}\nmodel = "XM430-W350"\nsign = 1\noffset_ticks = 0\n'
            "min_position = -1.5\nmax_position = 1.5\nmax_velocity = 3.0\nmax_acceleration = 20.0\n"
        )
    path = folder / "bench.toml"
    path.write_text(text)
    return path


def wire_limit_hz(servos: int, baud: int, fast_read: bool = True) -> float:
    """Cycles per second the wire allows for one sync write + one position read (10 bits/byte)."""
    write = 14 + servos * 5
    replies = 8 + servos * 8 if fast_read else servos * 15
    read = 14 + servos + replies
    return baud / (10.0 * (write + read))


@contextmanager
def open_bench_bus(baud: int, servos: int = SERVOS, wire_timing: bool = True) -> Iterator[tuple[Any, Any]]:
    """An emulated bus of ``servos`` servos (wire timing on by default), an open, torqued DynamixelBus on it."""
    from keyrobot.dynamixel.bus import DynamixelBus
    from keyrobot.dynamixel.emulator import emulated_bus
    from keyrobot.robot_config import load_robot_config

    with tempfile.TemporaryDirectory() as folder:
        config = load_robot_config(write_config(Path(folder), servos, baud))
        with emulated_bus(config, wire_timing=wire_timing) as emulator:
            bus = DynamixelBus(emulator.port, config)
            bus.open()
            try:
                bus.verify()
                bus.configure()
                bus.write_goal_positions(np.zeros(servos))
                bus.set_torque(True)
                yield bus, config
            finally:
                bus.close(torque_off=True)


def unpaced_rate(baud: int, cycles: int) -> float:
    """Cycles per second of back-to-back goals + position read, no deadlines, the way the playback
    loop talks to the bus (prepared goals sent with the read request): what the emulated bus allows."""
    with open_bench_bus(baud) as (bus, _config):
        q = np.zeros(SERVOS)

        def cycle() -> None:
            bus.send_goals(bus.prepare_goals(q), read_positions=True)
            bus.collect_positions()

        for _ in range(20):
            cycle()
        start = time.perf_counter()
        for _ in range(cycles):
            cycle()
        return cycles / (time.perf_counter() - start)


class NullBus:
    """A bus that does nothing: isolates the playback loop's own cost (clock, spin, telemetry, checks)."""

    def __init__(self, servos: int) -> None:
        self._q = np.zeros(servos)
        self._mask = np.zeros(servos, bool)

    def write_goal_positions(self, q: np.ndarray) -> np.ndarray:
        self._q = q
        return self._mask

    def read_present_positions(self) -> np.ndarray:
        return self._q

    def read_health(self) -> None:
        return None


@contextmanager
def open_null_bus(baud: int, servos: int = SERVOS) -> Iterator[tuple[Any, Any]]:
    """A :class:`NullBus` and the benchmark robot config."""
    from keyrobot.robot_config import load_robot_config

    with tempfile.TemporaryDirectory() as folder:
        yield NullBus(servos), load_robot_config(write_config(Path(folder), servos, baud))


def measure(
    rate_hz: float, baud: int, seconds: float, null_bus: bool = False, wire_timing: bool = True
) -> dict[str, Any]:
    """Stream a sine for ``seconds`` at ``rate_hz`` through DynamixelBus to the emulator; the figures.

    ``null_bus`` replaces bus and emulator by :class:`NullBus` (the loop's own cost only).
    """
    from keyrobot.playback.clock import DeadlineClock
    from keyrobot.playback.monitor import Monitor, MonitorLimits
    from keyrobot.playback.signals import StopFlag
    from keyrobot.playback.streamer import LoopSettings, Streamer
    from keyrobot.playback.telemetry import Telemetry
    from keyrobot.playback.trajectory import CommandStream

    opened = open_null_bus(baud) if null_bus else open_bench_bus(baud, wire_timing=wire_timing)
    with opened as (bus, config):
        n = int(seconds * rate_hz) + 1
        t = np.arange(n) / rate_hz
        q = 0.3 * np.sin(2 * np.pi * 0.5 * t[:, None] + np.arange(SERVOS)[None, :])
        commands = CommandStream(rate_hz, t, q, config.joint_names)
        telemetry = Telemetry(config.joint_names, n + 1, rate_hz)
        limits = MonitorLimits(max_comm_failures=10**6, max_tracking_error=10.0)
        clock = DeadlineClock(rate_hz)
        streamer = Streamer(
            bus, commands, clock, Monitor(limits, config.joint_names), telemetry,
            LoopSettings(read_every=1, health_every=round(rate_hz), hold_last_s=0.0), StopFlag(),
        )  # fmt: skip
        cpu0, wall0 = time.process_time(), time.perf_counter()
        streamer.run()
        cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    s = telemetry.summary()
    return {
        "rate_hz": rate_hz,
        "baud": baud,
        "achieved_hz": s.achieved_rate_hz,
        "jitter_p50_ms": s.jitter_p50_ms,
        "jitter_p99_ms": s.jitter_p99_ms,
        "jitter_max_ms": s.jitter_max_ms,
        "skipped_slots": s.skipped_slots,
        "overruns": s.overruns,
        "comm_errors": s.comm_errors,
        "cycles": s.cycles,
        "cpu_ms_per_cycle": 1e3 * cpu / max(s.cycles, 1),
        "cpu_fraction": cpu / wall,
        "spin_window_ms": clock.spin_ns / 1e6,
    }


def sustained(result: dict[str, Any]) -> bool:
    """A rate is sustained when achieved within 1 % of target, < 1 % slots skipped, no comm errors."""
    return (
        abs(result["achieved_hz"] / result["rate_hz"] - 1.0) < 0.01
        and result["skipped_slots"] <= 0.01 * result["cycles"]
        and result["comm_errors"] == 0
    )


def highest_rate(baud: int, seconds: float, steps: int) -> dict[str, Any]:
    """Search down in 2 % steps of the wire limit, from the first step at or below the unpaced rate."""
    limit = wire_limit_hz(SERVOS, baud)
    unpaced = unpaced_rate(baud, 400 if seconds < 2 else 1500)
    first = int(np.ceil(max(0.0, 1.0 - unpaced / limit) / 0.02))
    tried = []
    for k in range(first, first + steps):
        rate = float(np.floor(limit * (1.0 - 0.02 * k)))
        result = measure(rate, baud, seconds)
        tried.append(result)
        if sustained(result):
            break
    good = [r for r in tried if sustained(r)]
    best = good[0] if good else {**max(tried, key=lambda r: r["achieved_hz"]), "rate_hz": 0.0}
    return {**best, "sustained": bool(good), "wire_limit_hz": limit, "unpaced_hz": unpaced, "fraction_of_limit": best["rate_hz"] / limit,
            "fraction_of_unpaced": best["rate_hz"] / unpaced, "tried": tried}  # fmt: skip


def median_trial(rate_hz: float, baud: int, seconds: float, trials: int) -> dict[str, Any]:
    """:func:`measure` ``trials`` times; the trial with the median p99 jitter (other tenants of a shared
    machine make single runs noisy), with every trial kept under ``trials``."""
    runs = sorted((measure(rate_hz, baud, seconds) for _ in range(trials)), key=lambda r: r["jitter_p99_ms"])
    return {**runs[len(runs) // 2], "trials": runs}


def run(quick: bool = False) -> dict[str, Any]:
    """Every playback figure; ``quick`` shortens the runs (a smoke test)."""
    load_before = os.getloadavg()[0]
    seconds = 2.0 if quick else 10.0
    max_seconds = 1.0 if quick else 3.0
    steps = 3 if quick else 8
    trials = 1 if quick else 3
    at_125 = {baud: median_trial(TARGET_HZ, baud, seconds, trials) for baud in (1_000_000, 4_000_000)}
    top = {baud: highest_rate(baud, max_seconds, steps) for baud in (1_000_000, 4_000_000)}
    loop_only = measure(TARGET_HZ, 1_000_000, seconds, null_bus=True)
    no_wire = measure(TARGET_HZ, 1_000_000, seconds, wire_timing=False)
    figures = []
    for baud, r in at_125.items():
        mbps = baud // 1_000_000
        figures += [
            {"name": f"125 Hz @ {mbps} Mbps: achieved rate", "value": r["achieved_hz"], "unit": "Hz",
             "reference": f"125 Hz within 1 % ({r['overruns']} overruns, {r['skipped_slots']} of "
             f"{r['cycles'] + r['skipped_slots']} slots skipped)"},
            {"name": f"125 Hz @ {mbps} Mbps: period jitter p50/p99/max",
             "value": f"{r['jitter_p50_ms']:.3f}/{r['jitter_p99_ms']:.3f}/{r['jitter_max_ms']:.3f}",
             "unit": "ms", "reference": "p99 < 1 ms"},
            {"name": f"125 Hz @ {mbps} Mbps: CPU per cycle", "value": r["cpu_ms_per_cycle"], "unit": "ms",
             "reference": f"{100 * r['cpu_fraction']:.1f} % of a core (goal < 25 %)"},
        ]  # fmt: skip
    for baud, r in top.items():
        mbps = baud // 1_000_000
        figures += [
            {"name": f"highest sustained rate @ {mbps} Mbps", "value": float(r["rate_hz"]), "unit": "Hz",
             "reference": f"{100 * r['fraction_of_limit']:.0f} % of the {r['wire_limit_hz']:.0f} Hz wire limit "
             f"(goal >= 90 %); {100 * r['fraction_of_unpaced']:.0f} % of the {r['unpaced_hz']:.0f} Hz the "
             "emulated bus + SDK reach back-to-back"},
            {"name": f"max rate @ {mbps} Mbps: period jitter p50/p99/max",
             "value": f"{r['jitter_p50_ms']:.3f}/{r['jitter_p99_ms']:.3f}/{r['jitter_max_ms']:.3f}",
             "unit": "ms", "reference": f"achieved {r['achieved_hz']:.1f} Hz, CPU {100 * r['cpu_fraction']:.0f} %"},
        ]  # fmt: skip
    figures.append(
        {"name": "125 Hz, no bus: loop CPU per cycle", "value": loop_only["cpu_ms_per_cycle"], "unit": "ms",
         "reference": f"{100 * loop_only['cpu_fraction']:.1f} % of a core, mostly the spin before each deadline "
         f"(adaptive window, ended at {loop_only['spin_window_ms']:.2f} ms); the rest of the CPU above is "
         "the bus: encoding, the poll around each reply's due time, decoding"}
    )  # fmt: skip
    figures.append(
        {"name": "125 Hz, emulator without wire timing: jitter p50/p99/max",
         "value": f"{no_wire['jitter_p50_ms']:.3f}/{no_wire['jitter_p99_ms']:.3f}/{no_wire['jitter_max_ms']:.3f}",
         "unit": "ms", "reference": f"achieved {no_wire['achieved_hz']:.2f} Hz, {no_wire['overruns']} overruns, "
         f"CPU {100 * no_wire['cpu_fraction']:.0f} %"}
    )  # fmt: skip
    load = f"{load_before:.2f} -> {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores"
    figures.append({"name": "machine load (1-min average) during the run", "value": load, "unit": "",
                    "reference": "the figures above assume an otherwise idle machine"})  # fmt: skip
    return {
        "load": load,
        "figures": figures, "at_125_hz": at_125, "highest": top, "loop_only": loop_only, "no_wire_timing": no_wire,
    }  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    result = run(quick=args.quick)
    print("| figure | value | reference |\n|---|---|---|")
    for f in result["figures"]:
        value = f"{f['value']:.4g}" if isinstance(f["value"], float) else f["value"]
        print(f"| {f['name']} | {value} {f['unit']} | {f['reference']} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
