"""Playback timing on the emulated bus with wire timing on: rate, period jitter, CPU per cycle.

20 servos, goal positions sync-written and present positions read every cycle (health once a
second, one group read in each of two or three cycles in place of their position reads, and a cycle
that starts late leaving its read out, as in playback; the table counts those shed reads), at 125 Hz,
and the highest rate that is
*sustained* at 1 Mbps and 4 Mbps (return delay 0): at most 1 % of cycles finish after their
deadline (the next slot's start) and at most 0.1 % of slots are skipped, with no comm error.

Beside it, in the same run and against the same emulated bus: the back-to-back rate (no
deadlines) of playback's split cycle, and a plain dynamixel-sdk loop as a user would write it by
hand (GroupSyncWrite + GroupSyncRead, and GroupSyncWrite + fastSyncRead, paced with
``time.sleep`` to absolute deadlines), with its own back-to-back and sustained rates under the same
rule. The wire-time limit is computed from the packet sizes in ``shared/facts/dynamixel.md``.

With ``KEYROBOT_PORT`` set (a real bus; ``KEYROBOT_ROBOT``, default op3; ``KEYROBOT_BAUD``, default
the config's) the same rates are measured on it as well, torque off, the goals being the pose the
servos hold (docs/hardware.md). CPU is ``time.process_time`` of this process (the emulator runs in
its own) per cycle. Run: ``python benchmarks/bench_playback.py [--quick]``.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

SERVOS = 20
TARGET_HZ = 125.0
MAX_LATE_FRACTION = 0.01  # of cycles finishing after their deadline
MAX_SKIPPED_FRACTION = 0.001  # of slots
# the search for the highest sustained rate, as fractions of the back-to-back rate (descending)
SEARCH_FRACTIONS = (1.0, 0.97, 0.93, 0.88, 0.80, 0.70, 0.55, 0.40)
REFINE_STEPS = 3
# X-series control table (e-Manual), as a hand-written loop names them
ADDR_TORQUE_ENABLE, ADDR_GOAL_POSITION, ADDR_PRESENT_POSITION = 64, 116, 132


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


def wire_limit_hz(servos: int, baud: int, fast_read: bool = True, return_delay_us: float = 0.0) -> float:
    """Cycles per second the wire allows for one sync write + one position read (10 bits/byte),
    each servo's return delay added to the read."""
    write = 14 + servos * 5
    replies = 8 + servos * 8 if fast_read else servos * 15
    read = 14 + servos + replies
    return 1.0 / (10.0 * (write + read) / baud + servos * return_delay_us * 1e-6)


def sustained(result: dict[str, Any]) -> bool:
    """The strict rule: achieved within 1 % of target, at most 1 % of cycles late (finished after
    their deadline), at most 0.1 % of slots skipped, no comm error."""
    slots = result["cycles"] + result["skipped_slots"]
    return (
        result["cycles"] > 0
        and abs(result["achieved_hz"] / result["rate_hz"] - 1.0) < 0.01
        and result["overruns"] <= MAX_LATE_FRACTION * result["cycles"]
        and result["skipped_slots"] <= MAX_SKIPPED_FRACTION * slots
        and result["comm_errors"] == 0
    )


def highest_sustained(measure_at: Callable[[float], dict[str, Any]], ceiling_hz: float) -> dict[str, Any]:
    """The highest rate :func:`sustained` holds: down from ``ceiling_hz`` in the steps of
    :data:`SEARCH_FRACTIONS` to the first that holds, then bisected up towards the step above."""
    tried: list[dict[str, Any]] = []
    good: dict[str, Any] | None = None
    above: float | None = None
    for fraction in SEARCH_FRACTIONS:
        result = measure_at(float(math.floor(ceiling_hz * fraction)))
        tried.append(result)
        if sustained(result):
            good = result
            break
        above = result["rate_hz"]
    if good is not None and above is not None:
        low, high = good["rate_hz"], above
        for _ in range(REFINE_STEPS):
            middle = float(math.floor((low + high) / 2))
            if middle <= low:
                break
            result = measure_at(middle)
            tried.append(result)
            if sustained(result):
                low, good = middle, result
            else:
                high = middle
    best = good if good is not None else max(tried, key=lambda r: r["achieved_hz"])  # "sustained" says which
    return {**best, "sustained": good is not None, "tried": tried}


@contextmanager
def bench_emulator(
    baud: int, servos: int = SERVOS, wire_timing: bool = True, realtime: bool = False
) -> Iterator[tuple[str, Any]]:
    """An emulated bus of ``servos`` XM430-W350 (wire timing on by default; SCHED_FIFO with ``realtime``):
    its port and the config."""
    from keyrobot.dynamixel.emulator import emulated_bus
    from keyrobot.robot_config import load_robot_config

    with tempfile.TemporaryDirectory() as folder:
        config = load_robot_config(write_config(Path(folder), servos, baud))
        with emulated_bus(config, wire_timing=wire_timing, realtime=realtime) as emulator:
            yield emulator.port, config


@contextmanager
def open_stream_bus(port: str, config: Any, baud: int | None = None, hardware: bool = False) -> Iterator[Any]:
    """An open DynamixelBus on ``port``. On the emulator: configured, goals at zero, torque on. On a
    real bus (``hardware``): verified only, torque left off (no EEPROM write, nothing moves)."""
    from keyrobot.dynamixel.bus import DynamixelBus

    bus = DynamixelBus(port, config, baud=baud)
    bus.open()
    try:
        bus.verify()
        if not hardware:
            bus.configure()
            bus.write_goal_positions(np.zeros(len(config.joint_names)))
            bus.set_torque(True)
        yield bus
    finally:
        bus.close(torque_off=not hardware)


@contextmanager
def open_bench_bus(baud: int, servos: int = SERVOS, wire_timing: bool = True) -> Iterator[tuple[Any, Any]]:
    """An emulated bus of ``servos`` servos (wire timing on by default), an open, torqued DynamixelBus on it."""
    with bench_emulator(baud, servos, wire_timing) as (port, config), open_stream_bus(port, config) as bus:
        yield bus, config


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


def stream(
    bus: Any,
    config: Any,
    rate_hz: float,
    seconds: float,
    centre: np.ndarray | None = None,
    amplitude: float = 0.3,
) -> dict[str, Any]:
    """Stream a sine (``amplitude`` rad around ``centre``) for ``seconds`` at ``rate_hz`` through the
    playback loop on an open ``bus``; the timing figures of the run."""
    from keyrobot.playback.clock import DeadlineClock
    from keyrobot.playback.monitor import Monitor, MonitorLimits
    from keyrobot.playback.signals import StopFlag
    from keyrobot.playback.streamer import LoopSettings, Streamer
    from keyrobot.playback.telemetry import Telemetry
    from keyrobot.playback.trajectory import CommandStream

    joints = len(config.joint_names)
    n = int(seconds * rate_hz) + 1
    t = np.arange(n) / rate_hz
    middle = np.zeros(joints) if centre is None else centre
    q = middle + amplitude * np.sin(2 * np.pi * 0.5 * t[:, None] + np.arange(joints)[None, :])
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
        "achieved_hz": s.achieved_rate_hz,
        "jitter_p50_ms": s.jitter_p50_ms,
        "jitter_p99_ms": s.jitter_p99_ms,
        "jitter_max_ms": s.jitter_max_ms,
        "skipped_slots": s.skipped_slots,
        "shed_reads": s.shed_reads,
        "overruns": s.overruns,
        "comm_errors": s.comm_errors,
        "cycles": s.cycles,
        "cpu_ms_per_cycle": 1e3 * cpu / max(s.cycles, 1),
        "cpu_fraction": cpu / wall,
        "spin_window_ms": clock.spin_ns / 1e6,
    }


def measure(
    rate_hz: float, baud: int, seconds: float, null_bus: bool = False, wire_timing: bool = True
) -> dict[str, Any]:
    """:func:`stream` on a fresh emulated bus (or, with ``null_bus``, on :class:`NullBus`: the loop's
    own cost only)."""
    opened = open_null_bus(baud) if null_bus else open_bench_bus(baud, wire_timing=wire_timing)
    with opened as (bus, config):
        return {**stream(bus, config, rate_hz, seconds), "baud": baud}


def back_to_back_rate(bus: Any, seconds: float) -> float:
    """Cycles per second of goals + position read with no deadlines, the way the playback loop talks
    to the bus (prepared goals sent with the read request): what the bus allows this host."""
    q = np.zeros(len(bus.joints))

    def cycle() -> None:
        bus.send_goals(bus.prepare_goals(q), read_positions=True)
        bus.collect_positions()

    for _ in range(20):
        cycle()
    cycles, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds or cycles < 100:
        cycle()
        cycles += 1
    return cycles / elapsed


def sdk_loop(
    port_name: str, baud: int, ids: list[int], *, fast: bool, rate_hz: float | None, seconds: float,
    hardware: bool = False,
) -> dict[str, Any]:  # fmt: skip
    """A plain dynamixel-sdk loop as a user writes it by hand: GroupSyncWrite of the goals, then
    GroupSyncRead (``txRxPacket``) or ``fastSyncRead`` of the present positions, paced by
    ``time.sleep`` to absolute deadlines (``rate_hz``; None: back to back). Torque is switched on for
    the run on the emulator; on a real bus (``hardware``) it stays off and the goals are the pose read
    at the start, so nothing moves."""
    import dynamixel_sdk as sdk

    port, packets = sdk.PortHandler(port_name), sdk.PacketHandler(2.0)
    if not port.openPort() or not port.setBaudRate(baud):
        raise RuntimeError(f"dynamixel-sdk could not open {port_name} at {baud} bps")
    writer = sdk.GroupSyncWrite(port, packets, ADDR_GOAL_POSITION, 4)
    reader = sdk.GroupSyncRead(port, packets, ADDR_PRESENT_POSITION, 4)
    for servo in ids:
        reader.addParam(servo)
    read = reader.fastSyncRead if fast else reader.txRxPacket
    try:
        for _ in range(5):  # a reply still in flight from the last user of the port is dropped
            port.clearPort()
            if reader.txRxPacket() == sdk.COMM_SUCCESS:
                break
        else:
            raise RuntimeError(f"dynamixel-sdk: no sync read reply from {ids} on {port_name}")
        centre = np.array([reader.getData(servo, ADDR_PRESENT_POSITION, 4) for servo in ids])
        if not hardware:
            centre[:] = 2048
            for servo in ids:
                packets.write1ByteTxRx(port, servo, ADDR_TORQUE_ENABLE, 1)
        amplitude = 0.0 if hardware else 0.3 * 4096 / (2 * np.pi)
        period = 1.0 / rate_hz if rate_hz else 0.0
        count = int(seconds * rate_hz) if rate_hz else 10**9
        cycles = late = errors = 0
        start = time.perf_counter()
        deadline = start + period
        while cycles < count:
            goals = centre + amplitude * np.sin(2 * np.pi * 0.5 * cycles * period + np.arange(len(ids)))
            writer.clearParam()
            for servo, goal in zip(ids, goals.astype(int).tolist(), strict=True):
                writer.addParam(servo, [sdk.DXL_LOBYTE(sdk.DXL_LOWORD(goal)), sdk.DXL_HIBYTE(sdk.DXL_LOWORD(goal)),
                                        sdk.DXL_LOBYTE(sdk.DXL_HIWORD(goal)), sdk.DXL_HIBYTE(sdk.DXL_HIWORD(goal))])  # fmt: skip
            writer.txPacket()
            if read() != sdk.COMM_SUCCESS:
                errors += 1
            else:
                present = [reader.getData(servo, ADDR_PRESENT_POSITION, 4) for servo in ids]
                assert len(present) == len(ids)
            cycles += 1
            now = time.perf_counter()
            if not rate_hz:
                if now - start >= seconds and cycles >= 100:
                    break
                continue
            if now > deadline:
                late += 1
            else:
                time.sleep(deadline - now)
            deadline += period
        elapsed = time.perf_counter() - start
    finally:
        if not hardware:
            for servo in ids:
                packets.write1ByteTxRx(port, servo, ADDR_TORQUE_ENABLE, 0)
        port.closePort()
    return {
        "rate_hz": rate_hz or 0.0,
        "achieved_hz": cycles / elapsed,
        "cycles": cycles,
        "overruns": late,
        "skipped_slots": 0,  # a hand-written loop skips nothing: it runs late and catches up
        "comm_errors": errors,
    }


def rates_on_bus(port: str, config: Any, baud: int, seconds: float, hardware: bool = False) -> dict[str, Any]:
    """Back-to-back and strictly sustained rates on one bus: the playback loop (split cycle, fast
    sync read where the firmware has it) and the plain SDK loops, all at ``baud``."""
    from keyrobot.dynamixel.joints import resolve_joints

    servos = len(config.joint_names)
    delay = 0.0 if not hardware else float(config.bus.return_delay_us)
    ids = [joint.servo_id for joint in resolve_joints(config)]
    with open_stream_bus(port, config, baud, hardware) as bus:
        centre = bus.read_present_positions() if hardware else None
        amplitude = 0.0 if hardware else 0.3
        ours_b2b = back_to_back_rate(bus, seconds / 2)
        ours = highest_sustained(lambda rate: stream(bus, config, rate, seconds, centre, amplitude), ours_b2b)
        fast = bool(bus.fast_read)
    out: dict[str, Any] = {
        "baud": baud, "servos": servos, "return_delay_us": delay,
        "wire_limit_hz": wire_limit_hz(servos, baud, fast, delay),
        "back_to_back_hz": ours_b2b, "highest": ours,
    }  # fmt: skip
    for name, fast_read in (("sdk_sync_read", False), ("sdk_fast_sync_read", True)):
        b2b = sdk_loop(port, baud, ids, fast=fast_read, rate_hz=None, seconds=seconds / 2, hardware=hardware)
        top = highest_sustained(
            lambda rate, f=fast_read: sdk_loop(
                port, baud, ids, fast=f, rate_hz=rate, seconds=seconds, hardware=hardware
            ),
            b2b["achieved_hz"],
        )
        out[name] = {
            "back_to_back_hz": b2b["achieved_hz"], "highest": top,
            "wire_limit_hz": wire_limit_hz(servos, baud, fast_read, delay),
        }  # fmt: skip
    return out


def realtime_rates(baud: int, seconds: float) -> dict[str, Any] | None:
    """The playback loop's back-to-back and strictly sustained rates with host and emulator at SCHED_FIFO
    (``play --realtime``, ``keyrobot.realtime``), beside the normal-priority ones; None where not permitted."""
    from keyrobot.realtime import realtime_scheduling

    # the setup before (the SDK's register writes busy-wait for their replies) stays at normal priority, as
    # in play: a spinning SCHED_FIFO thread would keep the kernel's tty worker from delivering them
    with (
        bench_emulator(baud, realtime=True) as (port, config),
        open_stream_bus(port, config, baud) as bus,
        realtime_scheduling(True) as why_not,
    ):
        if why_not is not None:
            return None
        b2b = back_to_back_rate(bus, seconds / 2)
        top = highest_sustained(lambda rate: stream(bus, config, rate, seconds), b2b)
    return {"baud": baud, "back_to_back_hz": b2b, "highest": top,
            "wire_limit_hz": wire_limit_hz(len(config.joint_names), baud)}  # fmt: skip


def realtime_figures(label: str, r: dict[str, Any], normal: dict[str, Any]) -> list[dict[str, Any]]:
    """Table row of one :func:`realtime_rates` result, beside the normal-priority search of the same baud."""
    top, b2b, limit = r["highest"], r["back_to_back_hz"], r["wire_limit_hz"]
    rate = top["rate_hz"] if top["sustained"] else 0.0
    before = normal["highest"]["rate_hz"] if normal["highest"]["sustained"] else 0.0
    return [
        {"name": f"{label}: highest sustained rate, playback loop at SCHED_FIFO (play --realtime)",
         "value": _sustained_text(top), "unit": "Hz",
         "reference": f"{100 * rate / b2b:.0f} % of its {b2b:,.0f} Hz back-to-back (goal >= 95 %), "
         f"{100 * rate / limit:.0f} % of the wire limit; normal priority in the same run: "
         f"{_sustained_text(normal['highest'])} Hz" + (f" ({rate / before:.2f}x)" if rate and before else "")
         + f"; at {top['rate_hz']:,.0f} Hz {top['overruns']} of {top['cycles']} cycles late"},
    ]  # fmt: skip


def _sustained_text(top: dict[str, Any]) -> str:
    """What a search found: the rate, or 'none' with the lowest rate it tried."""
    if top["sustained"]:
        return f"{top['rate_hz']:,.0f}"
    return f"none down to {min(r['rate_hz'] for r in top['tried']):,.0f}"


def rate_figures(label: str, r: dict[str, Any]) -> list[dict[str, Any]]:
    """Table rows for one :func:`rates_on_bus` result (``label`` names the bus and baud)."""
    ours, limit, b2b = r["highest"], r["wire_limit_hz"], r["back_to_back_hz"]
    rate = ours["rate_hz"] if ours["sustained"] else 0.0
    shown = f"{100 * rate / b2b:.0f} % of back-to-back (goal >= 95 %), {100 * rate / limit:.0f} % of the wire limit"
    rows = [
        {"name": f"{label}: back-to-back rate, playback's split cycle", "value": b2b, "unit": "Hz",
         "reference": f"{100 * b2b / limit:.0f} % of the {limit:,.0f} Hz wire limit"},
        {"name": f"{label}: highest sustained rate, playback loop", "value": _sustained_text(ours), "unit": "Hz",
         "reference": (shown if ours["sustained"] else "no rate tried was sustained")
         + f"; at {ours['rate_hz']:,.0f} Hz {ours['overruns']} of {ours['cycles']} cycles late, "
         f"{ours['skipped_slots']} slots skipped, {ours.get('shed_reads', 0)} position reads shed by late cycles, "
         f"jitter p99 {ours.get('jitter_p99_ms', float('nan')):.3f} ms"},
    ]  # fmt: skip
    for key, what in (("sdk_sync_read", "GroupSyncRead"), ("sdk_fast_sync_read", "fastSyncRead")):
        sdk = r[key]
        top, sdk_b2b, sdk_limit = sdk["highest"], sdk["back_to_back_hz"], sdk["wire_limit_hz"]
        sdk_rate = top["rate_hz"] if top["sustained"] else 0.0
        ratio = f"{rate / sdk_rate:.2f}x" if rate and sdk_rate else "n/a"
        rows.append(
            {"name": f"{label}: plain SDK loop, GroupSyncWrite + {what}: back-to-back / highest sustained",
             "value": f"{sdk_b2b:,.0f} / {_sustained_text(top)}", "unit": "Hz",
             "reference": f"sustained {100 * sdk_rate / sdk_b2b:.0f} % of its back-to-back, "
             f"{100 * sdk_rate / sdk_limit:.0f} % of its {sdk_limit:,.0f} Hz wire limit; "
             f"playback loop's sustained rate / this: {ratio}"}
        )  # fmt: skip
    return rows


def hardware_rates(seconds: float) -> dict[str, Any] | None:
    """:func:`rates_on_bus` on the real bus named by ``KEYROBOT_PORT``, or None when it is not set."""
    port = os.environ.get("KEYROBOT_PORT")
    if not port:
        return None
    from keyrobot.robot_config import load_robot_config

    config = load_robot_config(os.environ.get("KEYROBOT_ROBOT", "op3"))
    baud = int(os.environ.get("KEYROBOT_BAUD", config.bus.baud))
    return {"port": port, **rates_on_bus(port, config, baud, seconds, hardware=True)}


def median_trial(rate_hz: float, baud: int, seconds: float, trials: int) -> dict[str, Any]:
    """:func:`measure` ``trials`` times; the trial with the median p99 jitter (other tenants of a shared
    machine make single runs noisy), with every trial kept under ``trials``."""
    runs = sorted((measure(rate_hz, baud, seconds) for _ in range(trials)), key=lambda r: r["jitter_p99_ms"])
    return {**runs[len(runs) // 2], "trials": runs}


def run(quick: bool = False) -> dict[str, Any]:
    """Every playback figure; ``quick`` shortens the runs (a smoke test)."""
    load_before = os.getloadavg()[0]
    seconds = 2.0 if quick else 10.0
    point_seconds = 1.0 if quick else 3.0
    trials = 1 if quick else 3
    at_125 = {baud: median_trial(TARGET_HZ, baud, seconds, trials) for baud in (1_000_000, 4_000_000)}
    rates = {}
    for baud in (1_000_000, 4_000_000):
        with bench_emulator(baud) as (port, config):
            rates[baud] = rates_on_bus(port, config, baud, point_seconds)
    realtime = {baud: realtime_rates(baud, point_seconds) for baud in (1_000_000, 4_000_000)}
    hardware = hardware_rates(point_seconds)
    loop_only = measure(TARGET_HZ, 1_000_000, seconds, null_bus=True)
    no_wire = measure(TARGET_HZ, 1_000_000, seconds, wire_timing=False)
    figures = []
    for baud, r in at_125.items():
        mbps = baud // 1_000_000
        figures += [
            {"name": f"125 Hz @ {mbps} Mbps: achieved rate", "value": r["achieved_hz"], "unit": "Hz",
             "reference": f"125 Hz within 1 % ({r['overruns']} late cycles, {r['skipped_slots']} of "
             f"{r['cycles'] + r['skipped_slots']} slots skipped)"},
            {"name": f"125 Hz @ {mbps} Mbps: period jitter p50/p99/max",
             "value": f"{r['jitter_p50_ms']:.3f}/{r['jitter_p99_ms']:.3f}/{r['jitter_max_ms']:.3f}",
             "unit": "ms", "reference": "p99 < 1 ms"},
            {"name": f"125 Hz @ {mbps} Mbps: CPU per cycle", "value": r["cpu_ms_per_cycle"], "unit": "ms",
             "reference": f"{100 * r['cpu_fraction']:.1f} % of a core (goal < 25 %)"},
        ]  # fmt: skip
    for baud, r in rates.items():
        figures += rate_figures(f"{baud // 1_000_000} Mbps, emulated bus", r)
        if realtime[baud] is not None:
            figures += realtime_figures(f"{baud // 1_000_000} Mbps, emulated bus", realtime[baud], r)
    if hardware is not None:
        figures += rate_figures(f"{hardware['baud'] / 1e6:g} Mbps, real bus {hardware['port']}", hardware)
    figures.append(
        {"name": "125 Hz, no bus: loop CPU per cycle", "value": loop_only["cpu_ms_per_cycle"], "unit": "ms",
         "reference": f"{100 * loop_only['cpu_fraction']:.1f} % of a core, mostly the spin before each deadline "
         f"(adaptive window, ended at {loop_only['spin_window_ms']:.2f} ms); the rest of the CPU above is "
         "the bus: encoding, the poll around each reply's due time, decoding"}
    )  # fmt: skip
    figures.append(
        {"name": "125 Hz, emulator without wire timing: jitter p50/p99/max",
         "value": f"{no_wire['jitter_p50_ms']:.3f}/{no_wire['jitter_p99_ms']:.3f}/{no_wire['jitter_max_ms']:.3f}",
         "unit": "ms", "reference": f"achieved {no_wire['achieved_hz']:.2f} Hz, {no_wire['overruns']} late cycles, "
         f"CPU {100 * no_wire['cpu_fraction']:.0f} %"}
    )  # fmt: skip
    load = f"{load_before:.2f} -> {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores"
    figures.append({"name": "machine load (1-min average) during the run", "value": load, "unit": "",
                    "reference": "the figures above assume an otherwise idle machine"})  # fmt: skip
    return {
        "load": load, "rule": {"max_late_fraction": MAX_LATE_FRACTION, "max_skipped_fraction": MAX_SKIPPED_FRACTION},
        "figures": figures, "at_125_hz": at_125, "rates": rates, "realtime_rates": realtime, "hardware": hardware,
        "loop_only": loop_only,
        "no_wire_timing": no_wire,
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
