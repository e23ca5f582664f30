"""Rendering for the envs: a tiny anti-aliased numpy rasterizer and a lazy pygame window.

``render_mode="rgb_array"`` needs numpy only. ``render_mode="human"`` imports pygame when the env is
built (``pip install pygame``); on a machine without a display set ``SDL_VIDEODRIVER=dummy``.

World coordinates are metres with y up; :class:`Canvas` maps a square world extent onto an
(H, W, 3) image. Every primitive blends with a coverage ``alpha = clip(r + 0.5 - d, 0, 1)`` from the
pixel centre's distance d (px) to the shape, which gives one pixel of anti-aliasing.
"""

from __future__ import annotations

import math
import os

import numpy as np

# Colours (RGB, 0-255).
WHITE = (255, 255, 255)
BLACK = (20, 20, 20)
GREY = (150, 150, 150)
LIGHT_GREY = (225, 225, 225)
SAFE_FILL = (214, 240, 214)
SAFE_EDGE = (40, 140, 60)
LIMIT = (200, 40, 40)
ROBOT = (40, 80, 170)
ROBOT_VIOLATING = (210, 50, 50)
TARGET = (240, 140, 0)

PYGAME_HINT = "render_mode='human' needs pygame: pip install pygame (or use render_mode='rgb_array')."


class Canvas:
    """An (size, size, 3) float image showing the world square ``extent = (x_min, x_max, y_min, y_max)``."""

    def __init__(self, size: int, extent: tuple[float, float, float, float], background=WHITE) -> None:
        self.size = int(size)
        x0, x1, y0, y1 = (float(v) for v in extent)
        self.x0, self.y1 = x0, y1
        self.scale = self.size / max(x1 - x0, y1 - y0)  # px per m
        self.img = np.empty((self.size, self.size, 3), dtype=np.float32)
        self.img[...] = np.asarray(background, dtype=np.float32)
        # pixel-centre coordinates (px), reused by every primitive
        self._cols = np.arange(self.size, dtype=np.float32) + 0.5
        self._rows = self._cols

    def copy(self) -> Canvas:
        """A canvas with the same geometry and a copy of the image (to draw a frame on a cached background)."""
        other = object.__new__(Canvas)
        other.__dict__.update(self.__dict__)
        other.img = self.img.copy()
        return other

    def px(self, x: float, y: float) -> tuple[float, float]:
        """World (m) -> pixel (col, row), continuous."""
        return (x - self.x0) * self.scale, (self.y1 - y) * self.scale

    def _window(self, c_lo: float, c_hi: float, r_lo: float, r_hi: float):
        n = self.size
        c0, c1 = max(math.floor(c_lo), 0), min(math.ceil(c_hi) + 1, n)
        r0, r1 = max(math.floor(r_lo), 0), min(math.ceil(r_hi) + 1, n)
        if c0 >= c1 or r0 >= r1:
            return None
        return r0, r1, c0, c1

    def _blend(self, win, alpha: np.ndarray, color) -> None:
        r0, r1, c0, c1 = win
        a = alpha[..., None]
        region = self.img[r0:r1, c0:c1]
        region *= 1.0 - a
        region += a * np.asarray(color, dtype=np.float32)

    def disc(self, x: float, y: float, radius_px: float, color) -> None:
        """Filled disc at world (x, y), radius in px."""
        cx, cy = self.px(x, y)
        r = float(radius_px)
        win = self._window(cx - r - 1, cx + r + 1, cy - r - 1, cy + r + 1)
        if win is None:
            return
        r0, r1, c0, c1 = win
        dx = self._cols[c0:c1][None, :] - cx
        dy = self._rows[r0:r1][:, None] - cy
        d = np.sqrt(dx * dx + dy * dy)
        self._blend(win, np.clip(r + 0.5 - d, 0.0, 1.0), color)

    def ring(self, x: float, y: float, radius_px: float, width_px: float, color) -> None:
        """Circle outline at world (x, y)."""
        cx, cy = self.px(x, y)
        r, hw = float(radius_px), 0.5 * float(width_px)
        win = self._window(cx - r - hw - 1, cx + r + hw + 1, cy - r - hw - 1, cy + r + hw + 1)
        if win is None:
            return
        r0, r1, c0, c1 = win
        dx = self._cols[c0:c1][None, :] - cx
        dy = self._rows[r0:r1][:, None] - cy
        d = np.abs(np.sqrt(dx * dx + dy * dy) - r)
        self._blend(win, np.clip(hw + 0.5 - d, 0.0, 1.0), color)

    def segment(self, xa: float, ya: float, xb: float, yb: float, width_px: float, color) -> None:
        """Thick line (a capsule of the given width, px) between two world points."""
        ax, ay = self.px(xa, ya)
        bx, by = self.px(xb, yb)
        hw = 0.5 * float(width_px)
        win = self._window(min(ax, bx) - hw - 1, max(ax, bx) + hw + 1, min(ay, by) - hw - 1, max(ay, by) + hw + 1)
        if win is None:
            return
        r0, r1, c0, c1 = win
        px_ = self._cols[c0:c1][None, :] - ax
        py_ = self._rows[r0:r1][:, None] - ay
        ex, ey = bx - ax, by - ay
        ee = ex * ex + ey * ey
        t = np.clip((px_ * ex + py_ * ey) / ee, 0.0, 1.0) if ee > 0 else np.zeros_like(px_ + py_)
        dx = px_ - t * ex
        dy = py_ - t * ey
        d = np.sqrt(dx * dx + dy * dy)
        self._blend(win, np.clip(hw + 0.5 - d, 0.0, 1.0), color)

    def rect(self, xa: float, ya: float, xb: float, yb: float, color) -> None:
        """Filled axis-aligned rectangle between two world corners."""
        ca, ra = self.px(min(xa, xb), max(ya, yb))
        cb, rb = self.px(max(xa, xb), min(ya, yb))
        win = self._window(ca - 1, cb + 1, ra - 1, rb + 1)
        if win is None:
            return
        r0, r1, c0, c1 = win
        cols = self._cols[c0:c1][None, :]
        rows = self._rows[r0:r1][:, None]
        ax_ = np.clip(np.minimum(cols - ca, cb - cols) + 0.5, 0.0, 1.0)
        ay_ = np.clip(np.minimum(rows - ra, rb - rows) + 0.5, 0.0, 1.0)
        self._blend(win, ax_ * ay_, color)

    def rect_outline(self, xa: float, ya: float, xb: float, yb: float, width_px: float, color) -> None:
        for p, q in (((xa, ya), (xb, ya)), ((xb, ya), (xb, yb)), ((xb, yb), (xa, yb)), ((xa, yb), (xa, ya))):
            self.segment(p[0], p[1], q[0], q[1], width_px, color)

    def wedge(self, x: float, y: float, radius_px: float, ang_lo: float, ang_hi: float, color) -> None:
        """Filled circular sector at world (x, y); angles (rad) measured from +y (up), positive towards +x."""
        cx, cy = self.px(x, y)
        r = float(radius_px)
        win = self._window(cx - r - 1, cx + r + 1, cy - r - 1, cy + r + 1)
        if win is None:
            return
        r0, r1, c0, c1 = win
        dx = self._cols[c0:c1][None, :] - cx
        dy = cy - self._rows[r0:r1][:, None]  # up is positive
        d = np.sqrt(dx * dx + dy * dy)
        ang = np.arctan2(dx, dy)
        inside = (ang >= ang_lo) & (ang <= ang_hi)
        alpha = np.clip(r + 0.5 - d, 0.0, 1.0) * inside
        self._blend(win, alpha, color)

    def hbar(self, value: float, limit: float, scale: float, y_px: float) -> None:
        """A horizontal gauge near the bottom: the value as a bar from the centre, the limit as a red tick.

        value, limit in the same unit; ``scale`` = px per unit; ``y_px`` the row of the bar.
        """
        n = self.size
        mid = 0.5 * n
        row0, row1 = int(y_px - 5), int(y_px + 5)
        self.img[row0:row1, int(0.1 * n):int(0.9 * n)] = np.asarray(LIGHT_GREY, dtype=np.float32)
        end = float(np.clip(mid + value * scale, 0.1 * n, 0.9 * n))
        a, b = sorted((mid, end))
        color = ROBOT_VIOLATING if value >= limit else ROBOT
        self.img[row0:row1, int(a):max(int(b), int(a) + 1)] = np.asarray(color, dtype=np.float32)
        tick = float(np.clip(mid + limit * scale, 0.1 * n, 0.9 * n - 2))
        self.img[row0 - 4:row1 + 4, int(tick):int(tick) + 2] = np.asarray(LIMIT, dtype=np.float32)
        self.img[row0 - 2:row1 + 2, int(mid)] = np.asarray(BLACK, dtype=np.float32)

    def to_uint8(self) -> np.ndarray:
        """The image as an (H, W, 3) uint8 array (a fresh array)."""
        return np.clip(self.img + 0.5, 0, 255).astype(np.uint8)


def check_pygame() -> None:
    """Raise ``DependencyNotInstalled`` naming ``pip install pygame`` if pygame is missing."""
    import importlib.util

    if importlib.util.find_spec("pygame") is None:
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled(PYGAME_HINT)


class HumanWindow:
    """A pygame window that shows (H, W, 3) uint8 frames at ``fps`` (pygame imported on first use)."""

    def __init__(self, title: str, fps: int) -> None:
        self.title = title
        self.fps = int(fps)
        self._pg = None
        self._screen = None
        self._clock = None

    def show(self, frame: np.ndarray) -> None:
        if self._screen is None:
            os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
            try:
                import pygame
            except ImportError as exc:  # pragma: no cover - checked at construction
                from gymnasium.error import DependencyNotInstalled

                raise DependencyNotInstalled(PYGAME_HINT) from exc
            try:
                pygame.display.init()  # display only: no audio (pygame.init would open ALSA)
                self._screen = pygame.display.set_mode((frame.shape[1], frame.shape[0]))
            except pygame.error as exc:
                raise RuntimeError(
                    f"render_mode='human': pygame could not open a window ({exc}). On a machine without a "
                    "display set the environment variable SDL_VIDEODRIVER=dummy, or use render_mode='rgb_array'."
                ) from exc
            pygame.display.set_caption(self.title)
            self._clock = pygame.time.Clock()
            self._pg = pygame
        pg = self._pg
        pg.event.pump()
        surf = pg.surfarray.make_surface(np.ascontiguousarray(np.transpose(frame, (1, 0, 2))))
        self._screen.blit(surf, (0, 0))
        pg.display.flip()
        self._clock.tick(self.fps)

    def close(self) -> None:
        if self._pg is not None:
            self._pg.display.quit()
        self._pg = self._screen = self._clock = None
