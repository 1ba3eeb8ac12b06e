"""Why a playback stopped, and the process exit code for each reason (the one place they are defined)."""

from __future__ import annotations

from enum import IntEnum, StrEnum


class ExitCode(IntEnum):
    """Exit codes of ``keyrobot play``."""

    COMPLETED = 0
    USAGE = 2
    GATE_REFUSED = 3
    COMM_LOSS = 4
    HARDWARE_ERROR = 5
    TRACKING_ERROR = 6
    OVER_TEMPERATURE = 7
    SIGINT = 130
    SIGTERM = 143


class StopReason(StrEnum):
    """Why the stream ended; every value maps to one :class:`ExitCode`."""

    COMPLETED = "completed"
    COMM_LOSS = "comm_loss"
    WATCHDOG = "watchdog"
    HARDWARE_ERROR = "hardware_error"
    TRACKING_ERROR = "tracking_error"
    OVER_TEMPERATURE = "over_temperature"
    SIGINT = "sigint"
    SIGTERM = "sigterm"

    @property
    def exit_code(self) -> ExitCode:
        """The process exit code that reports this reason."""
        return _EXIT_CODES[self]


_EXIT_CODES = {
    StopReason.COMPLETED: ExitCode.COMPLETED,
    StopReason.COMM_LOSS: ExitCode.COMM_LOSS,
    StopReason.WATCHDOG: ExitCode.COMM_LOSS,
    StopReason.HARDWARE_ERROR: ExitCode.HARDWARE_ERROR,
    StopReason.TRACKING_ERROR: ExitCode.TRACKING_ERROR,
    StopReason.OVER_TEMPERATURE: ExitCode.OVER_TEMPERATURE,
    StopReason.SIGINT: ExitCode.SIGINT,
    StopReason.SIGTERM: ExitCode.SIGTERM,
}

EXIT_CODES_EPILOG = """exit codes:
  0    the motion completed (last frame held, then the --on-stop policy)
  2    bad input, or no TTY to confirm on and no --yes
  3    gate refused (no passing dry-run report for this motion and robot config),
       or the servos on the bus are not the configured ones
  4    communication lost (--max-comm-failures consecutive failed cycles, the port failed
       or is busy, or a servo's bus watchdog tripped: no packet reached it in time)
  5    a servo reported a hardware error (overload, overheating, voltage, ...)
  6    tracking error above its threshold
  7    a servo over its temperature limit
  130  interrupted (Ctrl-C / SIGINT)
  143  terminated (SIGTERM)
every stop runs the --on-stop policy and flushes the telemetry log."""
