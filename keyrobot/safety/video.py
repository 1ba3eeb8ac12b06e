"""Off-screen MP4 of a dry-run (``MUJOCO_GL=egl`` on a headless machine) and the passive viewer."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from keyrobot.errors import InputError

if TYPE_CHECKING:
    from keyrobot.safety.api import DryRun

FPS = 30
WIDTH, HEIGHT = 640, 480


def video_available() -> str:
    """Empty when MP4 output works, else what is missing."""
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return "MP4 output needs the 'imageio-ffmpeg' package (pip install imageio-ffmpeg)"
    return ""


def offscreen_renderer(model: mujoco.MjModel) -> tuple[mujoco.Renderer, mujoco.MjvCamera]:
    """A WIDTH x HEIGHT off-screen renderer and the videos' camera, set for software (llvmpipe) rendering:
    no shadows nor reflections (5x per frame) and no multisampling (24 -> 8 ms per frame at 640 x 480,
    measured on the 2-core CI-class VM; the edges are not smoothed). The model is left as it was."""
    samples = int(model.vis.quality.offsamples)
    model.vis.quality.offsamples = 0  # read when the renderer creates its framebuffer
    try:
        renderer = mujoco.Renderer(model, HEIGHT, WIDTH)
    finally:
        model.vis.quality.offsamples = samples
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
    camera = mujoco.MjvCamera()
    camera.distance, camera.elevation, camera.azimuth = 1.2, -15.0, 140.0
    return renderer, camera


def _frames(run: DryRun):
    """Yield RGB frames (H, W, 3) at ``FPS`` replaying the recorded states."""
    model = run.scene.model
    data = mujoco.MjData(model)
    renderer, camera = offscreen_renderer(model)
    t = run.trace.t
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, run.scene.base_body)
    try:
        for time in np.arange(t[0], t[-1], 1.0 / FPS):
            row = min(int(np.searchsorted(t, time)), len(t) - 1)
            data.qpos[:] = run.trace.qpos[row]
            mujoco.mj_forward(model, data)
            camera.lookat[:] = data.subtree_com[base]
            renderer.update_scene(data, camera)
            yield renderer.render()
    finally:
        renderer.close()


def write_video(run: DryRun, path: str | Path) -> Path:
    """Render the run off-screen to an MP4 at ``FPS`` frames per second; raises ``InputError`` if unavailable."""
    missing = video_available()
    if missing:
        raise InputError(f"cannot write {path}: {missing}")
    import imageio_ffmpeg

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames = _frames(run)
    try:
        first = next(frames)  # fails here, before ffmpeg starts, when there is no OpenGL context
    except (mujoco.FatalError, RuntimeError) as error:
        raise InputError(
            f"off-screen rendering failed ({error}); on a headless machine set MUJOCO_GL=egl"
        ) from None
    writer = imageio_ffmpeg.write_frames(str(path), (WIDTH, HEIGHT), fps=FPS, macro_block_size=16, quality=6)
    writer.send(None)
    try:
        writer.send(np.ascontiguousarray(first))
        for frame in frames:
            writer.send(np.ascontiguousarray(frame))
    finally:
        writer.close()
    return path


def view(run: DryRun) -> None:
    """Replay the recorded run in MuJoCo's passive viewer (needs a display)."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) and os.name != "nt":
        raise InputError("--view needs a display (no DISPLAY/WAYLAND_DISPLAY); use --video out.mp4 instead")
    import time

    import mujoco.viewer

    model = run.scene.model
    data = mujoco.MjData(model)
    with mujoco.viewer.launch_passive(model, data) as viewer:
        start = time.monotonic()
        for row in range(0, len(run.trace.t), max(1, round(1 / (FPS * run.trace.dt)))):
            if not viewer.is_running():
                break
            data.qpos[:] = run.trace.qpos[row]
            mujoco.mj_forward(model, data)
            viewer.sync()
            delay = (run.trace.t[row] - run.trace.t[0]) - (time.monotonic() - start)
            if delay > 0:
                time.sleep(delay)
