"""Dynamixel bus cycle cost: sync write of 20 goals + (fast) sync read of 20 positions.

Through the real SDK, pyserial, a pseudo-terminal and the emulator process:
- wire timing off: the host-side cost of one cycle (total, and total minus the emulator's own
  packet-handling time = host Python + SDK + syscalls + process wake-ups);
- wire timing on at 1 and 4 Mbps with return delay 0: the achieved cycle against the wire-time
  limit of the facts sheet (bytes x 10 / baud);
- each with the plain calls (write, then read) and, for fast reads, the playback loop's split
  cycle (goals and read request in one write, the next goals prepared while the bus works);
  beside them, at 1 and 4 Mbps, the same cycle written with the plain dynamixel-sdk by hand.

On a shared 2-core machine the pty figures move with the load (each side needs a core to wake on
time, and the kernel's pty worker a third moment); the loopback figure does not depend on scheduling.

Usage: ``python benchmarks/bench_dynamixel.py [--quick]``.
"""

from __future__ import annotations

import multiprocessing
import os
import statistics
import sys
import time
import tty
from typing import Any

import numpy as np

from keyrobot.dynamixel.bus import DynamixelBus
from keyrobot.dynamixel.emulator import ServoSetup, emulated_bus
from keyrobot.dynamixel.joints import op3_joints

SERVOS = 20
# bytes on the wire per cycle for 20 servos and 4-byte positions (facts sheet: no stuffing)
SYNC_WRITE_BYTES = 14 + SERVOS * 5
SYNC_READ_BYTES = 14 + SERVOS + SERVOS * 15
FAST_READ_BYTES = 14 + SERVOS + 8 + SERVOS * 8


def wire_limit_ms(baud: int, fast: bool) -> float:
    """Wire time of one cycle [ms] at ``baud`` with return delay 0 (10 bits per byte)."""
    nbytes = SYNC_WRITE_BYTES + (FAST_READ_BYTES if fast else SYNC_READ_BYTES)
    return nbytes * 10 / baud * 1e3


def measure(port: str, baud: int, *, fast: bool, cycles: int, split: bool = False) -> dict[str, float]:
    """Run ``cycles`` write+read cycles; per-cycle wall times [ms]. ``split``: the playback loop's
    way (goals prepared ahead, sent with the read request in one write, read collected after)."""
    joints = op3_joints()
    with DynamixelBus(port, joints, baud=baud, fast_read=fast) as bus:
        bus.set_torque(True)
        q = np.zeros(SERVOS)

        def plain() -> None:
            bus.write_goal_positions(q)
            bus.read_present_positions()

        prepared = [bus.prepare_goals(q)]

        def playback_way() -> None:
            bus.send_goals(prepared[0], read_positions=True)
            prepared[0] = bus.prepare_goals(q)  # the next cycle's goals, while the bus works
            bus.collect_positions()

        cycle = playback_way if split else plain
        for _ in range(20):  # warm up (caches, first packets)
            cycle()
        times = []
        for k in range(cycles):
            q[:] = 0.2 * np.sin(0.01 * k)
            t0 = time.perf_counter()
            cycle()
            times.append((time.perf_counter() - t0) * 1e3)
        retries = bus.stats.retries
    times.sort()
    return {
        "mean_ms": statistics.fmean(times),
        "median_ms": statistics.median(times),
        "p99_ms": times[int(0.99 * (len(times) - 1))],
        "retries": float(retries),
    }


def measure_sdk(port_name: str, baud: int, *, fast: bool, cycles: int) -> dict[str, float]:
    """The same cycle written with the plain dynamixel-sdk (GroupSyncWrite, then GroupSyncRead's
    ``txRxPacket`` or ``fastSyncRead``) as a user would by hand; per-cycle wall times [ms]."""
    import dynamixel_sdk as sdk

    port, packets = sdk.PortHandler(port_name), sdk.PacketHandler(2.0)
    if not port.openPort() or not port.setBaudRate(baud):
        raise RuntimeError(f"dynamixel-sdk could not open {port_name} at {baud} bps")
    ids = list(range(1, SERVOS + 1))
    writer = sdk.GroupSyncWrite(port, packets, 116, 4)  # Goal Position
    reader = sdk.GroupSyncRead(port, packets, 132, 4)  # Present Position
    for servo in ids:
        reader.addParam(servo)
    read = reader.fastSyncRead if fast else reader.txRxPacket
    times, errors = [], 0
    try:
        for k in range(cycles + 20):
            goal = 2048 + int(130 * np.sin(0.01 * k))
            t0 = time.perf_counter()
            writer.clearParam()
            for servo in ids:
                writer.addParam(servo, [sdk.DXL_LOBYTE(sdk.DXL_LOWORD(goal)), sdk.DXL_HIBYTE(sdk.DXL_LOWORD(goal)),
                                        sdk.DXL_LOBYTE(sdk.DXL_HIWORD(goal)), sdk.DXL_HIBYTE(sdk.DXL_HIWORD(goal))])  # fmt: skip
            writer.txPacket()
            if read() == sdk.COMM_SUCCESS:
                [reader.getData(servo, 132, 4) for servo in ids]
            else:
                errors += 1
            if k >= 20:  # warm-up cycles are not timed
                times.append((time.perf_counter() - t0) * 1e3)
    finally:
        port.closePort()
    times.sort()
    return {
        "mean_ms": statistics.fmean(times),
        "median_ms": statistics.median(times),
        "errors": float(errors),
    }


class LoopbackSerial:
    """A stand-in for the pyserial port that answers through an in-process emulator, instantly.

    Timing a cycle through it measures the host's own work (bus layer + SDK packet code + parsing)
    without the pty, the second process or the scheduler; the emulator's share is timed apart.
    """

    def __init__(self, setups: list[ServoSetup]) -> None:
        from keyrobot.dynamixel.emulator.server import BusServer

        self.server = BusServer(setups)
        self.pending = bytearray()
        self.emulator_s = 0.0

    def write(self, data: Any) -> int:
        t0 = time.perf_counter()
        for packet in self.server.parser.feed(bytes(data)):
            for _, raw in self.server.handle(packet, time.monotonic()):
                self.pending += raw
        self.emulator_s += time.perf_counter() - t0
        return len(data)

    def read(self, n: int) -> bytes:
        out = bytes(self.pending[:n])
        del self.pending[:n]
        return out

    @property
    def in_waiting(self) -> int:
        return len(self.pending)

    def reset_input_buffer(self) -> None:
        self.pending.clear()

    def close(self) -> None:
        pass


def measure_loopback(fast: bool, cycles: int) -> dict[str, float]:
    """Host work per write+read cycle with instant replies [ms] (median), and the emulator's share."""
    setups = [ServoSetup(i, baud=1_000_000, return_delay_us=0) for i in range(1, SERVOS + 1)]
    bus = DynamixelBus("/dev/null", op3_joints(), baud=1_000_000, fast_read=fast)
    loop = LoopbackSerial(setups)
    port = bus._transport._port  # the benchmark reaches inside on purpose: swap the serial device
    port.ser, port.is_open, port.baudrate, port.tx_time_per_byte = loop, True, 1_000_000, 0.01
    bus._transport.is_open = True
    q = np.zeros(SERVOS)
    times = []
    for k in range(cycles + 20):
        loop.emulator_s = 0.0
        t0 = time.perf_counter()
        bus.write_goal_positions(q)
        bus.read_present_positions()
        if k >= 20:
            times.append((time.perf_counter() - t0 - loop.emulator_s) * 1e3)
    return {"host_median_ms": statistics.median(times), "host_mean_ms": statistics.fmean(times)}


def _echo(master: int, count: int) -> None:
    """Child process: send every byte that arrives on the pty master straight back (polling)."""
    echoed = 0
    while echoed < count:
        try:
            data = os.read(master, 64)
        except BlockingIOError:
            continue
        os.write(master, data)
        echoed += len(data)


def pty_round_trip_us(count: int) -> dict[str, float]:
    """Round trip of one byte through a pseudo-terminal to a second process and back [us], both
    sides polling: the floor the emulated bus adds to every cycle, whatever the baud."""
    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    os.set_blocking(master, False)
    child = multiprocessing.get_context("fork").Process(target=_echo, args=(master, count))
    child.start()
    fd = os.open(os.ttyname(slave), os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    times = []
    try:
        for _ in range(count):
            t0 = time.perf_counter()
            os.write(fd, b"\x55")
            while True:
                try:
                    if os.read(fd, 1):
                        break
                except BlockingIOError:
                    if time.perf_counter() - t0 > 0.5:
                        break
            times.append((time.perf_counter() - t0) * 1e6)
            time.sleep(0.0005)
    finally:
        child.join(timeout=2)
        if child.is_alive():
            child.kill()
        for descriptor in (fd, master, slave):
            os.close(descriptor)
    return {"median_us": statistics.median(times), "p90_us": float(np.percentile(times, 90))}


def run(quick: bool = False) -> dict[str, Any]:
    """Measure the cycle costs; returns ``{"figures": [...], "details": {...}}``."""
    cycles = 300 if quick else 3000
    figures: list[dict[str, Any]] = []
    details: dict[str, Any] = {}
    setups = [ServoSetup(i, baud=1_000_000, return_delay_us=0) for i in range(1, SERVOS + 1)]
    for fast in (False, True):
        label = "fast sync read" if fast else "sync read"
        m = measure_loopback(fast, cycles)
        details[f"loopback_{'fast' if fast else 'sync'}"] = m
        figures.append({"name": f"host work per cycle, {label} (loopback, median)", "value": m["host_median_ms"],
                        "unit": "ms", "reference": "goal < 1 ms; bus + SDK + parsing, no pty or second process"})  # fmt: skip
    with emulated_bus(setups, wire_timing=False) as emu:
        for fast, split in ((False, False), (True, False), (True, True)):
            emu.busy(reset=True)
            m = measure(emu.port, 1_000_000, fast=fast, cycles=cycles, split=split)
            busy, _ = emu.busy()
            emulator_ms = busy / (cycles + 20) * 1e3
            label = ("playback's split cycle" if split else "fast sync read") if fast else "sync read"
            m["emulator_ms"] = emulator_ms
            m["host_ms"] = m["median_ms"] - emulator_ms
            details[f"no_wire_{'split' if split else 'fast' if fast else 'sync'}"] = m
            figures.append({"name": f"cycle, wire timing off, {label} (median)", "value": m["median_ms"],
                            "unit": "ms", "reference": f"mean {m['mean_ms']:.3f}, p99 {m['p99_ms']:.3f} ms"})  # fmt: skip
            figures.append({"name": f"cycle minus emulator time, {label} (median)", "value": m["host_ms"],
                            "unit": "ms", "reference": f"host + pty + wake-ups (emulator {emulator_ms:.3f} ms/cycle)"})  # fmt: skip
    for baud in (1_000_000, 4_000_000):
        setups = [ServoSetup(i, baud=baud, return_delay_us=0) for i in range(1, SERVOS + 1)]
        with emulated_bus(setups, wire_timing=True) as emu:
            for fast, split in ((False, False), (True, False), (True, True)):
                m = measure(emu.port, baud, fast=fast, cycles=max(100, cycles // 5), split=split)
                limit = wire_limit_ms(baud, fast)
                label = ("playback's split cycle" if split else "fast sync read") if fast else "sync read"
                details[f"wire_{baud}_{'split' if split else 'fast' if fast else 'sync'}"] = {
                    **m,
                    "wire_limit_ms": limit,
                }
                figures.append({"name": f"cycle at {baud / 1e6:g} Mbps, {label} (median)", "value": m["median_ms"],
                                "unit": "ms", "reference": f"wire limit {limit:.2f} ms ({1e3 / limit:.0f} Hz); "
                                f"achieved {1e3 / m['median_ms']:.0f} Hz; mean {m['mean_ms']:.2f} ms"})  # fmt: skip
            for fast in (False, True):
                m = measure_sdk(emu.port, baud, fast=fast, cycles=max(100, cycles // 5))
                limit = wire_limit_ms(baud, fast)
                label = "GroupSyncRead.fastSyncRead" if fast else "GroupSyncRead.txRxPacket"
                details[f"wire_{baud}_sdk_{'fast' if fast else 'sync'}"] = {**m, "wire_limit_ms": limit}
                figures.append({"name": f"cycle at {baud / 1e6:g} Mbps, plain SDK: GroupSyncWrite + {label} (median)",
                                "value": m["median_ms"], "unit": "ms",
                                "reference": f"wire limit {limit:.2f} ms; achieved {1e3 / m['median_ms']:.0f} Hz; "
                                f"mean {m['mean_ms']:.2f} ms; {m['errors']:.0f} failed reads"})  # fmt: skip
    rtt = pty_round_trip_us(200 if quick else 1000)
    details["pty_round_trip"] = rtt
    figures.append({"name": "pseudo-terminal round trip, 1 byte, both ends polling (median)",
                    "value": rtt["median_us"] / 1e3, "unit": "ms",
                    "reference": f"p90 {rtt['p90_us'] / 1e3:.3f} ms; paid once per cycle on the emulated bus, "
                    "no wire time in it"})  # fmt: skip
    return {"figures": figures, "details": details}


def main(argv: list[str]) -> int:
    """Print the figures as a table."""
    result = run(quick="--quick" in argv)
    print("| figure | value | reference |\n|---|---|---|")
    for f in result["figures"]:
        print(f"| {f['name']} | {f['value']:.3f} {f['unit']} | {f['reference']} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
