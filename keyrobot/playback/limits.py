"""The ranges of the playback settings, shared by :func:`~keyrobot.playback.play` and the command line."""

from __future__ import annotations

# Command rate [Hz]: the servos' bus watchdog (100 ms on the shipped robot) needs a goal write at
# least every half of it (20 Hz), and one 20-servo Sync Write + Fast Sync Read cycle takes about
# 1 ms at 4 Mbps (1000 Hz). The dry-run streams at the same rates.
RATE_RANGE_HZ = (20.0, 1000.0)
# How long the last frame is held before the stop policy [s]; the log is allocated for it up front.
HOLD_LAST_RANGE_S = (0.0, 60.0)
