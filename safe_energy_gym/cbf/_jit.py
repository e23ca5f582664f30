"""numba JIT of the per-tick math: the same Python functions, compiled (no second copy of any formula).

``njit`` compiles a function with numba (``cache=True``: compiled once per machine, then loaded from
``__pycache__``). ``SAFE_ENERGY_GYM_JIT=0`` in the environment runs every such function as plain Python
instead (debugging, coverage, or a platform without numba wheels): the same results, slower.

numba keys a cached function on the stamp (mtime, size) of its own file only, so a compiled caller keeps the
old code of a callee in another file after that file is edited. The compiled files call each other (the
vector env's step calls the filter kernels, the filters call the models' terms), so on import this module
gives every file of :data:`COMPILED_FILES` the newest stamp among them (:func:`align_cache_stamps`): an
edit of any of them recompiles all of their caches (slower once, never stale). A read-only install is left
alone (its files do not change).
"""

from __future__ import annotations

import os

#: True when the per-tick functions run as plain Python (SAFE_ENERGY_GYM_JIT=0).
DISABLED = os.environ.get("SAFE_ENERGY_GYM_JIT", "1").strip() == "0"

#: every file of the package with ``@njit`` functions (relative to the package; a test checks the list)
COMPILED_FILES = ("cbf/braking.py", "cbf/kernels_arm.py", "cbf/kernels_pendulum.py", "cbf/qp2.py",
                  "cbf/sampled/kernels.py", "envs/vector_kernels.py", "models/arm.py", "models/chain.py",
                  "models/compiled.py", "models/interval.py", "models/kernels.py", "models/pendulum.py")


def align_cache_stamps(paths) -> bool:
    """Set the mtime of each of ``paths`` to the newest among them; True if any was changed. Missing or
    read-only files are left alone (no error)."""
    try:
        stamps = [os.stat(p).st_mtime for p in paths]
    except OSError:
        return False
    newest = max(stamps, default=0.0)
    changed = False
    for p, t in zip(paths, stamps, strict=True):
        if t < newest:
            try:
                os.utime(p, (newest, newest))
                changed = True
            except OSError:
                pass
    return changed


_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if not DISABLED:
    align_cache_stamps([os.path.join(_ROOT, f) for f in COMPILED_FILES])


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


__all__ = ["COMPILED_FILES", "DISABLED", "align_cache_stamps", "njit"]
