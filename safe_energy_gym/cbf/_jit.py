"""numba JIT of the per-tick math: the same Python functions, compiled (no second copy of any formula).

``njit`` compiles a function with numba (``cache=True``: compiled once per machine, then loaded from
``__pycache__``). ``SAFE_ENERGY_GYM_JIT=0`` in the environment runs every such function as plain Python
instead (debugging, coverage, or a platform without numba wheels): the same results, slower.
"""

from __future__ import annotations

import os

#: True when the per-tick functions run as plain Python (SAFE_ENERGY_GYM_JIT=0).
DISABLED = os.environ.get("SAFE_ENERGY_GYM_JIT", "1").strip() == "0"


def njit(*args, **kwargs):
    """``numba.njit(cache=True, nogil=True, ...)``, or the identity when :data:`DISABLED`. Use as
    ``@njit`` or ``@njit(...)``."""
    if DISABLED:
        if len(args) == 1 and callable(args[0]) and not kwargs:
            return args[0]
        return lambda f: f
    import numba

    opts = {"cache": True, "nogil": True, **kwargs}
    if len(args) == 1 and callable(args[0]) and not kwargs:
        return numba.njit(**opts)(args[0])
    return numba.njit(*args, **opts)


__all__ = ["DISABLED", "njit"]
