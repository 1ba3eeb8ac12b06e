"""The one exception hierarchy of keyrobot.

Every leaf is also the matching built-in exception, so callers that do not know
keyrobot can still catch a ``ValueError`` or a ``ConnectionError``. Each class
carries the process exit code the command-line interface uses for it.
"""

from __future__ import annotations


class KeyrobotError(Exception):
    """Base of every error keyrobot raises on purpose."""

    exit_code: int = 2


class InputError(KeyrobotError, ValueError):
    """Bad user input: a file, field or argument outside what is allowed (exit 2)."""


class ConfigError(InputError):
    """A robot configuration or scenario file is malformed or out of range."""


class MotionFormatError(InputError):
    """A motion file does not follow the motion schema."""


class ReportFormatError(InputError):
    """A dry-run report file is malformed."""


class PlanningError(InputError):
    """The key-pose planner cannot satisfy the scenario (e.g. a target out of reach)."""


class RetargetError(InputError):
    """A character motion cannot be mapped onto the robot as configured."""


class CommError(KeyrobotError, ConnectionError):
    """The servo bus did not answer as expected (no status packet, CRC, timeout)."""

    exit_code = 4


class PortLostError(CommError):
    """The serial port itself failed (adapter unplugged, the other end closed): nothing on it answers."""


class PortBusyError(CommError):
    """The serial port is held by another program (another ``keyrobot play``, a terminal, ...)."""


class ServoHardwareError(KeyrobotError, RuntimeError):
    """A servo latched a hardware error (overload, overheating, voltage, ...)."""

    exit_code = 5


class ServoMismatchError(KeyrobotError, RuntimeError):
    """The servos on the bus are not the ones the robot configuration names."""

    exit_code = 3


class GateRefusedError(KeyrobotError, PermissionError):
    """Playback refused: no passing dry-run report bound to this motion and robot."""

    exit_code = 3


class UnsafeMotionError(KeyrobotError, RuntimeError):
    """The dry-run found the motion unsafe (exit 1: the report is still written)."""

    exit_code = 1
