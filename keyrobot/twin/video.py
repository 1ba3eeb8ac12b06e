"""The twin on screen: an off-screen MP4 of its recorded states (``MUJOCO_GL=egl`` when headless).

The emulator records the world's ``qpos`` at 30 fps while it runs; rendering happens afterwards,
in the caller's process, so no frame is drawn inside the real-time loop.
"""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np

from keyrobot.errors import InputError
from keyrobot.safety.video import FPS, HEIGHT, WIDTH, offscreen_renderer, video_available


def display_missing() -> str:
    """Empty when a display exists for ``--view``, else why not."""
    if os.name == "nt" or os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return ""
    return "--view needs a display (no DISPLAY or WAYLAND_DISPLAY here); record with --video out.mp4 instead"


def write_twin_video(
    model: mujoco.MjModel, base_body: str, times: np.ndarray, qpos: np.ndarray, path: str | Path
) -> Path:
    """Render recorded states (``times`` (N,) [s], ``qpos`` (N, nq)) to an MP4 at ``FPS``."""
    missing = video_available()
    if missing:
        raise InputError(f"cannot write {path}: {missing}")
    if len(times) == 0:
        raise InputError(f"cannot write {path}: the twin recorded no states")
    import imageio_ffmpeg

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = mujoco.MjData(model)
    try:
        renderer, camera = offscreen_renderer(model)
    except (mujoco.FatalError, RuntimeError) as error:
        raise InputError(
            f"off-screen rendering failed ({error}); on a headless machine set MUJOCO_GL=egl"
        ) from None
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, base_body)
    writer = imageio_ffmpeg.write_frames(str(path), (WIDTH, HEIGHT), fps=FPS, macro_block_size=16, quality=6)
    writer.send(None)
    try:
        for t in np.arange(times[0], times[-1] + 1e-9, 1.0 / FPS):
            row = min(int(np.searchsorted(times, t)), len(times) - 1)
            data.qpos[:] = qpos[row]
            mujoco.mj_forward(model, data)
            camera.lookat[:] = data.subtree_com[base]
            renderer.update_scene(data, camera)
            writer.send(np.ascontiguousarray(renderer.render()))
    finally:
        writer.close()
        renderer.close()
    return path
