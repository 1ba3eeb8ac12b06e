"""``python -m keyrobot.dynamixel.emulator FD``: the emulator process started by :class:`EmulatedBus`.

FD is one end of a socket pair; the first message on it is ``(setups, wire_timing, physics, plant, realtime)``,
then the pty path goes back and control messages follow (see :mod:`.server`).
"""

from __future__ import annotations

import sys
from multiprocessing.connection import Connection

from keyrobot.dynamixel.emulator.server import serve


def main(argv: list[str]) -> int:
    """Serve on the connection at file descriptor ``argv[0]`` until told to stop."""
    conn = Connection(int(argv[0]))
    setups, wire_timing, physics, plant, realtime = conn.recv()
    serve(conn, setups, wire_timing, physics, plant, realtime)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
