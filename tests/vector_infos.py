"""Comparing the info dicts of two vector envs (native vs SyncVectorEnv of scalar envs), for the vector tests."""

from __future__ import annotations

import numpy as np

TOL = 1e-12
#: added to scalar envs' infos at the time limit once rl_zoo3 is imported in the process (its gym patch
#: replaces gymnasium's TimeLimit); the native vector env has no such wrapper
RL_ZOO_KEYS = ("TimeLimit.truncated", "_TimeLimit.truncated")


def assert_infos_equal(a, b, path="info"):
    """Same keys, masks and values (to TOL for floats; object arrays element by element)."""
    b = {k: v for k, v in b.items() if k not in RL_ZOO_KEYS}
    assert set(a) == set(b), f"{path}: keys differ: {set(a) ^ set(b)}"
    for k, vb in b.items():
        va = a[k]
        if isinstance(vb, dict):
            assert_infos_equal(va, vb, f"{path}[{k!r}]")
        elif vb.dtype == object:
            for x, y in zip(va, vb, strict=True):
                if isinstance(y, np.ndarray):
                    np.testing.assert_allclose(x, y, rtol=0, atol=TOL, err_msg=f"{path}[{k!r}]")
                else:
                    assert x == y, f"{path}[{k!r}]: {x!r} != {y!r}"
        else:
            assert va.shape == vb.shape and va.dtype == vb.dtype, f"{path}[{k!r}]: {va.dtype}{va.shape} vs {vb.dtype}{vb.shape}"
            np.testing.assert_allclose(va.astype(float), vb.astype(float), rtol=0, atol=TOL, err_msg=f"{path}[{k!r}]")
