"""Suite-wide settings: headless rendering (pygame's dummy video driver, matplotlib's Agg backend)."""

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")
