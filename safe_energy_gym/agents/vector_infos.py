"""Gymnasium's batched vector-env ``infos`` read env by env, without SB3: :func:`split_vector_infos` (all the
per-env dicts) and :func:`info_column` (one key, for every env: what each per-env dict holds for it).

A Gymnasium 1.x vector env returns one dict of per-env arrays with ``"_key"`` masks (nested for dict values
such as ``info["safety"]``); env ``i``'s own info holds ``key`` where ``infos["_key"][i]`` is True (or there is
no mask), with row ``i`` of a numpy array of ``num_envs`` rows (a numpy scalar as a Python scalar), a nested
dict split the same way, and any other value (e.g. a string) shared by every env. ``final_obs`` /
``final_info`` are left out (the SB3 adapter reads them itself).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["ADAPTER_KEYS", "info_column", "info_columns", "split_vector_infos", "to_python"]

#: keys of the batched infos that :func:`split_vector_infos` leaves out (the adapter reads them itself)
ADAPTER_KEYS = frozenset(("final_obs", "final_info"))


def to_python(value: Any) -> Any:
    """A numpy scalar as a Python scalar (``bool(np.True_)`` etc.); anything else unchanged."""
    return value.item() if isinstance(value, np.generic) else value


def split_vector_infos(infos: dict[str, Any], num_envs: int) -> list[dict[str, Any]]:
    """Gymnasium's batched ``infos`` (per-env arrays with ``_key`` masks) as ``num_envs`` per-env dicts.

    A key whose mask ``_key`` is present goes only to the envs where the mask is True; a numpy array with
    ``num_envs`` rows (an object array too) gives env i its row i; a nested dict is split the same way; any
    other value (e.g. a string) is given to every env. ``final_obs`` / ``final_info`` are left out (the
    adapter reads them itself).

    One pass over the keys converts each value to its per-env list of rows; when every present mask is all
    True (a step without resets: the common case) the per-env dicts are built at once from those lists
    (``dict(zip(keys, row))``), else key by key in the same order (the same dicts either way).
    """
    keys: list[str] = []
    columns: list[list] = []
    masks: list[list | None] = []
    every = True  # every mask present is all True, with one entry per env
    get = infos.get
    for key, value in infos.items():
        if key[:1] == "_" or key in ADAPTER_KEYS:
            continue
        rows: list
        if type(value) is np.ndarray and value.ndim == 1 and value.shape[0] == num_envs:
            rows = value.tolist()  # 1-D (the common case): Python scalars, in one call
        elif isinstance(value, dict):
            rows = split_vector_infos(value, num_envs)
        elif isinstance(value, np.ndarray) and value.ndim >= 1 and value.shape[0] == num_envs:
            rows = value.tolist() if value.ndim == 1 else list(value.copy())  # n-D: env i's row of a copy
        else:
            rows = [to_python(value)] * num_envs
        mask = get("_" + key)
        m: list | None = None
        if mask is not None:
            m = mask.tolist() if type(mask) is np.ndarray else list(mask)
            if every and not (len(m) == num_envs and all(m)):
                every = False
        keys.append(key)
        columns.append(rows)
        masks.append(m)
    if every:
        if not keys:
            return [{} for _ in range(num_envs)]
        return [dict(zip(keys, row)) for row in zip(*columns)]
    out: list[dict[str, Any]] = [{} for _ in range(num_envs)]
    for key, rows, m in zip(keys, columns, masks):
        if m is None:
            for d, row in zip(out, rows):
                d[key] = row
        else:
            for d, flag, row in zip(out, m, rows):
                if flag:
                    d[key] = row
    return out


def info_column(infos: dict[str, Any], key: str, num_envs: int, default: Any = None,
                sub: str | None = None) -> list | None:
    """``[split_vector_infos(infos, num_envs)[i].get(key, default) for i in range(num_envs)]`` without building
    the per-env dicts; with ``sub``, the entry ``sub`` of ``key``'s nested dict (``default`` where the env has
    no ``key`` or its ``key`` has no ``sub``).

    Only for values that are one Python scalar per env: a 1-D numpy array of ``num_envs`` entries or a shared
    non-array value. ``None`` where the value is of another kind (an n-D array, a dict where ``sub`` is not
    given, a non-dict where it is, an array or a mask of another length): the caller then reads the per-env
    dicts.
    """
    if sub is not None:
        columns = info_columns(infos, key, num_envs, ((sub, default),))
        return None if columns is None else columns[0]
    if key[:1] == "_" or key in ADAPTER_KEYS:
        return [default] * num_envs
    value = infos.get(key, _ABSENT)
    if value is _ABSENT:
        return [default] * num_envs
    if type(value) is np.ndarray:
        if value.ndim != 1 or value.shape[0] != num_envs:
            return None
        rows = value.tolist()
    elif isinstance(value, (dict, np.ndarray)):
        return None
    else:
        rows = [to_python(value)] * num_envs
    flags = _flags(infos.get("_" + key), num_envs)
    if flags is None:
        return rows
    return [row if flag else default for row, flag in zip(rows, flags)] if flags else None


def info_columns(infos: dict[str, Any], key: str, num_envs: int,
                 subs: tuple[tuple[str, Any], ...]) -> list[list] | None:
    """``[info_column(infos, key, num_envs, default, sub) for sub, default in subs]``, reading ``key``'s mask
    once (None where any one of them is None)."""
    value = infos.get(key, _ABSENT)
    if value is _ABSENT or key[:1] == "_" or key in ADAPTER_KEYS:
        return [[default] * num_envs for _, default in subs]
    if not isinstance(value, dict):
        return None
    flags = _flags(infos.get("_" + key), num_envs)
    if flags == []:
        return None
    out = []
    for sub, default in subs:
        rows = info_column(value, sub, num_envs, default)
        if rows is None:
            return None
        out.append(rows if flags is None else [row if flag else default for row, flag in zip(rows, flags)])
    return out


#: marks a key that is not in the infos
_ABSENT = object()


def _flags(mask: Any, num_envs: int) -> list | None:
    """A ``"_key"`` mask as a list of ``num_envs`` flags; None where there is no mask or it is all True (every
    env has the key); ``[]`` for a mask of another length (the caller refuses it)."""
    if mask is None:
        return None
    m = mask.tolist() if type(mask) is np.ndarray else list(mask)
    if len(m) != num_envs:
        return []
    return None if all(m) else m
