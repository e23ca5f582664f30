"""Record an evaluation episode as GIF (imageio + Pillow) or MP4 (imageio + imageio-ffmpeg)."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import TYPE_CHECKING

from .deps import MissingDependencyError
from .envs import make_env
from .storage import write_bytes_atomic

if TYPE_CHECKING:
    from .evaluate import Agent

FORMATS = ("gif", "mp4")


def check_video_deps(fmt: str) -> None:
    """Raise :class:`MissingDependencyError` naming the install that enables ``fmt``."""
    if importlib.util.find_spec("imageio") is None:
        raise MissingDependencyError('video needs imageio: pip install imageio (or "safe-energy-gym[plot]")')
    if fmt == "gif" and importlib.util.find_spec("PIL") is None:
        raise MissingDependencyError("GIF video needs Pillow: pip install pillow")
    if fmt == "mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        raise MissingDependencyError("MP4 video needs imageio-ffmpeg: pip install imageio-ffmpeg (or use --video-format gif)")


def record_video(agent: Agent, filter_name: str, mass: float, seed: int, path: Path, fmt: str = "gif",
                 backend: str | None = None, every: int = 2) -> Path:
    """Run one episode at ``mass`` with ``filter_name`` in ``rgb_array`` mode and write every ``every``-th frame."""
    import imageio.v3 as iio

    from .evaluate import run_episode

    check_video_deps(fmt)
    cfg = agent.config
    env = make_env(cfg.env_id, cfg.constraint, filter_name, backend or cfg.backend, cfg.mass_range,
                   render_mode="rgb_array", tally=False)
    frames: list = []
    try:
        run_episode(agent, env, mass, seed, frames=frames)
        fps = env.unwrapped.metadata.get("render_fps", 50) / every
    finally:
        env.close()
    frames = frames[::every]
    if fmt == "gif":
        data = iio.imwrite("<bytes>", frames, extension=".gif", duration=1000.0 / fps, loop=0)
    else:
        data = iio.imwrite("<bytes>", frames, extension=".mp4", fps=fps)
    write_bytes_atomic(Path(path), data)
    return Path(path)
