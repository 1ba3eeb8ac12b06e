"""Real-time scheduling (Linux SCHED_FIFO) and short garbage-collector pauses for the loops that must meet deadlines.

Under load a normal-priority thread waits a scheduler tick or more behind other work; measured on the
project's 2-core VM at load 8, 40-70 % of 150-200 Hz cycles then finish late, against 1-3 % with
SCHED_FIFO (benchmarks/bench_playback.py). A SCHED_FIFO thread runs before every normal one, and the
kernel's RT throttling (``/proc/sys/kernel/sched_rt_runtime_us``) still leaves normal tasks 5 % of each
second. It needs root or CAP_SYS_NICE (or an ``rtprio`` limit); without them the thread stays as it was
and the caller is told why. Threads started while it is on inherit the policy.
"""

from __future__ import annotations

import gc
import os
from collections.abc import Iterator
from contextlib import contextmanager

HOST_PRIORITY = 20  # the playback loop: above every normal task, below the kernel's IRQ threads (50)
EMULATOR_PRIORITY = 30  # the emulated servos answer before the host polls again, even on one core


def enter_realtime(priority: int = HOST_PRIORITY) -> tuple[str | None, tuple[int, int] | None]:
    """Switch the calling thread to SCHED_FIFO at ``priority``.

    Returns (why it could not, or None; the previous (policy, priority) to restore, or None)."""
    if not hasattr(os, "sched_setscheduler"):
        return "real-time scheduling needs Linux (os.sched_setscheduler)", None
    try:
        previous = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        return "not permitted: SCHED_FIFO needs root, CAP_SYS_NICE or an rtprio limit (ulimit -r)", None
    except OSError as error:
        return f"SCHED_FIFO priority {priority} refused: {error.strerror or error}", None
    return None, previous


def leave_realtime(previous: tuple[int, int] | None) -> None:
    """Put the calling thread back to the (policy, priority) :func:`enter_realtime` returned."""
    if previous is not None:
        policy, priority = previous
        os.sched_setscheduler(0, policy, os.sched_param(priority))


@contextmanager
def realtime_scheduling(enabled: bool, priority: int = HOST_PRIORITY) -> Iterator[str | None]:
    """SCHED_FIFO for the calling thread inside the block when ``enabled``; yields None when it is on,
    else why not (``"off"`` when not asked for); the previous policy is restored on the way out."""
    if not enabled:
        yield "off"
        return
    problem, previous = enter_realtime(priority)
    try:
        yield problem
    finally:
        leave_realtime(previous)


def is_realtime() -> bool:
    """True when the calling thread runs SCHED_FIFO or SCHED_RR."""
    policy = getattr(os, "sched_getscheduler", lambda pid: 0)(0)
    return policy in (getattr(os, "SCHED_FIFO", -1), getattr(os, "SCHED_RR", -1))


@contextmanager
def short_collector_pauses() -> Iterator[None]:
    """Collect once, then keep every object alive now out of the garbage collector's later passes.

    A full (generation 2) collection walks every object the process holds: in ``keyrobot demo`` (synth,
    retarget and the dry-run in one process, 125,000 objects) one took 97 ms on a quiet machine, and under
    load it held the playback loop longer than the 100 ms bus watchdog. Frozen objects are never walked, so
    the collections during the stream see only what the stream allocates. The collector stays on.
    """
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()
