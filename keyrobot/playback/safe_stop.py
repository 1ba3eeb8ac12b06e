"""What happens on every stop: the ``hold`` and ``relax`` policies.

``hold`` keeps the last commanded pose with torque on (the default: a humanoid that goes
limp falls). ``relax`` ramps to a safe pose within the velocity limits, then switches
torque off. Both disarm the bus watchdog first (so a held pose is not cut by it), and both
are best effort: a failing bus must not stop the remaining servos from being made safe. When the
port itself failed (``PortLostError``) every step is still tried, fails at once, and the outcome
says so in one note (``port_lost``): the caller reports that stop as a communication loss.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from keyrobot.errors import InputError, KeyrobotError, PortLostError
from keyrobot.playback.bus_protocol import ServoBus
from keyrobot.playback.clock import REAL_TIME, TimeSource
from keyrobot.playback.ramp import plan_ramp, stream_ramp

POLICIES = ("hold", "relax")


@dataclass(frozen=True)
class StopOutcome:
    """Which policy ran, whether it fully succeeded, whether torque is still on, notes, and the port
    failure that kept it from reaching the servos ("" when the port worked)."""

    policy: str
    ok: bool
    torque_on: bool
    detail: str
    port_lost: str = ""


class _Notes(list[str]):
    """What went wrong during a stop; a failed port is noted once, with every step it blocked."""

    def __init__(self) -> None:
        super().__init__()
        self.lost: PortLostError | None = None
        self.blocked: list[str] = []

    def failed(self, what: str, error: BaseException) -> None:
        if isinstance(error, PortLostError):
            self.lost = self.lost or error
            self.blocked.append(what)
        else:
            self.append(f"sending {what} failed: {error}")

    def text(self) -> str:
        notes = list(self)
        if self.lost is not None:
            notes.insert(0, f"could not send {', '.join(dict.fromkeys(self.blocked))}: {self.lost}")
        return "; ".join(notes)


def safe_pose(robot_config: Any, first_frame: np.ndarray) -> np.ndarray:
    """The pose ``relax`` ramps to [rad]: config ``[playback] safe_pose`` (joint -> rad), else the first frame.

    Joints the config's table leaves out take the motion's first frame.
    """
    table = robot_config.section("playback").get("safe_pose") if hasattr(robot_config, "section") else None
    pose = np.array(first_frame, dtype=float)
    if not table:
        return pose
    if not isinstance(table, dict):
        raise InputError("[playback] safe_pose must be a table of joint = radians")
    names = tuple(robot_config.joint_names)
    for name, value in table.items():
        if name not in names:
            raise InputError(
                f"[playback] safe_pose names unknown joint '{name}' (joints: {', '.join(names)})"
            )
        pose[names.index(name)] = float(value)
    return np.clip(pose, robot_config.lower, robot_config.upper)


def _try(notes: _Notes, what: str, action: Callable[[], Any]) -> bool:
    try:
        action()
        return True
    except (KeyrobotError, OSError) as error:
        notes.failed(what, error)
        return False


def _per_joint(
    bus: ServoBus, robot_config: Any, notes: _Notes, what: str, action: Callable[[str], Any]
) -> bool:
    """Repeat an all-servo action joint by joint, so one missing servo does not leave the others as they
    were (not when the port itself failed: then no joint can be reached)."""
    if notes.lost is not None:
        return False
    failed = []
    for name in robot_config.joint_names:
        try:
            action(name)
        except PortLostError as error:
            notes.failed(what, error)
            return False
        except (KeyrobotError, OSError):
            failed.append(name)
        except (TypeError, AttributeError):  # a bus without per-joint calls: nothing more can be done
            return False
    if len(failed) == len(robot_config.joint_names):
        notes.append(f"sending {what} failed on every joint")
    elif failed:
        notes.append(f"sending {what} failed on {', '.join(failed)}; done on the others")
    return not failed


def _disarm_watchdog(bus: ServoBus, robot_config: Any, notes: _Notes) -> bool:
    if _try(notes, "the watchdog disarm", lambda: bus.set_watchdog(0)):
        return True
    write = getattr(bus, "write_register", None)
    return write is not None and _per_joint(
        bus, robot_config, notes, "the watchdog disarm", lambda name: write(name, "bus_watchdog", 0)
    )


def _torque_off(bus: ServoBus, robot_config: Any, notes: _Notes) -> bool:
    if _try(notes, "torque off", lambda: bus.set_torque(False)):
        return True
    return _per_joint(
        bus,
        robot_config,
        notes,
        "torque off",
        lambda name: bus.set_torque(False, joints=[name]),  # type: ignore[call-arg]
    )


def execute_stop(
    policy: str,
    bus: ServoBus,
    last_commanded: np.ndarray,
    robot_config: Any,
    first_frame: np.ndarray,
    rate_hz: float,
    spin_ns: int,
    time_source: TimeSource = REAL_TIME,
) -> StopOutcome:
    """Run ``policy`` from the last commanded pose; never raises for bus errors (they go in ``detail``)."""
    if policy not in POLICIES:
        raise InputError(f"unknown stop policy '{policy}': choose one of {', '.join(POLICIES)}")
    notes = _Notes()
    ok = _disarm_watchdog(bus, robot_config, notes)
    if policy == "hold":
        ok &= _try(notes, "the held pose", lambda: bus.write_goal_positions(last_commanded))
        detail = notes.text() or "holding the last commanded pose, torque on"
        return StopOutcome("hold", ok, True, detail, str(notes.lost or ""))
    target = safe_pose(robot_config, first_frame)
    ramp = plan_ramp(last_commanded, target, robot_config, rate_hz)
    outcome = stream_ramp(bus, ramp, spin_ns, on_error=lambda m: None, time_source=time_source)
    if outcome.port_lost is not None:
        notes.failed("the ramp to the safe pose", outcome.port_lost)
        ok = False
    elif outcome.comm_errors:
        notes.append(f"{outcome.comm_errors} of {outcome.cycles} ramp writes failed")
        ok = False
    ok &= _torque_off(bus, robot_config, notes)
    detail = notes.text() or f"ramped to the safe pose in {ramp.duration_s:.2f} s, torque off"
    return StopOutcome("relax", ok, not ok, detail, str(notes.lost or ""))
