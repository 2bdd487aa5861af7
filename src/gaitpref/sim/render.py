"""Offscreen video of a recorded trajectory, from a camera that follows the robot."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from gaitpref.robot.model import load_model

WIDTH, HEIGHT = 320, 240


def render_frames(record: dict[str, np.ndarray], fps: int = 25, width: int = WIDTH,
                  height: int = HEIGHT) -> list[np.ndarray]:
    model = load_model()
    data = mujoco.MjData(model)
    dt = float(record["dt"])
    every = max(1, int(round(1.0 / (fps * dt))))
    option = mujoco.MjvOption()
    renderer = mujoco.Renderer(model, height=height, width=width)
    # shadows, reflections and skybox cost ~10x in software GL for nothing a viewer needs
    for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION,
                 mujoco.mjtRndFlag.mjRND_SKYBOX):
        renderer.scene.flags[flag] = False
    frames = []
    try:
        for qpos in record["qpos"][::every]:
            data.qpos[:] = qpos
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera="track", scene_option=option)
            frames.append(renderer.render().copy())
    finally:
        renderer.close()
    return frames


def render_video(record: dict[str, np.ndarray], path: Path, fps: int = 25) -> Path:
    import imageio.v2 as imageio

    path = Path(path)
    frames = render_frames(record, fps=fps)
    tmp = path.with_name(path.stem + ".tmp.mp4")
    with imageio.get_writer(tmp, fps=fps, codec="libx264", quality=6, macro_block_size=16,
                            ffmpeg_log_level="error", pixelformat="yuv420p") as writer:
        for frame in frames:
            writer.append_data(frame)
    tmp.replace(path)
    return path
