"""Suite-wide settings: headless rendering (pygame's dummy video driver, matplotlib's Agg backend) and
deterministic property tests.

Hypothesis runs derandomized with no example database by default (profile "deterministic"): the suite
gives the same result on every run and every fresh clone. ``HYPOTHESIS_PROFILE=explore pytest`` runs
the property tests with fresh random examples (and the local database) to look for new edge cases.
"""

import os

from hypothesis import settings

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")

settings.register_profile("deterministic", derandomize=True, database=None, print_blob=True)
settings.register_profile("explore", derandomize=False, max_examples=1000)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "deterministic"))
