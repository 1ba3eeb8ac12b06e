"""What a failing serial port raises, turned into the typed errors of :mod:`keyrobot.errors`.

pyserial raises ``SerialException`` (an ``OSError``), the termios calls behind it raise
``termios.error`` (not an ``OSError``), and a plain ``os.read``/``os.write`` raises ``OSError``.
Once one of them comes from an open port, the port is gone (adapter unplugged, the emulator
stopped, the pty closed): every later transaction would fail the same way, so none is retried.
"""

from __future__ import annotations

import errno
import termios

from keyrobot.errors import PortBusyError, PortLostError

PORT_ERRORS: tuple[type[BaseException], ...] = (OSError, termios.error)


def _reason(error: BaseException) -> str:
    if isinstance(error, termios.error) and len(error.args) == 2:
        return f"[Errno {error.args[0]}] {error.args[1]}"
    return str(error) or type(error).__name__


def port_lost(port: str, what: str, error: BaseException) -> PortLostError:
    """The error for a port that failed during ``what`` (e.g. ``"SYNC_WRITE goal_position"``)."""
    return PortLostError(
        f"port '{port}' failed during {what}: {_reason(error)}: the USB adapter was unplugged or the "
        "bus at the other end went away (the emulator stopped); nothing on this port answers any more"
    )


def open_failure(port: str, error: BaseException) -> PortLostError | PortBusyError:
    """The error for a port that could not be opened: busy (held by another program) or absent."""
    text = _reason(error)
    if "exclusively lock" in text or getattr(error, "errno", None) == errno.EBUSY:
        return PortBusyError(
            f"port '{port}' is busy: another program holds it (another `keyrobot play` or `scan`, a "
            "terminal, the Dynamixel Wizard); stop it first, two masters on one bus corrupt each other"
        )
    return PortLostError(f"cannot open port '{port}': {text}")
